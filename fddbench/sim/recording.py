"""Recordings: the log format that rig or flight-test data (or ``fddbench simulate``) is replayed from.

One recording is one data file, CSV or Parquet, with one row per sample and these columns (SI
units, named in the header):

========== ====================================================== =============
column     what                                                   unit
========== ====================================================== =============
t_s        sample time, uniform, increasing                       s
x_cmd_m    rod position commanded by the flight-control computer  m
u          valve command sent at the sample, held to the next     - (-1..1)
y_m        measured rod position                                  m
qbar_pa    measured dynamic pressure                              Pa
alpha_rad  measured angle of attack                               rad
p_rad_s    measured roll rate                                     rad/s
v_mps      measured true airspeed                                 m/s
========== ====================================================== =============

Beside it, optionally:

- a sidecar ``<name>.json`` with the labels and where the nominal model comes from:
  ``fault_time_s`` (the onset [s], or null for a fault-free recording), ``fault_kind`` (a kind
  of the catalogue, ``none``), ``model`` (a scenario id or TOML file, relative to the
  sidecar), and for the rows ``scenario``, ``run`` and ``seed``. Labels may instead be constant
  columns ``fault_time_s`` and ``fault_kind`` of the data file. A recording with no label is
  *unlabelled*: it gives alarms and false-alarm statistics, no detection metrics.
- a truth file ``<name>.truth.csv`` (or ``.parquet``), written by ``fddbench simulate``: the
  plant's states (``x1_m``, ``x2_mps``, ``x3``, ``x4``) used to score estimation error. It is
  read by the scorer only: a detector sees the data file's columns and the nominal model.

Every problem is one line naming the file, the column and the row (:class:`RecordingError`).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from .trial import Observations, Trial, Truth

#: The data file's columns, in order, and the Observations field each fills.
COLUMNS = {
    "t_s": "t", "x_cmd_m": "x_cmd", "u": "u", "y_m": "y",
    "qbar_pa": "qbar", "alpha_rad": "alpha", "p_rad_s": "p", "v_mps": "V",
}  # fmt: skip
#: The truth file's columns (scored, never shown to a detector).
TRUTH_COLUMNS = ("t_s", "x1_m", "x2_mps", "x3", "x4")
#: Plausible ranges in the expected units: a value beyond is taken for another unit.
RANGES = {
    "x_cmd_m": (0.1, "m", "mm"), "y_m": (0.1, "m", "mm"), "u": (1.5, "the normalised command (-1..1)", "%"),
    "qbar_pa": (1e5, "Pa", "another unit"), "alpha_rad": (0.7, "rad", "degrees"),
    "p_rad_s": (5.0, "rad/s", "deg/s"), "v_mps": (400.0, "m/s", "km/h or kt"),
}  # fmt: skip
SUFFIXES = (".csv", ".parquet")
MIN_SAMPLES = 10


class RecordingError(InputError):
    """A recording that cannot be replayed (file, column, row and what is wrong)."""


@dataclass(frozen=True)
class Recording:
    """One recording, read and checked.

    Attributes
    ----------
    path : Path
        The data file.
    sha256 : str
        Hash of the data file, its sidecar and its truth file (what a resume compares).
    observations : Observations
    fault_time : float or None
        The labelled onset [s] on the sample grid; None: fault-free or unlabelled.
    fault_kind : str
        The labelled kind, ``none`` for a fault-free recording, ``unlabelled`` without labels.
    scenario, run, seed
        Its rows' identifiers (the sidecar's, else the file's name, its index, -1).
    model : str or None
        The scenario the sidecar names for the nominal model.
    truth_x : ndarray or None
        The plant's states at the samples (from a truth file), for the estimation metrics.
    """

    path: Path
    sha256: str
    observations: Observations
    fault_time: float | None
    fault_kind: str
    scenario: str
    run: int
    seed: int
    model: str | None
    truth_x: np.ndarray | None = None
    #: The run's sampled parameters (a sidecar's ``parameters``: written by ``simulate``).
    parameters: dict[str, float | None] | None = None

    @property
    def labelled(self) -> bool:
        """Whether the recording says where its fault is (or that it has none)."""
        return self.fault_kind != "unlabelled"

    def trial(self) -> Trial:
        """The recording as a :class:`~fddbench.sim.trial.Trial` for the scorer."""
        o = self.observations
        n = o.n_samples
        x = self.truth_x if self.truth_x is not None else np.full((n, 4), np.nan)
        fault = np.zeros(n, bool) if self.fault_time is None else o.t >= self.fault_time - 1e-9
        kind = "none" if self.fault_kind == "unlabelled" else self.fault_kind
        # The force on the rod was not measured: NaN, never a made-up zero.
        truth = Truth(x=x, fault=fault, alpha=o.alpha, aero_force=np.full(n, np.nan), p=o.p, fault_kind=kind)
        parameters = {**(self.parameters or {}), "fault_time_s": self.fault_time}
        return Trial(self.scenario, self.run, self.seed, o, truth, self.fault_time, parameters)


def _fail(path: Path | str, column: str, problem: str, allowed: str | None = None) -> RecordingError:
    return RecordingError(str(path), column, problem, allowed)


def sidecar_of(path: Path) -> Path:
    """The labels' file of data file ``path``."""
    return path.with_suffix(".json")


