"""Reading a results folder back as typed tables: ``fddbench.load_results``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from .results import (
    ID_COLUMNS,
    RUN_COLUMNS,
    STATUSES,
    TIMING_COLUMNS,
    Results,
    read_manifest,
    read_runs_frame,
    verify_runs,
)

#: Columns holding true / false / empty.
BOOL_COLUMNS = ("detected", "isolated_correctly")
#: Columns holding a few repeated labels.
CATEGORY_COLUMNS = (
    "scenario",
    "contender",
    "detector",
    "tuning",
    "status",
    "fault_kind",
    "isolated_kind",
    "true_kind",
)
#: Columns holding free text.
TEXT_COLUMNS = ("message", "row_digest")


def _typed(frame: pd.DataFrame, int_columns: tuple[str, ...]) -> pd.DataFrame:
    """``frame`` (read as text) with the result files' column types."""
    out = {}
    for c in frame.columns:
        s = frame[c]
        if c in BOOL_COLUMNS and s.dtype == bool:  # read as bools: no cell was empty
            out[c] = s.astype("boolean")
        elif c in BOOL_COLUMNS:
            text = s.astype("string").str.lower()
            out[c] = text.map({"true": True, "false": False}).astype("boolean")
        elif c == "status":
            out[c] = _categorical(s, list(STATUSES))
        elif c in CATEGORY_COLUMNS:
            out[c] = _categorical(s)
        elif c in TEXT_COLUMNS:
            out[c] = s.astype("string")
        elif s.dtype.kind in "fi" and (s.dtype.kind == "i" or c not in int_columns):
            out[c] = _masked(s.to_numpy(), c in int_columns)
        elif c in int_columns:
            out[c] = pd.to_numeric(s, errors="coerce").astype("Int64")
        else:
            out[c] = pd.to_numeric(s, errors="coerce").astype("Float64")
    return pd.DataFrame(out, index=frame.index)


def _masked(values: np.ndarray, integer: bool) -> pd.api.extensions.ExtensionArray:
    """A numeric column as ``Int64`` or ``Float64``, NaN as missing: what ``to_numeric`` and
    ``astype`` give, built directly (pandas' conversions cost ~0.3 ms a column, ~100 columns a
    campaign)."""
    if integer:
        return pd.arrays.IntegerArray(values.astype(np.int64), np.zeros(values.shape, dtype=bool))
    v = values.astype(np.float64)  # a copy: the typed table does not share the frame's memory
    return pd.arrays.FloatingArray(v, np.isnan(v))


def _categorical(s: pd.Series, categories: list[str] | None = None) -> pd.Categorical:
    """``s.astype("string").replace("", pd.NA).astype(dtype)``, built from codes: the category
    of ``categories``, or of the sorted labels present (as ``astype("category")`` sorts them).

    A label outside ``categories`` and the empty cell are missing.
    """
    labels = s.to_numpy(dtype=object)
    if not all(type(label) is str for label in labels):  # missing cells, or not read as text
        labels = s.astype("string").to_numpy(dtype=object, na_value="")
    if categories is None:
        present = sorted(set(labels) - {""})
        dtype = pd.CategoricalDtype(pd.Index(present, dtype="string"))
    else:
        present, dtype = categories, pd.CategoricalDtype(categories)
    code = {label: i for i, label in enumerate(present)}
    codes = np.fromiter((code.get(label, -1) for label in labels), dtype=np.int64, count=len(labels))
    return pd.Categorical.from_codes(codes, dtype=dtype)


_RUN_INTS = ("run", "seed", "false_alarm_episodes", "alarm_onsets_pre_fault")
_SUMMARY_INTS = ("runs", "ok_runs", "failed_runs", "fault_runs", "detected_runs", "false_alarm_runs",
                 "false_alarm_episodes", "alarm_onsets_pre_fault", "isolated_runs",
                 "diverged_runs")  # fmt: skip


def typed_runs(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows of ``runs.csv`` as :func:`read_runs_frame` reads them, typed as in :class:`Results`."""
    return _typed(frame, _RUN_INTS)


def typed_summary(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows of ``summary.csv`` (as computed, or read as text), typed as in :class:`Results`."""
    return _typed(frame, _SUMMARY_INTS)


def typed_confusion(frame: pd.DataFrame) -> pd.DataFrame:
    """Rows of ``confusion.csv``, typed as in :class:`Results`."""
    return _typed(frame, ("runs",))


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
    runs = typed_runs(read_runs_frame(root / "runs.csv"))
    summary = typed_summary(pd.read_csv(root / "summary.csv", dtype=str, keep_default_na=False))
    manifest = read_manifest(root)
    verify_runs(root, manifest)
    conf_path = root / "confusion.csv"
    confusion = None
    if conf_path.is_file():
        confusion = typed_confusion(pd.read_csv(conf_path, dtype=str, keep_default_na=False))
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
    dest = Path(out) if out is not None else Path(path)
    dest.mkdir(parents=True, exist_ok=True)
    written = []
    for name, frame in (("runs", res.runs), ("summary", res.summary), ("confusion", res.confusion)):
        if frame is not None:
            target = dest / f"{name}.parquet"
            frame.to_parquet(target, index=False)
            written.append(target)
    return written


__all__ = ["BOOL_COLUMNS", "CATEGORY_COLUMNS", "ID_COLUMNS", "RUN_COLUMNS", "TIMING_COLUMNS", "Results",
           "export_results", "load_results", "typed_runs", "typed_summary"]  # fmt: skip
