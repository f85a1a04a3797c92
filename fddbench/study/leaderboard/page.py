"""The leaderboard as a page (``index.html``) and its headline table (shared with the README).

The page holds, from the same rows as ``results.csv``: the headline table (one row per
contender, six columns), a contender x scenario heatmap of detection at the budget, the
trade-off curves (detection against the false-alarm budget) per fault scenario, the held-out
false alarms, and every per-scenario table, each sortable by any column.
"""

from __future__ import annotations

import math
from typing import Any

from ..._version import __version__
from ...report import html as H
from ...report import svg
from ...sim.scenario import load_scenario
from .suite import RANK_RULE, Suite, budget_column

HEADLINE = ("rank", "contender", "detection @ FA {b} [95 %]", "delay median @ FA {b}, s",
            "FA runs held out @ FA {b} [95 %]", "failed runs")  # fmt: skip


def _num(x: str | None) -> float:
    try:
        return float(x) if x not in (None, "") else math.nan  # type: ignore[arg-type]
    except ValueError:
        return math.nan


def _interval(r: dict[str, str], base: str) -> str:
    if not r.get(base):
        return "-"
    lo, hi = r.get(base + "_lo"), r.get(base + "_hi")
    return f"{r[base]} [{lo}, {hi}]" if lo and hi else f"{r[base]} [n/a]"


def contender_label(r: dict[str, str]) -> str:
    """The contender with its aliases (contenders with the same resolved parameters)."""
    aliases = r.get("aliases", "").split()
    return r["contender"] + (" (= " + ", ".join(aliases) + ")" if aliases else "")


def rank_text(r: dict[str, str], shared: set[str]) -> str:
    """A rank, marked ``=`` when another contender shares it (a tie, not a win)."""
    return f"{r['rank']}=" if r["rank"] in shared else r["rank"]


def headline(suite: Suite, rows: list[dict[str, str]]) -> tuple[list[str], list[list[H.Cell]], list[str]]:
    """The headline table: its header, its cells (overall rows, in rank order) and row classes."""
    from .compute import HELD_OUT

    b = f"{suite.false_alarm_budget:g}"
    head = [h.format(b=b) for h in HEADLINE]
    overall = [r for r in rows if r["scenario"] == "overall"]
    held = {r["contender"]: r for r in rows if r["scenario"] == HELD_OUT}
    ranks = [r["rank"] for r in overall]
    shared = {x for x in ranks if ranks.count(x) > 1}
    cells, classes = [], []
    for r in overall:
        h = held.get(r["contender"], {})
        flag = f" ({r['flags']})" if r.get("flags") else ""
        failed = f"{r['failed_runs']} of {r['runs']}"
        cells.append([
            H.Cell(rank_text(r, shared), _num(r["rank"]), left=True),
            H.Cell(contender_label(r), left=True),
            H.Cell(_interval(r, "detection_rate_at_budget") + flag, _num(r["detection_rate_at_budget"])),
            H.num_cell(r.get("delay_median_at_budget_s"), ".2f"),
            H.Cell(_interval(h, "false_alarm_rate_at_budget"), _num(h.get("false_alarm_rate_at_budget"))),
            H.Cell(failed, _num(r.get("failed_rate"))),
        ])  # fmt: skip
        classes.append(
            " ".join(
                c for c in ("rank1" if r["rank"] == "1" else "", "tie" if r["rank"] in shared else "") if c
            )
        )
    return head, cells, classes


def headline_markdown(suite: Suite, rows: list[dict[str, str]]) -> list[str]:
    """The headline table in Markdown (the README's)."""
    head, cells, _ = headline(suite, rows)
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in cells:
        texts = [c.text for c in row]
        name, _, aliases = texts[1].partition(" (= ")
        texts[1] = f"`{name}`" + (
            " (= " + ", ".join(f"`{a}`" for a in aliases[:-1].split(", ")) + ")" if aliases else ""
        )
        out.append("| " + " | ".join(texts) + " |")
    return out


