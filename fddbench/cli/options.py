"""What commands share: the campaign options, ``--set key=value``, progress, the output folder.

The options of a campaign (``--scenario``, ``--runs``, ``--seed``, ``--jobs``, ``--out``,
``--force``, ``--quiet``, ``--merge-gap``) are declared once here, as annotated types, so that
``run``, ``compare`` and ``sweep`` spell and document them alike.
"""

from __future__ import annotations

import re
import sys
from datetime import datetime
from pathlib import Path
from typing import Annotated, Any

import typer

from ..defaults import DEFAULT_SCENARIOS
from ..errors import InputError

CONTENDER_HELP = "Contender DETECTOR[=TUNING][,KEY=VALUE...]: an id or path/file.py:Class (repeatable)."

Detectors = Annotated[list[str], typer.Option("--detector", "-d", help=CONTENDER_HELP)]
Labels = Annotated[
    list[str],
    typer.Option("--label", help="Labels for the contenders in rows and tables, in --detector order."),
]
Scenarios = Annotated[
    list[str], typer.Option("--scenario", "-s", help="Scenario id or TOML path (repeatable).")
]
Seed = Annotated[int, typer.Option("--seed", min=0, help="Master seed.")]
Jobs = Annotated[int, typer.Option("--jobs", "-j", min=0, help="Local processes (0: all cores).")]
Out = Annotated[
    Path | None, typer.Option("--out", "-o", help="Output folder (default: a new one under results/).")
]
Force = Annotated[bool, typer.Option("--force", help="Overwrite a non-empty --out.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
MergeGap = Annotated[
    float | None,
    typer.Option("--merge-gap", min=0.0, help="Alarm-episode merge gap in s (default: the scenario's, 1 s)."),
]
#: The default of ``--scenario``.
SCENARIOS_DEFAULT = list(DEFAULT_SCENARIOS)


def runs_option(help_text: str) -> Any:
    """``--runs / -n`` (at least 1) with its own help text per command."""
    from ..defaults import MAX_RUNS

    return typer.Option("--runs", "-n", min=1, max=MAX_RUNS, help=help_text)


def command_line() -> str:
    """The command as typed, for the manifest."""
    return "fddbench " + " ".join(sys.argv[1:])


def default_out(labels: list[str]) -> Path:
    """``results/<local time>-<labels>`` (local wall-clock time, to the second).

    Parameters
    ----------
    labels : list of str
        The command and its contenders' labels, joined with ``+`` (file paths by their name).

    Returns
    -------
    Path
    """
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", "+".join(Path(d.split(":")[-1]).name for d in labels))[:60]
    return Path("results") / f"{stamp}-{slug}"


def parse_sets(items: list[str] | None, option: str = "--set") -> dict[str, str]:
    """``["key=value", ...]`` -> ``{key: value}`` (values stay strings; the tuning coerces them)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(option, item, "expected key=value")
        out[key.strip()] = value.strip()
    return out


class Progress:
    """Progress on stderr fed by ``progress(done, total)`` callbacks; silent when quiet.

    On a terminal: a rich bar with the rate and the time left. Otherwise (CI logs, pipes): one
    line every ``every_s`` seconds and one at the end, e.g.
    ``runs: 120/400 (30 %), 12.3 runs/s, 23 s left``. One instance can follow several campaigns
    in a row: a display closes when ``done == total``.
    """

    def __init__(self, label: str, quiet: bool = False, every_s: float = 5.0, stream: Any = None) -> None:
        self.label, self.quiet, self.every_s = label, quiet, every_s
        self.stream = stream if stream is not None else sys.stderr
        self._bar: Any = None
        self._task: Any = None
        self._t0 = self._last_line = 0.0
        self._open = False

    def _tty(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        import time

        now = time.monotonic()
        if not self._open:
            self._open, self._t0, self._last_line = True, now, now
            if self._tty():
                from rich.console import Console
                from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
                from rich.progress import Progress as RichProgress

                self._bar = RichProgress(
                    TextColumn(self.label), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                    console=Console(file=self.stream), transient=False,
                )  # fmt: skip
                self._bar.start()
                self._task = self._bar.add_task(self.label, total=total)
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=total)
        elif now - self._last_line >= self.every_s or done >= total:
            self._last_line = now
            self.stream.write(self.line(done, total, now - self._t0) + "\n")
            self.stream.flush()
        if done >= total:
            self.close()

    def line(self, done: int, total: int, elapsed_s: float) -> str:
        """``label: done/total (pct), rate/s, time left`` for a log."""
        rate = done / elapsed_s if elapsed_s > 0 else 0.0
        left = (total - done) / rate if rate > 0 else float("nan")
        pct = 100.0 * done / total if total else 100.0
        eta = f"{left:.0f} s left" if left == left else "time left unknown"
        return f"{self.label}: {done}/{total} ({pct:.0f} %), {rate:.1f}/s, {eta}"

    def close(self) -> None:
        """Close an open display (after an error, too)."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        self._open = False
