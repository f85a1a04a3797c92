"""Terminal tables (rich) whose columns size to their content, written as plain text."""

from __future__ import annotations

import io
import shutil
from typing import Any

from ..score.results import is_missing

#: Below this many columns, a table drops its low-priority columns before it wraps.
NARROW = 100


def output_width() -> int | None:
    """The width tables are laid out for: ``FDDBENCH_COLUMNS`` when set, else the terminal's
    (``COLUMNS`` when set), or None when the output is not a terminal (a pipe, a CI log: full
    width, no row wraps)."""
    import os
    import sys

    if os.environ.get("FDDBENCH_COLUMNS", "").isdigit():
        return int(os.environ["FDDBENCH_COLUMNS"])
    if sys.stdout.isatty():
        return shutil.get_terminal_size((100, 24)).columns
    return None


def render_table(
    columns: list[str],
    rows: list[list[str]],
    caption: str | None = None,
    right: tuple[int, ...] = (),
    drop: tuple[int, ...] = (),
    width: int | None = -1,
) -> str:
    """A table as text that fits the output's width.

    Parameters
    ----------
    columns, rows : list
        Header and cells.
    caption : str, optional
        A note under the table.
    right : tuple of int
        Columns aligned right (numbers).
    drop : tuple of int
        Columns that may be left out, first to go first, when the table is wider than the
        output and the output is narrower than :data:`NARROW`; what is left wraps within its
        cells. The caption then names what was left out.
    width : int or None
        The width to fit (default: :func:`output_width`; None: as wide as the table needs).
    """
    from rich.console import Console

    width = output_width() if width == -1 else width
    keep = list(range(len(columns)))
    table = _rich_table(columns, rows, caption, right, keep)
    measure = Console(width=10_000, color_system=None).measure(table).maximum
    if width is not None and measure > width and width < NARROW:
        for col in drop:
            keep.remove(col)
            table = _rich_table(columns, rows, caption, right, keep)
            if Console(width=10_000, color_system=None).measure(table).maximum <= width:
                break
        left_out = [columns[i] for i in range(len(columns)) if i not in keep]
        if left_out:
            note = f"left out to fit {width} columns: {', '.join(left_out)} (a wider terminal shows them)"
            table = _rich_table(columns, rows, f"{caption}; {note}" if caption else note, right, keep)
    page = max(measure, 200) if width is None else width
    buf = io.StringIO()
    Console(file=buf, width=page, color_system=None, highlight=False, soft_wrap=False).print(table)
    return "\n".join(line.rstrip() for line in buf.getvalue().splitlines())


def _rich_table(columns: list[str], rows: list[list[str]], caption: str | None, right: tuple[int, ...],
                keep: list[int]) -> Any:  # fmt: skip
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    # Cells are text, not markup: "[s]" or "[0.93, 1.00]" must print as written.
    table = Table(
        box=box.SIMPLE_HEAD,
        caption=escape(caption) if caption else None,
        caption_justify="left",
        pad_edge=False,
    )
    for i in keep:
        table.add_column(escape(columns[i]), justify="right" if i in right else "left", overflow="fold")
    for r in rows:
        table.add_row(*(escape(str(r[i])) for i in keep))
    return table


def _fmt(v: float, digits: int = 2) -> str:
    return "-" if is_missing(v) else f"{v:.{digits}f}"


def summary_table(summary: Any) -> str:
    """A campaign's summary for the terminal: rates and delays with their 95 % intervals.

    Parameters
    ----------
    summary : DataFrame
        Rows of ``summary.csv``.

    Returns
    -------
    str
        The table as text (see :func:`render_table`).
    """

    def iv(r: dict, key: str, lo: str, hi: str, digits: int = 2) -> str:
        if is_missing(r.get(key)):
            return "-"
        return f"{_fmt(r[key], digits)} [{_fmt(r[lo], digits)}, {_fmt(r[hi], digits)}]"

    records = summary.to_dict("records")
    # The isolation column only when a contender names kinds: most campaigns detect only.
    isolates = any(not is_missing(r.get("isolation_rate")) for r in records)
    rows = []
    for r in records:
        fails = f" ({int(r['failed_runs'])} failed)" if r["failed_runs"] else ""
        rows.append(
            [
                str(r["scenario"]),
                str(r["contender"]),
                f"{int(r['runs'])}{fails}",
                iv(r, "detection_rate", "detection_rate_lo", "detection_rate_hi"),
                iv(r, "false_alarm_rate", "false_alarm_rate_lo", "false_alarm_rate_hi"),
                iv(r, "false_alarms_per_hour", "false_alarms_per_hour_lo", "false_alarms_per_hour_hi", 1),
                iv(r, "delay_median_s", "delay_median_s_lo", "delay_median_s_hi"),
                _fmt(r["delay_p95_s"]),
            ]
            + ([iv(r, "isolation_rate", "isolation_rate_lo", "isolation_rate_hi")] if isolates else [])
        )
    columns = ["scenario", "contender", "runs", "detection rate", "FA-run rate", "FA episodes/h",
               "delay median [s]", "p95 [s]"] + (["isolated right"] if isolates else [])  # fmt: skip
    caption = (
        "rates: share of runs, Wilson 95 % interval; FA episodes per pre-fault flight hour, 95 % "
        "interval resampling whole runs; delay: median over detected runs, bootstrap 95 %"
        + ("; isolated right: share of the detected runs whose named kind is the fault's" if isolates else "")
    )
    # Narrow terminals lose the tail percentile first, then the episode rate (then isolation).
    right = (2, 3, 4, 5, 6, 7, 8) if isolates else (2, 3, 4, 5, 6, 7)
    return render_table(columns, rows, caption, right=right, drop=(7, 5, 8) if isolates else (7, 5))