def isolation_table(
    suite: Suite, rows: list[dict[str, str]], confusion: dict[str, list[list[Any]]]
) -> tuple[list[str], list[list[H.Cell]]]:
    """The isolating contenders, ranked by isolation rate at the budget (higher first).

    The rate is over the fault runs detected at the budget: the share whose first label at or
    after the detection names the scenario's kind. Equal rates share a rank (marked ``=``). The
    per-kind counts are the confusion matrix's (:func:`.compute.confusion_at_budget`).
    """
    b = f"{suite.false_alarm_budget:g}"
    kinds = {k for k in (load_scenario(s).fault.kind for s in suite.scenarios) if k != "none"}
    overall = [r for r in rows if r["scenario"] == "overall" and r.get("isolation_rate_at_budget")]
    overall.sort(key=lambda r: (-float(r["isolation_rate_at_budget"]), r["contender"]))
    rates = [r["isolation_rate_at_budget"] for r in overall]
    head = ["rank", "contender", f"isolated @ FA {b} [95 %]", "isolated / detected runs",
            "isolation delay median, s", "kinds isolated >= 0.8", "per kind"]  # fmt: skip
    cells = []
    for r in overall:
        rank = str(rates.index(r["isolation_rate_at_budget"]) + 1)
        rank += "=" if rates.count(r["isolation_rate_at_budget"]) > 1 else ""
        per: dict[str, tuple[int, int]] = {}  # true kind -> (named right, detected)
        for true, named, n in confusion.get(r["contender"], []):
            right, detected = per.get(true, (0, 0))
            per[true] = (right + (n if named == true else 0), detected + n)
        good = sorted(k for k, (a, n) in per.items() if n and a / n >= 0.8)
        detail = ", ".join(f"{k} {a}/{n}" for k, (a, n) in sorted(per.items()))
        cells.append([
            H.Cell(rank, _num(rank.rstrip("=")), left=True),
            H.Cell(contender_label(r), left=True),
            H.Cell(_interval(r, "isolation_rate_at_budget"), _num(r["isolation_rate_at_budget"])),
            H.Cell(f"{r.get('isolated_runs_at_budget') or 0} / {r.get('detected_runs_at_budget') or 0}",
                   _num(r.get("isolated_runs_at_budget"))),
            H.num_cell(r.get("isolation_delay_median_at_budget_s"), ".2f"),
            H.Cell(f"{len(good)} of {len(kinds)}: " + (", ".join(good) or "-"),
                   float(len(good)), left=True),
            H.Cell(detail, None, left=True),
        ])  # fmt: skip
    return head, cells


def _confusion_figures(confusion: dict[str, list[list[Any]]], b: str) -> str:
    """One matrix per isolating contender: per true kind, the share of its detected runs that
    named each kind (``none``: detected, nothing named)."""
    figs = []
    for name, cells in confusion.items():
        true = sorted({t for t, _, _ in cells})
        named = sorted({k for _, k, _ in cells if k}) + (["none"] if any(not k for _, k, _ in cells) else [])
        total = {t: sum(n for tt, _, n in cells if tt == t) for t in true}
        grid: list[list[float | None]] = [[None] * len(named) for _ in true]
        for t, k, n in cells:
            grid[true.index(t)][named.index(k or "none")] = n / total[t]
        title = f"{name}: kind named, share of the detected runs @ FA {b}"
        figs.append(f"<div class='fig'>{svg.heatmap(true, named, grid, title)}</div>")
    if not figs:
        return ""
    return ("<p class='note'>Rows: the fault's kind; columns: the kind named (its first label at or "
            "after the detection at the budget). A perfect isolator has its shares on the diagonal.</p>"
            + "".join(figs))  # fmt: skip


def isolation_markdown(
    suite: Suite, rows: list[dict[str, str]], confusion: dict[str, list[list[Any]]]
) -> list[str]:
    """The isolation table in Markdown (the README's); empty when no contender isolates."""
    head, cells = isolation_table(suite, rows, confusion)
    if not cells:
        return []
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(c.text for c in row) + " |" for row in cells]
    return out