def truth_of(path: Path) -> Path | None:
    """The truth file of data file ``path``, if there is one."""
    for suffix in SUFFIXES:
        p = path.with_name(path.stem + ".truth" + suffix)
        if p.exists():
            return p
    return None


def _read_table(path: Path) -> Any:
    import pandas as pd

    if path.suffix not in SUFFIXES:
        raise _fail(
            path, "", f"not a recording: the name ends in {path.suffix or 'nothing'}", ".csv, .parquet"
        )
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except ImportError:
        raise _fail(path, "", "reading Parquet needs pyarrow", "pip install 'fddbench[parquet]'") from None
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
        raise _fail(path, "", f"cannot read the file ({first})") from None


def _numeric(frame: Any, name: str, path: Path | str) -> np.ndarray:
    import pandas as pd

    col = frame[name]
    values = pd.to_numeric(col, errors="coerce").to_numpy(dtype=float)
    bad = np.flatnonzero(np.isnan(values) & col.notna().to_numpy())
    if bad.size:
        raise _fail(path, name, f"row {int(bad[0]) + 1}: {str(col.iloc[bad[0]])[:40]!r} is not a number")
    missing = np.flatnonzero(~np.isfinite(values))
    if missing.size:
        what = "missing (NaN)" if np.isnan(values[missing[0]]) else "not finite"
        raise _fail(
            path, name, f"row {int(missing[0]) + 1}: the sample is {what}", "a finite number in every row"
        )
    return values


def observations_from_frame(frame: Any, source: Path | str = "frame") -> Observations:
    """:class:`Observations` from a table with the columns of :data:`COLUMNS`, checked.

    Raises
    ------
    RecordingError
        A missing column, a non-numeric or missing sample, too few samples, time stamps that are
        not uniform and increasing, or values out of their unit's range (one line, naming the
        column and the row).
    """
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise _fail(source, missing[0], "column missing", "columns " + ", ".join(COLUMNS))
    if len(frame) < MIN_SAMPLES:
        raise _fail(source, "t_s", f"{len(frame)} samples", f"at least {MIN_SAMPLES}")
    data = {field: _numeric(frame, col, source) for col, field in COLUMNS.items()}
    _check_time(data["t"], source)
    for col, (top, unit, other) in RANGES.items():
        peak = float(np.max(np.abs(data[COLUMNS[col]])))
        if peak > top:
            row = int(np.argmax(np.abs(data[COLUMNS[col]]))) + 1
            raise _fail(
                source, col, f"row {row}: |value| {peak:.4g} is beyond {top:g} {unit}: {other}?",
                f"{unit}, as the column's name says",
            )  # fmt: skip
    if np.any(data["V"] <= 0):
        row = int(np.flatnonzero(data["V"] <= 0)[0]) + 1
        raise _fail(source, "v_mps", f"row {row}: airspeed {data['V'][row - 1]:g} m/s", "> 0 m/s")
    return Observations(**data)


