"""Terminal tables (rich) whose columns size to their content, written as plain text."""

from __future__ import annotations

import io
import shutil
from typing import Any

from ..score.results import is_missing


def render_table(
    columns: list[str], rows: list[list[str]], caption: str | None = None, right: tuple[int, ...] = ()
) -> str:
    """A table as text: columns sized to their cells, wrapped only beyond the terminal width.

    ``right`` lists the columns aligned right (numbers). Output that is not a terminal (CI
    logs, pipes) gets a wide page (at least 200 columns), so long contender labels do not wrap
    a row into several lines.
    """
    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    # Cells are text, not markup: "[s]" or "[0.93, 1.00]" must print as written.
    table = Table(
        box=box.SIMPLE_HEAD,
        caption=escape(caption) if caption else None,
        caption_justify="left",
        pad_edge=False,
    )
    for i, name in enumerate(columns):
        table.add_column(escape(name), justify="right" if i in right else "left", overflow="fold")
    for r in rows:
        table.add_row(*(escape(str(c)) for c in r))
    width = max(shutil.get_terminal_size((200, 24)).columns, 200)
    buf = io.StringIO()
    Console(file=buf, width=width, color_system=None, highlight=False, soft_wrap=False).print(table)
    return "\n".join(line.rstrip() for line in buf.getvalue().splitlines())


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

    rows = []
    for r in summary.to_dict("records"):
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
        )
    columns = ["scenario", "contender", "runs", "detection rate", "FA-run rate", "FA episodes/h",
               "delay median [s]", "p95 [s]"]  # fmt: skip
    caption = (
        "rates: share of runs, Wilson 95 % interval; FA episodes per pre-fault flight hour, 95 % "
        "interval resampling whole runs; delay: median over detected runs, bootstrap 95 %"
    )
    return render_table(columns, rows, caption, right=(2, 3, 4, 5, 6, 7))
