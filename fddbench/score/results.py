"""Result files: the fixed, versioned column order of ``runs.csv``, appending, reading, manifest."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import time
import typing
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    import pandas as pd

#: What became of one (scenario, contender, run): the detector's run succeeded (``ok``), its
#: output turned non-finite or its variances left their bounds (``diverged``: scored on the
#: samples before), it raised or returned an unusable output (``error``), passed the time limit
#: (``timeout``: the harness killed it), or its process died (``crashed``).
Status = Literal["ok", "diverged", "error", "timeout", "crashed"]
STATUSES: tuple[Status, ...] = typing.get_args(Status)

#: Bump when columns are added, removed or change meaning.
SCHEMA_VERSION = 7

ID_COLUMNS = ("scenario", "contender", "detector", "tuning", "run", "seed", "status", "message")
PARAMETER_COLUMNS = (
    "fault_kind",
    "fault_time_s",
    "fault_magnitude",
    "E_pa",
    "B_ns_m",
    "L_m_s",
    "phi_n_m3_s",
    "M_kg",
    "m_rod_kg",
    "Vm_m3",
    "C_H0",
    "C_Halpha_per_rad",
    "C_Hdelta_per_rad",
    "rho_kg_m3",
    "v_mps",
    "alpha_rad",
    "qbar_pa",
    "position_noise_m",
    "turbulence_sigma_rad",
)
METRIC_COLUMNS = (
    "diverged_at_s",
    "duration_s",
    "pre_fault_s",
    "detected",
    "detection_time_s",
    "detection_delay_s",
    "isolated_kind",
    "isolated_correctly",
    "isolation_time_s",
    "isolation_delay_s",
    "false_alarm_episodes",
    "alarm_onsets_pre_fault",
    "false_alarm_fraction",
    "true_detection_fraction",
    "rmse_pre_fault",
    "rmse_post_fault",
    "convergence_time_s",
    "within_3sigma_pre_fault",
    "within_3sigma_post_fault",
    "nees_x4_post_fault",
    "estimate_at_bound_share",
    "detector_s_per_sample",
    "step_s_median",
    "step_s_p999",
)
#: Last: the row's digest (:mod:`fddbench.score.digest`), keyed per campaign.
RUN_COLUMNS = ID_COLUMNS + PARAMETER_COLUMNS + METRIC_COLUMNS + ("row_digest",)
#: Wall-clock measurements: the only figures that differ between identical campaigns.
TIMING_COLUMNS = ("detector_s_per_sample", "step_s_median", "step_s_p999")
#: The columns that differ between identical campaigns: the timings and the keyed digest.
VOLATILE_COLUMNS = (*TIMING_COLUMNS, "row_digest")


def is_missing(v: Any) -> bool:
    """Whether a cell value means "no value": None, NaN or pandas' ``NA``.

    Parameters
    ----------
    v : object
        A value of a result row (from a typed or an untyped frame).

    Returns
    -------
    bool
    """
    if v is None or type(v).__name__ == "NAType":  # pandas' NA, without importing pandas
        return True
    return isinstance(v, float) and math.isnan(v)


def _cell(v: Any) -> str:
    kind = type(v)
    if kind is float:  # most cells: the exact type first, a subclass takes the general path
        return "" if v != v else repr(v)  # repr round-trips exactly
    if v is None:
        return ""
    if kind is str or isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)  # repr round-trips exactly
    return "" if is_missing(v) else str(v)


#: At most one fsync per this many seconds: a killed campaign loses nothing (every batch is
#: flushed to the OS), a power cut at most this much work; fsync per run cost ~1 ms of each.
SYNC_INTERVAL_S = 1.0


class RowWriter:
    """Append rows to a CSV with a fixed header, flushing each batch and syncing at most once
    every :data:`SYNC_INTERVAL_S` (and on close).

    A file cut by a kill in the middle of a line is repaired on open: the partial last line is
    dropped, so resuming never sees half a row.
    """

    def __init__(self, path: Path, columns: tuple[str, ...] = RUN_COLUMNS, key: bytes | None = None) -> None:
        self.path, self.columns, self.key = Path(path), columns, key
        repair_partial_line(self.path)
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", newline="")
        self._writer = csv.writer(self._fh, lineterminator="\n")
        self._synced = 0.0
        if new:
            self._writer.writerow(columns)
            self._sync(force=True)

    def write(self, rows: Iterable[dict[str, Any]]) -> None:
        """Append rows (missing keys are empty cells): flushed now, synced to disk within 1 s."""
        from .digest import DIGEST_COLUMN, row_digest

        sign = self.key is not None and self.columns[-1] == DIGEST_COLUMN
        for row in rows:
            cells = [_cell(v) for v in map(row.get, self.columns)]
            if sign:
                cells[-1] = row_digest(self.key, cells[:-1])  # type: ignore[arg-type]
            self._writer.writerow(cells)
        self._sync()

    def _sync(self, force: bool = False) -> None:
        self._fh.flush()
        now = time.monotonic()
        if force or now - self._synced >= SYNC_INTERVAL_S:
            os.fsync(self._fh.fileno())
            self._synced = now

    def close(self) -> None:
        """Sync and close the file."""
        if not self._fh.closed:
            self._sync(force=True)
        self._fh.close()

    def __enter__(self) -> RowWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def iter_records(path: Path) -> Iterator[tuple[int, bytes]]:
    """``(byte offset, raw bytes)`` of each complete CSV record of ``path``, header included.

    Streams the file: a record ends at a newline outside quotes (a quoted cell may hold a
    newline), so a trailing record cut by a kill is not yielded.
    """
    with Path(path).open("rb") as fh:
        start, buf, quotes = 0, b"", 0
        for line in fh:
            buf += line
            quotes += line.count(b'"')
            if quotes % 2 == 0 and buf.endswith(b"\n"):
                yield start, buf
                start += len(buf)
                buf, quotes = b"", 0


def parse_record(raw: bytes) -> list[str]:
    """Cells of one raw record from :func:`iter_records`."""
    return next(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))


def tampered_row(path: Path, key: bytes) -> tuple[int, list[str]] | None:
    """The first row of ``runs.csv`` at ``path`` whose digest does not match its cells (its line
    number and cells), or None when every row matches."""
    from .digest import check_row

    for i, (_, raw) in enumerate(iter_records(path), start=1):
        if i == 1:
            continue  # the header
        cells = parse_record(raw)
        if not check_row(key, cells):
            return i, cells
    return None


def verify_runs(folder: Any, manifest: dict[str, Any]) -> None:
    """Refuse (one line) a results folder whose ``runs.csv`` holds a row edited since it was
    written; a folder whose key is not on this machine is left as it is.

    Raises
    ------
    InputError
        Naming the row (line, scenario, contender, run).
    """
    from pathlib import Path

    from ..errors import InputError
    from .digest import load_key

    key = load_key(manifest.get("row_key_id"))
    path = Path(folder) / "runs.csv"
    if key is None or not path.exists():
        return
    bad = tampered_row(path, key)
    if bad is not None:
        line, cells = bad
        what = f"{cells[0]} / {cells[1]} / run {cells[4]}" if len(cells) > 4 else "a short row"
        raise InputError(
            str(path), f"line {line}", f"row {what} does not match its digest: edited after it was written",
            "the rows as the campaign wrote them: run it again into a new --out",
        )  # fmt: skip


def repair_partial_line(path: Path) -> None:
    """Drop a trailing record without its newline (left by a kill during a write)."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return
    with path.open("rb") as fh:
        fh.seek(max(0, path.stat().st_size - 65536))
        tail = fh.read()
    if tail.endswith(b"\n") and b'"' not in tail:
        return  # the common case, without reading the file: whole records, no quoted cell
    end = 0
    for offset, raw in iter_records(path):
        end = offset + len(raw)
    with path.open("r+b") as fh:
        fh.truncate(end)


