"""Small inline SVG figures for the pages: rates with intervals, a heatmap, trade-off curves.

Written by hand rather than through matplotlib so that a page is the same bytes on every
machine (the leaderboard's page is checked byte for byte by CI) and weighs kilobytes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .html import esc

#: Colour-blind-safe categorical colours (Okabe-Ito), one per series; past eight, dashed.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000")
_DASHES = ("", ' stroke-dasharray="6 3"', ' stroke-dasharray="2 3"')


def style(i: int) -> tuple[str, str]:
    """The colour and dash attribute of series ``i``."""
    return PALETTE[i % len(PALETTE)], _DASHES[(i // len(PALETTE)) % len(_DASHES)]


def legend(names: Sequence[str], title: str = "legend", columns: int = 4) -> str:
    """A legend alone (for small multiples that share it)."""
    cw, rh = 230.0, 18.0
    rows = -(-len(names) // columns)
    parts = [_open(cw * min(columns, max(1, len(names))), rh * rows + 6, title)]
    for i, name in enumerate(names):
        color, dash = style(i)
        x, y = cw * (i % columns), rh * (i // columns) + 10
        parts.append(
            f'<line x1="{_f(x + 2)}" y1="{_f(y)}" x2="{_f(x + 26)}" y2="{_f(y)}" stroke="{color}" '
            f'stroke-width="3"{dash}/><text x="{_f(x + 32)}" y="{_f(y + 4)}">{esc(name)}</text>'
        )
    parts.append("</svg>")
    return "".join(parts)


def _f(x: float) -> str:
    return f"{x:.1f}"


def _open(width: float, height: float, label: str) -> str:
    return (
        f'<svg xmlns="http://www.w3.org/2000/svg" role="img" aria-label="{esc(label)}" '
        f'width="{_f(width)}" height="{_f(height)}" viewBox="0 0 {_f(width)} {_f(height)}" '
        'font-family="system-ui,sans-serif" font-size="12">'
    )


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def interval_chart(
    labels: Sequence[str],
    values: Sequence[float | None],
    lo: Sequence[float | None],
    hi: Sequence[float | None],
    title: str,
    axis_label: str,
    upper: float = 1.0,
) -> str:
    """One row per label: a dot at the value and a bar across its interval, on [0, upper]."""
    left, right, row, top = 230.0, 30.0, 22.0, 34.0
    width = 640.0
    height = top + row * max(1, len(labels)) + 40.0
    span = width - left - right

    def x(v: float) -> float:
        return left + span * min(max(v / upper, 0.0), 1.0)

    parts = [
        _open(width, height, title),
        f'<text x="{_f(left)}" y="18" font-weight="600">{esc(title)}</text>',
    ]
    for k in range(5):
        v = upper * k / 4
        parts.append(
            f'<line x1="{_f(x(v))}" y1="{_f(top - 6)}" x2="{_f(x(v))}" '
            f'y2="{_f(height - 34)}" stroke="#e1e5ea"/>'
            f'<text x="{_f(x(v))}" y="{_f(height - 20)}" text-anchor="middle">{v:.3g}</text>'
        )
    parts.append(
        f'<text x="{_f(left + span / 2)}" y="{_f(height - 4)}" text-anchor="middle">{esc(axis_label)}</text>'
    )
    for i, label in enumerate(labels):
        y = top + row * i + row / 2
        parts.append(f'<text x="{_f(left - 8)}" y="{_f(y + 4)}" text-anchor="end">{esc(label)}</text>')
        a, b, v = (math.nan if z is None else float(z) for z in (lo[i], hi[i], values[i]))
        if _finite(a) and _finite(b):
            parts.append(
                f'<line x1="{_f(x(a))}" y1="{_f(y)}" x2="{_f(x(b))}" y2="{_f(y)}" '  # type: ignore[arg-type]
                'stroke="#0072B2" stroke-width="3" stroke-opacity="0.45"/>'
            )
        if _finite(v):
            parts.append(f'<circle cx="{_f(x(v))}" cy="{_f(y)}" r="4.5" fill="#0072B2"/>')  # type: ignore[arg-type]
        else:
            parts.append(f'<text x="{_f(left + 4)}" y="{_f(y + 4)}" fill="#777">no value</text>')
    parts.append("</svg>")
    return "".join(parts)


def _shade(v: float) -> str:
    """White (0) to a deep green (1)."""
    t = min(max(v, 0.0), 1.0)
    r, g, b = (round(255 + (c - 255) * t) for c in (26, 127, 55))
    return f"#{r:02x}{g:02x}{b:02x}"


def heatmap(
    rows: Sequence[str], cols: Sequence[str], values: Sequence[Sequence[float | None]], title: str
) -> str:
    """A rows x cols grid of shares in [0, 1], each cell shaded and labelled with its value."""
    left, top, cw, ch = 200.0, 96.0, 74.0, 26.0
    width = left + cw * max(1, len(cols)) + 70.0
    height = top + ch * max(1, len(rows)) + 16.0
    parts = [_open(width, height, title), f'<text x="8" y="18" font-weight="600">{esc(title)}</text>']
    for j, c in enumerate(cols):
        cx = left + cw * j + cw / 2
        parts.append(
            f'<text transform="translate({_f(cx + 4)},{_f(top - 8)}) rotate(-35)" '
            f'font-size="11">{esc(c)}</text>'
        )
    for i, r in enumerate(rows):
        y = top + ch * i
        parts.append(f'<text x="{_f(left - 8)}" y="{_f(y + ch / 2 + 4)}" text-anchor="end">{esc(r)}</text>')
        for j in range(len(cols)):
            v = values[i][j]
            xx = left + cw * j
            if not _finite(v):
                parts.append(
                    f'<rect x="{_f(xx)}" y="{_f(y)}" width="{_f(cw - 2)}" '
                    f'height="{_f(ch - 2)}" fill="#f4f6f8"/>'
                )
                continue
            fill = _shade(v)  # type: ignore[arg-type]
            ink = "#fff" if v > 0.6 else "#1b1f24"  # type: ignore[operator]
            parts.append(
                f'<rect x="{_f(xx)}" y="{_f(y)}" width="{_f(cw - 2)}" height="{_f(ch - 2)}" fill="{fill}">'
                f"<title>{esc(r)} / {esc(cols[j])}: {v:.3f}</title></rect>"
                f'<text x="{_f(xx + cw / 2 - 1)}" y="{_f(y + ch / 2 + 4)}" text-anchor="middle" '
                f'fill="{ink}">{v:.2f}</text>'
            )
    parts.append("</svg>")
    return "".join(parts)


def line_chart(
    series: Sequence[tuple[str, Sequence[float], Sequence[float | None]]],
    title: str,
    x_label: str,
    y_label: str,
    *,
    log_x: bool = False,
    y_range: tuple[float, float] | None = (0.0, 1.0),
    marks: Sequence[tuple[str, float, float]] = (),
    width: float = 380.0,
    height: float = 260.0,
    with_legend: bool = True,
) -> str:
    """Curves (name, xs, ys) with a legend; ``marks``: labelled points (e.g. chosen thresholds)."""
    left, right, top, bottom = 48.0, 12.0, 28.0, 40.0
    xs = [x for _, sx, _ in series for x in sx if _finite(x) and (x > 0 or not log_x)]
    ticks = sorted(set(xs))[:8]
    xs += [m[1] for m in marks if _finite(m[1])]
    ys = [float(y) for _, _, sy in series for y in sy if y is not None and math.isfinite(y)]
    ys += [m[2] for m in marks if _finite(m[2])]
    if not xs:
        xs = [1.0]
    tx = (lambda v: math.log10(v)) if log_x else (lambda v: v)
    x0, x1 = tx(min(xs)), tx(max(xs))
    if x1 - x0 < 1e-12:
        x0, x1 = x0 - 0.5, x1 + 0.5
    y0, y1 = y_range if y_range is not None else (min(ys or [0.0]), max(ys or [1.0]))
    if y1 - y0 < 1e-12:
        y1 = y0 + 1.0
    legend_h = 16.0 * len(series) if with_legend else 0.0
    full_h = height + legend_h
    pw, ph = width - left - right, height - top - bottom

    def px(v: float) -> float:
        return left + pw * (tx(v) - x0) / (x1 - x0)

    def py(v: float) -> float:
        return top + ph * (1 - (v - y0) / (y1 - y0))

    parts = [
        _open(width, full_h, title),
        f'<text x="{_f(left)}" y="16" font-weight="600">{esc(title)}</text>',
    ]
    parts.append(
        f'<rect x="{_f(left)}" y="{_f(top)}" width="{_f(pw)}" height="{_f(ph)}" '
        'fill="none" stroke="#c9d0d7"/>'
    )
    for k in range(5):
        yv = y0 + (y1 - y0) * k / 4
        parts.append(
            f'<line x1="{_f(left)}" y1="{_f(py(yv))}" x2="{_f(left + pw)}" '
            f'y2="{_f(py(yv))}" stroke="#eef1f4"/>'
            f'<text x="{_f(left - 5)}" y="{_f(py(yv) + 4)}" text-anchor="end">{yv:.3g}</text>'
        )
    if len(ticks) > 6:  # many distinct values: five evenly spaced ticks instead
        ticks = [(10 ** (x0 + (x1 - x0) * k / 4)) if log_x else x0 + (x1 - x0) * k / 4 for k in range(5)]
    for xv in ticks:
        parts.append(f'<text x="{_f(px(xv))}" y="{_f(top + ph + 14)}" text-anchor="middle">{xv:.3g}</text>')
    parts.append(
        f'<text x="{_f(left + pw / 2)}" y="{_f(top + ph + 32)}" text-anchor="middle">{esc(x_label)}</text>'
        f'<text transform="translate(12,{_f(top + ph / 2)}) rotate(-90)" '
        f'text-anchor="middle">{esc(y_label)}</text>'
    )
    for i, (name, sx, sy) in enumerate(series):
        color, dash = style(i)
        pts = [(px(a), py(b)) for a, b in zip(sx, sy, strict=True) if _finite(a) and _finite(b)]  # type: ignore[arg-type]
        if len(pts) > 1:
            path = " ".join(f"{_f(a)},{_f(b)}" for a, b in pts)
            parts.append(f'<polyline points="{path}" fill="none" stroke="{color}" stroke-width="2"{dash}/>')
        for a, b in pts:
            parts.append(f'<circle cx="{_f(a)}" cy="{_f(b)}" r="3" fill="{color}"/>')
        ly = height + 16.0 * i + 4
        if not with_legend:
            continue
        parts.append(
            f'<line x1="{_f(left)}" y1="{_f(ly)}" x2="{_f(left + 18)}" y2="{_f(ly)}" '
            f'stroke="{color}" stroke-width="3"{dash}/>'
            f'<text x="{_f(left + 24)}" y="{_f(ly + 4)}">{esc(name)}</text>'
        )
    for label, mx, my in marks:
        if _finite(mx) and _finite(my):
            parts.append(
                f'<path d="M{_f(px(mx))},{_f(py(my) - 7)} l6,7 l-6,7 l-6,-7 z" fill="none" stroke="#1b1f24" '
                f'stroke-width="1.5"><title>{esc(label)}</title></path>'
            )
    parts.append("</svg>")
    return "".join(parts)
