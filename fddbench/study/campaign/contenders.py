"""Contenders: a detector with a tuning and overrides, under the label its rows carry.

One syntax everywhere (``run``, ``compare``, ``sweep``, ``plot run``, suites):
``DETECTOR[=TUNING][,KEY=VALUE...]``, e.g. ``aekf=boizot,gamma0=4``; ``--tuning D=T`` and
``--set D.KEY=VALUE`` remain as separate options.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from ...detect.sandbox import DetectorRef, describe
from ...errors import InputError


@dataclass(frozen=True)
class Contender:
    """A detector with a tuning and overrides, under a label used in the result rows."""

    detector: str
    tuning: str | None = None
    overrides: tuple[tuple[str, str], ...] = ()
    label: str = ""
    #: A learning detector's fitted instance, pickled in its sandbox (:mod:`.training`).
    fitted: bytes | None = field(default=None, repr=False)

    @classmethod
    def parse(cls, spec: str, label: str | None = None) -> Contender:
        """A contender from ``DETECTOR[=TUNING][,KEY=VALUE...]``.

        Parameters
        ----------
        spec : str
            E.g. ``aekf``, ``aekf=paper``, ``aekf=boizot,gamma0=4`` or
            ``path/to/file.py:Class,threshold=3``.
        label : str, optional
            The label of its rows (default: the spec, normalised).

        Returns
        -------
        Contender

        Raises
        ------
        InputError
            For an empty detector or tuning, or an override that is not ``KEY=VALUE``.
        """
        head, *sets = spec.split(",")
        det, sep, tuning = head.partition("=")
        allowed = "DETECTOR[=TUNING][,KEY=VALUE...], e.g. aekf=boizot,gamma0=4"
        if not det.strip() or (sep and not tuning.strip()):
            raise InputError("--detector", spec, "expected a detector id or file, then =TUNING", allowed)
        overrides = []
        for item in sets:
            k, s, v = item.partition("=")
            if not s or not k.strip():
                raise InputError("--detector", spec, f"bad override {item!r}", allowed)
            overrides.append((k.strip(), v.strip()))
        return cls(det.strip(), tuning.strip() if sep else None, tuple(overrides), label or "")

    @property
    def name(self) -> str:
        """The label, or ``detector[=tuning][,key=value...]``."""
        return self.label or self.spec(self.detector)

    def spec(self, head: str) -> str:
        """``head[=tuning][,key=value...]``: this contender's tuning and overrides after ``head``."""
        s = head
        if self.tuning and self.tuning != "default":
            s += f"={self.tuning}"
        if self.overrides:
            s += "," + ",".join(f"{k}={v}" for k, v in self.overrides)
        return s

    @property
    def tuning_name(self) -> str:
        """Tuning label for the rows."""
        return self.tuning or "default"

    @property
    def ref(self) -> DetectorRef:
        """What a sandbox builds for this contender."""
        return DetectorRef(self.detector, self.tuning, self.overrides, fitted=self.fitted)

    def describe(self) -> dict[str, Any]:
        """Parameters, tuning source and code identity, reported by the contender's sandbox.

        Raises
        ------
        SandboxError
            (an InputError) when the detector cannot be built.
        """
        return describe(self.ref)


def parse_tuning_args(items: Iterable[str]) -> dict[str, str]:
    """``["aekf=paper", "ekf=path.toml"]`` -> ``{"aekf": "paper", "ekf": "path.toml"}``."""
    out = {}
    for item in items:
        det, sep, tun = item.partition("=")
        if not sep or not det or not tun:
            raise InputError("--tuning", item, "expected DETECTOR=TUNING", "e.g. aekf=paper or aekf=my.toml")
        out[det] = tun
    return out


def parse_scoped_sets(items: Iterable[str]) -> dict[str, dict[str, str]]:
    """``["aekf.gamma0=4"]`` -> ``{"aekf": {"gamma0": "4"}}``."""
    out: dict[str, dict[str, str]] = {}
    for item in items:
        key, sep, value = item.partition("=")
        det, dot, field_ = key.rpartition(".")
        if not sep or not dot or not det or not field_:
            raise InputError("--set", item, "expected DETECTOR.KEY=VALUE", "e.g. aekf.gamma0=4")
        out.setdefault(det, {})[field_] = value
    return out


def build_contenders(
    detectors: Sequence[str],
    tunings: Iterable[str] = (),
    sets: Iterable[str] = (),
    labels: Sequence[str] = (),
) -> list[Contender]:
    """Contenders from CLI-style arguments.

    Parameters
    ----------
    detectors : sequence of str
        ``--detector`` values, each ``DETECTOR[=TUNING][,KEY=VALUE...]``.
    tunings : iterable of str
        ``--tuning DETECTOR=TUNING``: the tuning of every contender of that detector that names
        none of its own.
    sets : iterable of str
        ``--set DETECTOR.KEY=VALUE``: overrides added to every contender of that detector.
    labels : sequence of str
        ``--label``, one per detector in order (default: the specs).

    Returns
    -------
    list of Contender
        A file plugin (``path/file.py:Class``) without a label is shown by its ``id`` (its class
        name when it has none), not by its path; two that would share a label keep their paths.
    """
    tmap, smap = parse_tuning_args(tunings), parse_scoped_sets(sets)
    parsed = [Contender.parse(d) for d in detectors]
    ids = [c.detector for c in parsed]
    for d in (*tmap, *smap):
        if d not in ids:
            raise InputError(
                "--tuning/--set", d, "names a detector that is not in --detector", ", ".join(ids)
            )
    if labels and len(labels) != len(detectors):
        raise InputError("--label", " ".join(labels), f"{len(labels)} labels for {len(detectors)} detectors",
                         "one --label per --detector, in order")  # fmt: skip
    out = [_with_options(c, tmap.get(c.detector), smap.get(c.detector, {})) for c in parsed]
    if labels:
        return [replace(c, label=lab) for c, lab in zip(out, labels, strict=True)]
    short = {i: _file_plugin_label(c) for i, c in enumerate(out) if ":" in c.detector}
    counts = Counter(short.values())
    return [
        replace(c, label=c.spec(short[i])) if i in short and counts[short[i]] == 1 else c
        for i, c in enumerate(out)
    ]


def _with_options(c: Contender, tuning: str | None, sets: dict[str, str]) -> Contender:
    """``c`` with ``--tuning`` (unless its spec names one) and ``--set`` overrides added."""
    own = dict(c.overrides)
    twice = sorted(set(own) & set(sets))
    if twice:
        raise InputError(
            "--set", f"{c.detector}.{twice[0]}", "given both in --detector and in --set", "one of them"
        )
    overrides = tuple(c.overrides) + tuple(sorted(sets.items())) if sets else c.overrides
    return replace(c, tuning=c.tuning or tuning, overrides=overrides)


def _file_plugin_label(c: Contender) -> str:
    """The plugin's ``id`` (or class name); a plugin that cannot be described keeps its path."""
    try:
        return str(c.describe().get("id") or c.detector.rsplit(":", 1)[-1])
    except InputError:
        return c.detector