def sort_rows_file(path: Path, key: Callable[[list[str]], Any]) -> int:
    """Rewrite a results CSV with its rows in ``key(cells)`` order; returns the rows kept.

    Rows whose key is None are dropped; of rows with equal keys the last one in the file is
    kept (a resumed run's new row replaces an old one). Memory is one (key, offset) pair per
    row, never the rows themselves: a 100 000-run file is sorted in a few MB.
    """
    path = Path(path)
    header: bytes | None = None
    where: dict[Any, tuple[int, int]] = {}
    for offset, raw in iter_records(path):
        if header is None:
            header = raw
            continue
        k = key(parse_record(raw))
        if k is not None:
            where[k] = (offset, len(raw))
    tmp = path.with_suffix(".csv.tmp")
    with path.open("rb") as src, tmp.open("wb") as dst:
        dst.write(header or b"")
        for k in sorted(where):
            offset, length = where[k]
            src.seek(offset)
            dst.write(src.read(length))
        dst.flush()
        os.fsync(dst.fileno())
    os.replace(tmp, path)
    return len(where)


def rows_to_csv(rows: Iterable[dict[str, Any]], columns: tuple[str, ...]) -> str:
    """CSV text of ``rows`` with a header, cells formatted as in every results file."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for row in rows:
        w.writerow([_cell(row.get(c)) for c in columns])
    return buf.getvalue()


def write_csv_atomic(path: Path, rows: Iterable[dict[str, Any]], columns: tuple[str, ...]) -> None:
    """Write a whole CSV through a temporary file and rename, so readers never see half of it."""
    tmp = Path(path).with_suffix(".csv.tmp")
    try:
        with tmp.open("w", newline="") as fh:
            fh.write(rows_to_csv(rows, columns))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise _named(exc, tmp, path) from None


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Write JSON through a temporary file and rename."""
    tmp = Path(path).with_suffix(".json.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")
        os.replace(tmp, path)
    except OSError as exc:
        raise _named(exc, tmp, path) from None


