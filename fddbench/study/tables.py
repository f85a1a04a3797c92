"""Terminal tables (rich) whose columns size to their content, written as plain text."""

from __future__ import annotations

import io
import shutil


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
