"""Reading a results folder back as typed tables: ``fddbench.load_results``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from ..errors import InputError
from .results import ID_COLUMNS, RUN_COLUMNS, TIMING_COLUMNS, read_runs_frame

#: Columns holding true / false / empty.
BOOL_COLUMNS = ("detected", "isolated_correctly")
#: Columns holding a few repeated labels.
CATEGORY_COLUMNS = ("scenario", "contender", "detector", "tuning", "status", "fault_kind", "isolated_kind")
#: Columns holding free text.
TEXT_COLUMNS = ("message",)


@dataclass(frozen=True)
class Results:
    """A results folder: ``runs`` and ``summary`` as typed DataFrames, the manifest as a dict.

    Attributes
    ----------
    runs : DataFrame
        ``runs.csv``: ids as ``category``, ``detected`` and ``isolated_correctly`` as nullable
        ``boolean``, ``run`` / ``seed`` / counts as ``Int64``, every other number as nullable
        ``Float64`` (missing = ``<NA>``, never the string ``"nan"``).
    summary : DataFrame
        ``summary.csv`` with the same conventions.
    manifest : dict
        ``manifest.json``.
    confusion : DataFrame or None
        ``confusion.csv`` when some contender named fault kinds.
    path : Path
        The folder.
    """

    runs: pd.DataFrame
    summary: pd.DataFrame
    manifest: dict[str, Any]
    confusion: pd.DataFrame | None
    path: Path


def _typed(frame: pd.DataFrame, int_columns: tuple[str, ...]) -> pd.DataFrame:
    out = {}
    for c in frame.columns:
        s = frame[c]
        if c in BOOL_COLUMNS:
            text = s.astype("string").str.lower()
            out[c] = text.map({"true": True, "false": False}).astype("boolean")
        elif c in CATEGORY_COLUMNS:
            out[c] = s.astype("string").replace("", pd.NA).astype("category")
        elif c in TEXT_COLUMNS:
            out[c] = s.astype("string")
        elif c in int_columns:
            out[c] = pd.to_numeric(s, errors="coerce").astype("Int64")
        else:
            out[c] = pd.to_numeric(s, errors="coerce").astype("Float64")
    return pd.DataFrame(out, index=frame.index)


_RUN_INTS = ("run", "seed", "false_alarm_episodes", "alarm_onsets_pre_fault")
_SUMMARY_INTS = ("runs", "ok_runs", "failed_runs", "fault_runs", "detected_runs", "false_alarm_runs",
                 "false_alarm_episodes", "alarm_onsets_pre_fault", "isolated_runs")  # fmt: skip


def load_results(path: str | Path) -> Results:
    """Load a folder written by ``fddbench run`` (or :func:`fddbench.run_campaign` with ``out``).

    Parameters
    ----------
    path : str or Path
        The results folder (holds ``runs.csv``, ``summary.csv`` and ``manifest.json``).

    Returns
    -------
    Results

    Raises
    ------
    InputError
        When the folder lacks one of the three files.
    """
    root = Path(path)
    for name in ("runs.csv", "summary.csv", "manifest.json"):
        if not (root / name).is_file():
            raise InputError(
                str(root), name, "not a results folder: file missing", "runs.csv, summary.csv, manifest.json"
            )
    runs = _typed(read_runs_frame(root / "runs.csv"), _RUN_INTS)
    summary_raw = pd.read_csv(root / "summary.csv", dtype=str, keep_default_na=False)
    summary = _typed(summary_raw, _SUMMARY_INTS)
    manifest = json.loads((root / "manifest.json").read_text())
    conf_path = root / "confusion.csv"
    confusion = None
    if conf_path.is_file():
        confusion = _typed(pd.read_csv(conf_path, dtype=str, keep_default_na=False), ("runs",))
    return Results(runs, summary, manifest, confusion, root)


def export_results(path: str | Path, fmt: str = "parquet", out: str | Path | None = None) -> list[Path]:
    """Write the typed tables of a results folder as Parquet (needs the ``parquet`` extra).

    Returns the files written (``runs.parquet``, ``summary.parquet``, and ``confusion.parquet``
    when present), in ``out`` (default: the results folder).
    """
    if fmt != "parquet":
        raise InputError("--format", fmt, "unknown export format", "parquet")
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        raise InputError(
            "--format", fmt, "pyarrow is not installed", "pip install 'fddbench[parquet]'"
        ) from None
    res = load_results(path)
    dest = Path(out) if out is not None else res.path
    dest.mkdir(parents=True, exist_ok=True)
    written = []
    for name, frame in (("runs", res.runs), ("summary", res.summary), ("confusion", res.confusion)):
        if frame is not None:
            target = dest / f"{name}.parquet"
            frame.to_parquet(target, index=False)
            written.append(target)
    return written


__all__ = ["BOOL_COLUMNS", "CATEGORY_COLUMNS", "ID_COLUMNS", "RUN_COLUMNS", "TIMING_COLUMNS", "Results",
           "export_results", "load_results"]  # fmt: skip