def _scenario_table(suite: Suite, rows: list[dict[str, str]], fault: bool, ident: str) -> str:
    b = f"{suite.false_alarm_budget:g}"
    others = [x for x in suite.tradeoff_budgets if x != suite.false_alarm_budget]
    head = ["rank", "contender", "runs"] if fault else ["contender", "runs"]
    if fault:
        head += [f"detection @ FA {b} [95 %]", f"delay median @ FA {b}, s [95 %]"]
        head += [f"detection @ FA {x:g} [95 %]" for x in others]
        head += ["native: detection [95 %]", "native: delay median s [95 %]"]
    head += ["native: FA runs [95 %]", "native: FA episodes/h [95 %]", f"FA runs @ FA {b} [95 %]"]
    if fault:
        head += ["x4 RMSE after", "3 sigma before", "3 sigma after"]
    ranks = [r["rank"] for r in rows]
    shared = {x for x in ranks if ranks.count(x) > 1}
    body = []
    for r in rows:
        failed = f" ({r['failed_runs']} failed)" if r["failed_runs"] not in ("", "0") else ""
        cells = [H.Cell(rank_text(r, shared), _num(r["rank"]), left=True)] if fault else []
        cells += [H.Cell(contender_label(r), left=True), H.Cell(r["runs"] + failed, _num(r["runs"]))]

        def iv(base: str, flag: str = "") -> H.Cell:
            return H.Cell(_interval(r, base) + flag, _num(r.get(base)))  # noqa: B023

        if fault:
            cells += [iv("detection_rate_at_budget", f" ({r['flags']})" if r.get("flags") else ""),
                      iv("delay_median_at_budget_s")]  # fmt: skip
            cells += [iv(budget_column(x)) for x in others]
            cells += [iv("detection_rate"), iv("delay_median_s")]
        cells += [iv("false_alarm_rate"), iv("false_alarms_per_hour"), iv("false_alarm_rate_at_budget")]
        if fault:
            cells += [H.num_cell(r.get("rmse_post_fault_mean"), ".4f"),
                      H.num_cell(r.get("within_3sigma_pre_fault_mean"), ".3f"),
                      H.num_cell(r.get("within_3sigma_post_fault_mean"), ".3f")]  # fmt: skip
        body.append(cells)
    return H.table(head, body, sortable=True, ident=ident)


def _figures(suite: Suite, rows: list[dict[str, str]], faults: list[str]) -> str:
    overall = [r for r in rows if r["scenario"] == "overall"]
    names = [r["contender"] for r in overall]
    by = {(r["scenario"], r["contender"]): r for r in rows}
    grid = [[_num(by.get((s, c), {}).get("detection_rate_at_budget")) for s in faults] for c in names]
    b = f"{suite.false_alarm_budget:g}"
    cols = [s.removeprefix("addsafe-") for s in faults]
    parts = [
        f"<h2 id='heatmap'>Detection at the budget, per scenario</h2>"
        f"<p class='note'>Share of the fault runs detected at false-alarm budget {b}; rows in rank "
        "order.</p>",
        f"<div class='fig'>{svg.heatmap(names, cols, grid, f'detection @ FA {b}')}</div>",
        "<h2 id='tradeoff'>Trade-off: detection against the false-alarm budget</h2>",
        "<p class='note'>Detection rate when each contender's threshold is set for each budget on "
        "the pooled fault-free calibration runs; the diamond is the contender's native decision "
        "(its own threshold) at its achieved false-alarm rate, when that is inside the plot.</p>",
        f"<div class='fig'>{svg.legend(names, 'contenders')}</div><div class='figs'>",
    ]
    budgets = list(suite.tradeoff_budgets)
    for s in faults:
        series = []
        marks = []
        for c in names:
            r = by.get((s, c), {})
            series.append((c, budgets, [_num(r.get(budget_column(x))) for x in budgets]))
            fa, det = _num(r.get("false_alarm_rate")), _num(r.get("detection_rate"))
            if min(budgets) <= fa <= max(budgets):
                marks.append((f"{c}: native decision", fa, det))
        chart = svg.line_chart(series, s, "false-alarm budget (share of fault-free runs)", "detection rate",
                               log_x=True, marks=marks, with_legend=False)  # fmt: skip
        parts.append(f"<div class='fig'>{chart}</div>")
    parts.append("</div>")
    return "".join(parts)