def _check_time(t: np.ndarray, source: Path | str) -> None:
    steps = np.diff(t)
    if np.any(steps <= 0):
        row = int(np.flatnonzero(steps <= 0)[0]) + 2
        raise _fail(
            source, "t_s", f"row {row}: time does not increase ({t[row - 2]:.9g} then {t[row - 1]:.9g} s)"
        )
    period = float(np.median(steps))
    off = np.abs(steps - period) > 1e-6 * period + 1e-9
    if np.any(off):
        row = int(np.flatnonzero(off)[0]) + 2
        raise _fail(
            source, "t_s",
            f"row {row}: a step of {steps[row - 2]:.6g} s where the period is {period:.6g} s "
            "(a gap or jitter)",
            "uniform sampling (resample the log first)",
        )  # fmt: skip


def _labels(path: Path, frame: Any) -> dict[str, Any]:
    side = sidecar_of(path)
    labels: dict[str, Any] = {}
    if side.exists():
        try:
            labels = json.loads(side.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise _fail(side, "", f"not JSON ({str(exc).splitlines()[0][:120]})") from None
        if not isinstance(labels, dict):
            raise _fail(side, "", "expected a JSON object of labels")
    for col in ("fault_time_s", "fault_kind"):
        if col in frame.columns:
            values = frame[col].dropna().unique()
            if len(values) > 1:
                raise _fail(path, col, f"{len(values)} different values", "one value in every row (a label)")
            if col in labels and len(values) and str(values[0]) != str(labels[col]):
                raise _fail(path, col, f"the column says {values[0]}, {side.name} says {labels[col]}")
            if len(values):
                labels.setdefault(col, values[0].item() if hasattr(values[0], "item") else values[0])
            elif col == "fault_time_s":
                labels.setdefault(col, None)
    return labels


def _digest(*paths: Path | None) -> str:
    h = hashlib.sha256()
    for p in paths:
        if p is not None and p.exists():
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def read_recording(path: Path | str, index: int = 0) -> Recording:
    """Read and check one recording (see the module for the format).

    Parameters
    ----------
    path : path
        The data file (``.csv`` or ``.parquet``).
    index : int
        Its place among the recordings replayed: its ``run`` when the sidecar names none.

    Raises
    ------
    RecordingError
        One line naming the file, column and row of the first problem.
    """
    from .faults import FAULTS

    path = Path(path)
    if not path.is_file():
        raise _fail(path, "", "no such file", "a .csv or .parquet recording")
    frame = _read_table(path)
    obs = observations_from_frame(frame, path)
    labels = _labels(path, frame)
    side = sidecar_of(path)
    where = side if side.exists() else path
    kind = labels.get("fault_kind")
    has_time = "fault_time_s" in labels
    if kind is None and not has_time:
        kind, t_f = "unlabelled", None
    else:
        kinds = sorted(FAULTS)
        if kind is None or str(kind) not in FAULTS:
            raise _fail(where, "fault_kind", f"{kind!r} is not a fault kind", ", ".join(kinds))
        kind = str(kind)
        t_f = labels.get("fault_time_s")
        if kind == "none":
            if t_f is not None:
                raise _fail(where, "fault_time_s", f"{t_f} for a recording labelled fault-free", "null")
        else:
            if not isinstance(t_f, int | float) or isinstance(t_f, bool) or not math.isfinite(t_f):
                raise _fail(where, "fault_time_s", f"{t_f!r} for a {kind} recording", "the onset in seconds")
            if not obs.t[0] <= t_f <= obs.t[-1]:
                raise _fail(where, "fault_time_s", f"{t_f:g} s is outside the recording",
                            f"{obs.t[0]:g} to {obs.t[-1]:g} s")  # fmt: skip
            t_f = float(t_f)
    truth_path = truth_of(path)
    truth_x = _truth(truth_path, obs) if truth_path is not None else None
    run = labels.get("run", index)
    seed = labels.get("seed", -1)
    for key, value in (("run", run), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool):
            raise _fail(where, key, f"{value!r}", "an integer")
    params = labels.get("parameters")
    if params is not None and not (
        isinstance(params, dict) and all(v is None or isinstance(v, int | float) for v in params.values())
    ):
        raise _fail(where, "parameters", "expected an object of numbers", '{"E_pa": 1.1e9, ...}')
    model = labels.get("model")
    if model is not None and side.exists() and (side.parent / str(model)).exists():
        model = str(side.parent / str(model))
    return Recording(
        path=path, sha256=_digest(path, side, truth_path), observations=obs, fault_time=t_f,
        fault_kind=kind, scenario=str(labels.get("scenario", path.stem)), run=run, seed=seed,
        model=None if model is None else str(model), truth_x=truth_x, parameters=params,
    )  # fmt: skip


def _truth(path: Path, obs: Observations) -> np.ndarray:
    frame = _read_table(path)
    missing = [c for c in TRUTH_COLUMNS if c not in frame.columns]
    if missing:
        raise _fail(path, missing[0], "column missing", "columns " + ", ".join(TRUTH_COLUMNS))
    if len(frame) != obs.n_samples:
        raise _fail(
            path, "t_s", f"{len(frame)} rows, the recording has {obs.n_samples}", "one row per sample"
        )
    t = _numeric(frame, "t_s", path)
    if not np.array_equal(t, obs.t):
        row = int(np.flatnonzero(t != obs.t)[0]) + 1
        raise _fail(path, "t_s", f"row {row}: not the recording's time stamp")
    return np.column_stack([_numeric(frame, c, path) for c in TRUTH_COLUMNS[1:]])


def find_recordings(paths: list[str | Path]) -> list[Path]:
    """The data files of ``paths`` (files, or folders searched for ``.csv`` / ``.parquet`` files
    that are not truth files), sorted within each folder."""
    found: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found += sorted(
                f
                for f in p.iterdir()
                if f.suffix in SUFFIXES and not f.stem.endswith(".truth") and f.is_file()
            )
        else:
            found.append(p)
    if not found:
        raise _fail(
            " ".join(map(str, paths)) or "(none)",
            "",
            "no recording found",
            "a .csv or .parquet file, or a folder of them",
        )
    return list(dict.fromkeys(found))


def observations_frame(obs: Observations) -> Any:
    """The data file's table of ``obs`` (the columns of :data:`COLUMNS`)."""
    import pandas as pd

    return pd.DataFrame({col: getattr(obs, field) for col, field in COLUMNS.items()})


def _model_name(scenario: Any) -> str:
    """A built-in scenario by its id (the log then works on any machine), else its file."""
    from .scenario import load_scenario

    try:
        if load_scenario(scenario.id).sha256 == scenario.sha256:
            return str(scenario.id)
    except InputError:
        pass
    return str(scenario.source)


def write_recording(trial: Trial, path: Path, scenario: Any) -> list[Path]:
    """Write ``trial`` as a recording: the data file (``path``, ``.csv`` or ``.parquet``), its
    truth file and its sidecar, so that a replay sees only what a detector may see.

    Returns
    -------
    list of Path
        The files written.
    """
    obs_frame, truth = trial.to_frame(), trial.truth_frame()
    truth_path = path.with_name(path.stem + ".truth" + path.suffix)
    path.parent.mkdir(parents=True, exist_ok=True)
    for frame, target in ((obs_frame, path), (truth, truth_path)):
        if path.suffix == ".parquet":
            frame.to_parquet(target, index=False)
        else:
            frame.to_csv(target, index=False, float_format="%.17g")
    side = sidecar_of(path)
    labels = {
        "scenario": trial.scenario_id, "run": trial.run, "seed": trial.seed,
        "fault_kind": trial.truth.fault_kind, "fault_time_s": trial.fault_time,
        "model": _model_name(scenario), "model_sha256": scenario.sha256,
        "parameters": {k: v for k, v in trial.parameters.items() if k != "fault_time_s"},
    }  # fmt: skip
    side.write_text(json.dumps(labels, indent=2) + "\n")
    return [path, truth_path, side]