def _named(exc: OSError, tmp: Path, path: Path) -> OSError:
    """The error of a failed atomic write, naming the file meant (the old one stays whole)."""
    try:
        tmp.unlink()
    except OSError:
        pass
    return OSError(exc.errno, exc.strerror, str(path))


STRING_COLUMNS = (
    *tuple(c for c in ID_COLUMNS if c not in ("run", "seed")),
    "fault_kind",
    "isolated_kind",
    "row_digest",
)


def read_runs_frame(source: Any) -> Any:
    """``runs.csv`` (path or text buffer) as a DataFrame: identifiers stay strings.

    A contender labelled ``nan`` or ``NA`` must not turn into a missing value, so only the empty
    cell means missing, and only in the numeric columns.
    """
    import pandas as pd

    from ..errors import InputError

    try:
        frame = pd.read_csv(
            source,
            dtype={c: str for c in STRING_COLUMNS},
            keep_default_na=False,
            na_values={c: [""] for c in RUN_COLUMNS if c not in STRING_COLUMNS},
        )
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        name = str(source) if not hasattr(source, "read") else "runs.csv"
        raise InputError(name, "", f"not a runs.csv fddbench wrote ({_first_line(exc)})") from None
    missing = [c for c in ("scenario", "contender", "run", "status") if c not in frame.columns]
    if missing:
        name = str(source) if not hasattr(source, "read") else "runs.csv"
        raise InputError(name, missing[0], "not a runs.csv fddbench wrote: column missing")
    return frame


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__


def read_manifest(folder: Any) -> dict[str, Any]:
    """A results folder's ``manifest.json`` as a dict, or one line naming what is wrong with it.

    Raises
    ------
    InputError
        When the file is missing, unreadable, not JSON, or lacks the keys a results folder has.
    """
    import json
    from pathlib import Path

    from ..errors import InputError

    path = Path(folder) / "manifest.json"
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(str(path), "", f"not a manifest fddbench wrote ({_first_line(exc)})") from None
    if not isinstance(data, dict):
        raise InputError(str(path), "", "not a manifest fddbench wrote (expected a JSON object)")
    for key in ("seed", "scenarios"):
        if key not in data:
            raise InputError(str(path), key, "not a manifest fddbench wrote: key missing")
    if not isinstance(data["scenarios"], list) or not all(
        isinstance(s, dict) and "id" in s and "sha256" in s for s in data["scenarios"]
    ):
        raise InputError(str(path), "scenarios", "not a manifest fddbench wrote: expected a scenario list")
    return data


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
    path : Path or None
        The folder (None for a campaign kept in memory).
    """

    runs: pd.DataFrame
    summary: pd.DataFrame
    manifest: dict[str, Any]
    confusion: pd.DataFrame | None
    path: Path | None
