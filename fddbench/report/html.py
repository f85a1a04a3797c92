"""Self-contained HTML pages: one file, inline style, inline script and inline SVG figures.

Nothing is fetched when a page is viewed: its Content-Security-Policy forbids every source but
the page itself, so a page opened from disk, a CI artefact or a mail attachment looks the same.
Tables with ``sortable=True`` sort by any column on a click of its header (numbers by value,
missing cells last); the headline and per-scenario tables of the leaderboard use this.
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

_CSP = "default-src 'none'; style-src 'unsafe-inline'; script-src 'unsafe-inline'; img-src data:"

_STYLE = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#1b1f24;
background:#fff}
main{max-width:1180px;margin:0 auto;padding:24px 20px 60px}
h1{font-size:26px;margin:0 0 6px}h2{font-size:20px;margin:34px 0 8px;border-bottom:1px solid #d8dde3;
padding-bottom:4px}h3{font-size:16px;margin:22px 0 6px}
p.lead{color:#444;margin:4px 0 14px}.note{color:#555;font-size:13px}
table{border-collapse:collapse;margin:8px 0 4px;font-size:13.5px}
th,td{padding:4px 9px;border-bottom:1px solid #e3e7eb;text-align:right;white-space:nowrap}
th{background:#f4f6f8;position:sticky;top:0}td.t,th.t{text-align:left}
table.sortable th{cursor:pointer;user-select:none}
table.sortable th[aria-sort=ascending]::after{content:" \\25B2";font-size:10px}
table.sortable th[aria-sort=descending]::after{content:" \\25BC";font-size:10px}
tr.tie td:first-child{color:#555}.rank1 td{background:#f1f8f1}
.wrap{overflow-x:auto}.fig{margin:10px 0 18px}.figs{display:flex;flex-wrap:wrap;gap:14px}
code{background:#f4f6f8;padding:0 3px;border-radius:3px;font-size:90%}
dl.kv{display:grid;grid-template-columns:max-content 1fr;gap:2px 16px;font-size:13.5px}
dl.kv dt{color:#555}dl.kv dd{margin:0;word-break:break-word}
.bad{color:#a0241b}
"""

_SCRIPT = """
document.querySelectorAll('table.sortable').forEach(function(table){
  table.querySelectorAll('thead th').forEach(function(th, col){
    th.addEventListener('click', function(){
      var up = th.getAttribute('aria-sort') !== 'ascending';
      table.querySelectorAll('thead th').forEach(function(o){ o.removeAttribute('aria-sort'); });
      th.setAttribute('aria-sort', up ? 'ascending' : 'descending');
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      function key(row){
        var c = row.cells[col]; var v = c.getAttribute('data-v');
        if (v === null) { return [1, c.textContent.trim().toLowerCase()]; }
        return v === '' ? [2, 0] : [0, parseFloat(v)];
      }
      rows.sort(function(a, b){
        var x = key(a), y = key(b);
        if (x[0] !== y[0]) { return x[0] - y[0]; }
        if (x[0] === 2) { return 0; }
        var d = x[1] < y[1] ? -1 : (x[1] > y[1] ? 1 : 0);
        return up ? d : -d;
      });
      rows.forEach(function(r){ body.appendChild(r); });
    });
  });
});
"""


def esc(text: object) -> str:
    """``text`` made safe for HTML (and attribute values)."""
    return html.escape(str(text), quote=True)


@dataclass(frozen=True)
class Cell:
    """A table cell: what it shows, and the number it sorts by (None: sorts as text; nan or
    "": a missing value, sorted last)."""

    text: str
    value: float | None = None
    left: bool = False
    raw_html: bool = False


def num_cell(value: object, fmt: str = ".3f", text: str | None = None) -> Cell:
    """A numeric cell from a CSV string or a number ("" or nan: "-", sorted last)."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        v = math.nan
    if math.isnan(v):
        return Cell("-" if text is None else text, math.nan)
    return Cell(format(v, fmt) if text is None else text, v)


def table(
    head: Sequence[str],
    rows: Iterable[Sequence[Cell | str]],
    *,
    sortable: bool = False,
    ident: str | None = None,
    row_classes: Sequence[str] | None = None,
) -> str:
    """An HTML table; the first column is left-aligned text unless its cells say otherwise."""
    cls = ' class="sortable"' if sortable else ""
    tid = f' id="{esc(ident)}"' if ident else ""
    rows = [list(r) for r in rows]
    first = rows[0] if rows else []
    left = {
        j for j, c in enumerate(first) if not isinstance(c, Cell) or c.left or (j == 0 and c.value is None)
    }
    left.add(0)
    out = [f'<div class="wrap"><table{cls}{tid}><thead><tr>']
    out += [f'<th class="t">{esc(h)}</th>' if i in left else f"<th>{esc(h)}</th>" for i, h in enumerate(head)]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(rows):
        rc = f' class="{esc(row_classes[i])}"' if row_classes and row_classes[i] else ""
        out.append(f"<tr{rc}>")
        for j, c in enumerate(row):
            cell = c if isinstance(c, Cell) else Cell(str(c), left=j == 0)
            attrs = ' class="t"' if cell.left or (j == 0 and cell.value is None) else ""
            if cell.value is not None:
                attrs += ' data-v=""' if math.isnan(cell.value) else f' data-v="{cell.value!r}"'
            body = cell.text if cell.raw_html else esc(cell.text)
            out.append(f"<td{attrs}>{body}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def definition_list(items: Iterable[tuple[str, str]]) -> str:
    """Key/value pairs (values are escaped)."""
    body = "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in items)
    return f'<dl class="kv">{body}</dl>'


def page(title: str, body: str, generator: str) -> str:
    """A whole page: ``body`` (HTML) inside the house style, with the sorting script.

    Parameters
    ----------
    title : str
        The page's title.
    body : str
        Its content, as HTML.
    generator : str
        What made it (a ``<meta name="generator">``: tells a page fddbench wrote from any other).
    """
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f'<meta name="generator" content="{esc(generator)}">'
        f"<title>{esc(title)}</title><style>{_STYLE}</style></head>\n"
        f"<body><main>\n{body}\n</main><script>{_SCRIPT}</script></body></html>\n"
    )