def render_page(
    suite: Suite,
    rows: list[dict[str, str]],
    digest: str,
    changed: str,
    generator: str,
    confusion: dict[str, list[list[Any]]] | None = None,
) -> str:
    """``index.html``: the whole leaderboard as one self-contained page.

    ``confusion``: per isolating contender, ``[true kind, named kind, runs]`` at the budget
    (``results.json``'s ``calibration.confusion_at_budget``), drawn as one matrix each.
    """
    from .compute import HELD_OUT

    b = f"{suite.false_alarm_budget:g}"
    scenarios = [load_scenario(s) for s in suite.scenarios]
    faults = [sc.id for sc in scenarios if sc.fault.kind != "none"]
    head, cells, classes = headline(suite, rows)
    intro = (
        f"<h1>fddbench leaderboard</h1><p class='lead'>{H.esc(suite.description)}</p>"
        f"<p class='note'>fddbench {H.esc(__version__)}; suite <code>{H.esc(suite.label)}</code>: "
        f"{suite.runs} runs per scenario, master seed {suite.seed}, {len(suite.contenders)} contenders; "
        f"inputs last changed {H.esc(changed)} (inputs hash <code>{H.esc(digest)}</code>). "
        "Every figure is in <code>results.csv</code>; how it is scored: "
        "<code>docs/leaderboard.md</code>.</p>"
    )
    how = (
        "<h2 id='headline'>Headline</h2>"
        f"<p class='note'>All fault scenarios pooled, at false-alarm budget {b}: each contender's "
        "threshold on its indicator is set so that at most this share of the pooled fault-free "
        "calibration runs alarm, and its evaluation runs are re-scored at that threshold. "
        f"{H.esc(RANK_RULE[0].upper() + RANK_RULE[1:])}. A rank marked <b>=</b> is shared: those "
        "contenders are tied. Held-out false alarms: runs never used to set a threshold. Every run "
        "counts; a failed run is a miss and a false-alarm run. Click a header to sort.</p>"
    )
    parts = [intro, how, H.table(head, cells, sortable=True, ident="headline-table", row_classes=classes)]
    iso_head, iso_cells = isolation_table(suite, rows, confusion or {})
    if iso_cells:
        parts.append(
            "<h2 id='isolation'>Isolation: naming the fault</h2>"
            f"<p class='note'>Contenders that name a fault kind, ranked by the share of their fault "
            f"runs detected at false-alarm budget {b} whose first label at or after the detection is "
            "the scenario's kind (Wilson interval); the delay counts from the fault's onset to that "
            "label. Per kind: right / detected runs.</p>"
        )
        parts.append(H.table(iso_head, iso_cells, sortable=True, ident="isolation-table"))
        parts.append(_confusion_figures(confusion or {}, b))
    parts.append(_figures(suite, rows, faults))
    held = [r for r in rows if r["scenario"] == HELD_OUT]
    parts.append(
        "<h2 id='held-out'>False alarms at the budget, held out</h2>"
        "<p class='note'>Runs at the evaluation's indices of every calibration scenario, never used "
        "to set a threshold: the share that alarms at the threshold set for the budget. A budget "
        "that holds has its share inside the interval.</p>"
    )
    held_cells = [
        [
            H.Cell(contender_label(r), left=True),
            H.Cell(r["threshold_at_budget"] or "-", _num(r["threshold_at_budget"])),
            H.Cell(_interval(r, "false_alarm_rate_at_budget"), _num(r["false_alarm_rate_at_budget"])),
        ]
        for r in held
    ]
    head_held = ["contender", "threshold", f"FA runs @ FA {b} [95 %]"]
    parts.append(H.table(head_held, held_cells, sortable=True, ident="held-out-table"))
    parts.append("<h2 id='overall'>Overall</h2><p class='note'>All scenarios pooled: detection over "
                 "the fault runs, false alarms over all runs.</p>")  # fmt: skip
    parts.append(
        _scenario_table(suite, [r for r in rows if r["scenario"] == "overall"], True, "table-overall")
    )
    for sc in scenarios:
        fault = sc.fault.kind != "none"
        note = "" if fault else " Fault-free: false alarms only, not ranked."
        parts.append(
            f"<h3 id='{H.esc(sc.id)}'>{H.esc(sc.id)}</h3><p class='note'>{H.esc(sc.description)}.{note}</p>"
        )
        parts.append(
            _scenario_table(suite, [r for r in rows if r["scenario"] == sc.id], fault, f"table-{sc.id}")
        )
    return H.page("fddbench leaderboard", "\n".join(parts), generator)
