"""Rendering the leaderboard: ``results.csv``, ``results.json`` and the README's tables."""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path

import numpy as np

from ..._version import __version__
from ...sim.scenario import load_scenario
from .suite import GENERATED_BY, RANK_RULE, Suite, budget_column


def render_csv(rows: list[dict[str, str]], columns: tuple[tuple[str, str], ...]) -> str:
    """``results.csv`` text: a header and the rows, nothing else (``pandas.read_csv`` loads it)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [n for n, _ in columns]
    w.writerow(names)
    for r in rows:
        w.writerow([r.get(n, "") for n in names])
    return buf.getvalue()


def _interval(r: dict[str, str], base: str, lo: str, hi: str) -> str:
    if not r.get(base):
        return "-"
    if not r.get(lo) or not r.get(hi):  # too few runs for an interval
        return f"{r[base]} [n/a]"
    return f"{r[base]} [{r[lo]}, {r[hi]}]"


def _table(suite: Suite, rows: list[dict[str, str]], fault: bool) -> list[str]:
    b = f"{suite.false_alarm_budget:g}"
    others = [x for x in suite.tradeoff_budgets if x != suite.false_alarm_budget]
    head = ["rank", "contender", "runs"] if fault else ["contender", "runs"]
    if fault:
        head += [f"detection @ FA {b} [95 %]", f"delay median @ FA {b}, s [95 %]"]
        head += [f"detection @ FA {x:g} [95 %]" for x in others]
        head += ["native: detection [95 %]", "native: delay median s [95 %]"]
    head += ["native: FA runs [95 %]", "native: FA episodes/h [95 %]", f"FA runs @ FA {b} [95 %]"]
    if fault:
        head += ["x4 RMSE after", "3 sigma before / after"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        name = f"`{r['contender']}`" + (
            " (= " + ", ".join(f"`{a}`" for a in r["aliases"].split()) + ")" if r["aliases"] else ""
        )
        runs = r["runs"] + (f" ({r['failed_runs']} failed)" if r["failed_runs"] not in ("", "0") else "")
        cells = [r["rank"], name, runs] if fault else [name, runs]
        if fault:
            flag = f" ({r['flags']})" if r.get("flags") else ""
            cells += [
                _interval(
                    r,
                    "detection_rate_at_budget",
                    "detection_rate_at_budget_lo",
                    "detection_rate_at_budget_hi",
                )
                + flag,
                _interval(
                    r,
                    "delay_median_at_budget_s",
                    "delay_median_at_budget_s_lo",
                    "delay_median_at_budget_s_hi",
                ),
            ]
            cells += [
                _interval(r, budget_column(x), budget_column(x) + "_lo", budget_column(x) + "_hi")
                for x in others
            ]
            cells += [
                _interval(r, "detection_rate", "detection_rate_lo", "detection_rate_hi"),
                _interval(r, "delay_median_s", "delay_median_s_lo", "delay_median_s_hi"),
            ]
        cells += [
            _interval(r, "false_alarm_rate", "false_alarm_rate_lo", "false_alarm_rate_hi"),
            _interval(r, "false_alarms_per_hour", "false_alarms_per_hour_lo", "false_alarms_per_hour_hi"),
            _interval(
                r,
                "false_alarm_rate_at_budget",
                "false_alarm_rate_at_budget_lo",
                "false_alarm_rate_at_budget_hi",
            ),
        ]
        if fault:
            pre, post = r["within_3sigma_pre_fault_mean"] or "-", r["within_3sigma_post_fault_mean"] or "-"
            cells += [r["rmse_post_fault_mean"] or "-", f"{pre} / {post}"]
        out.append("| " + " | ".join(cells) + " |")
    return out


def _held_out(suite: Suite, rows: list[dict[str, str]]) -> list[str]:
    """The false-alarm runs at the budget on the held-out fault-free runs, per scenario."""
    from .compute import HELD_OUT

    ids = list(dict.fromkeys(r["scenario"] for r in rows if r["scenario"].endswith(":fault-free")))
    ids += [sc.id for sc in map(load_scenario, suite.scenarios) if sc.fault.kind == "none"]
    b = f"{suite.false_alarm_budget:g}"
    out = [
        "## False alarms at the budget, held out",
        "",
        f"Runs at the evaluation's indices (0..{suite.runs - 1}) of every calibration scenario, never "
        f"used to set a threshold: the share that alarms at the threshold set for budget {b}, with "
        "its Wilson interval, pooled and per scenario (false-alarm runs out of its runs, the rate's "
        "interval). A budget that holds has its share inside the interval.",
        "",
    ]
    head = ["contender", "threshold", f"FA runs @ FA {b}, pooled [95 %]"]
    head += [f"`{i.removeprefix('addsafe-')}`" for i in ids]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    by = {(r["scenario"], r["contender"]): r for r in rows}
    fa = "false_alarm_rate_at_budget"
    for r in [r for r in rows if r["scenario"] == HELD_OUT]:
        cells = [f"`{r['contender']}`", r["threshold_at_budget"] or "-"]
        cells.append(
            _interval(
                r,
                "false_alarm_rate_at_budget",
                "false_alarm_rate_at_budget_lo",
                "false_alarm_rate_at_budget_hi",
            )
        )
        for i in ids:
            x = by.get((i, r["contender"]), {})
            k, n = x.get("false_alarm_runs_at_budget") or "-", x.get("runs") or "-"
            lo, hi = x.get(fa + "_lo"), x.get(fa + "_hi")
            cells.append(f"{k}/{n}" + (f" [{lo}, {hi}]" if lo and hi else ""))
        out.append("| " + " | ".join(cells) + " |")
    return out


def render_readme(suite: Suite, rows: list[dict[str, str]], digest: str, changed: str) -> str:
    """``leaderboard/README.md`` text."""
    b = f"{suite.false_alarm_budget:g}"
    twins = suite.twins()
    per_twin = suite.calibration_runs_per_twin()
    duration = float(np.mean([load_scenario(t).duration_s for t in twins]))
    per_hour = -math.log1p(-suite.false_alarm_budget) / (duration / 3600.0)
    lines = [
        f"<!-- {GENERATED_BY}. CI fails when it is stale: `fddbench leaderboard --check`. -->",
        "# fddbench leaderboard",
        "",
        suite.description,
        "",
        f"- fddbench {__version__}; suite `leaderboard/suite.toml`: {suite.runs} runs per scenario, "
        f"master seed {suite.seed}, {len(suite.contenders)} contenders (detector=tuning); contenders "
        "whose resolved parameters are identical run once and are listed with their aliases.",
        f"- Inputs last changed: {changed} (inputs hash `{digest}`: suite, scenarios, tunings, "
        "detector code, version).",
        f"- **False-alarm budget {b}, over the whole fault-free Monte Carlo**: for each contender "
        f"the harness sets the threshold on its `indicator` so that at most a share {b} of the "
        f"fault-free runs of each flight condition raise an alarm: {per_twin} runs (indices "
        f"{suite.runs}..{suite.runs + per_twin - 1}) of each of the {len(twins)} distinct "
        f"fault-free twins of the evaluated scenarios ({', '.join(f'`{t}`' for t in twins)}; a "
        "twin is the scenario without its fault, and scenarios whose twins fly the same runs "
        "share one), the threshold being the largest of the conditions' own; a failed or "
        "diverged run counts as an alarm. It keeps the contender's own persistence and re-scores "
        "its evaluation runs at that threshold (`@ FA` columns). For "
        f"{duration:g} s runs the budget is {per_hour:.2g} false alarms per flight hour (the rate of "
        f"a Poisson process that alarms in a share {b} of them). Whether it holds beyond the runs "
        'it was set on is shown under "False alarms at the budget, held out". `native` columns '
        'are the contender\'s own decision; "native decision detects nothing" flags a contender '
        "whose calibrated figure is not a decision it makes. `detection @ FA x` at the other "
        "budgets shows the trade-off without one threshold; it can fall at a larger budget, since "
        "a lower threshold starts more episodes before the fault, and an episode that starts "
        "before the fault is a false alarm, not a detection.",
        "- Every run counts: a failed run (`error`, `timeout`, `crashed`) is a miss and a "
        "false-alarm run; a `diverged` run is scored on its samples before the divergence.",
        f"- {RANK_RULE[0].upper()}{RANK_RULE[1:]}.",
        "- Intervals are 95 %: Wilson for rates; for false-alarm episodes per flight hour the union "
        "of a quasi-Poisson interval and a cluster bootstrap over whole runs (episodes cluster "
        "within runs); bootstrap for delays. Zero "
        "false alarms in N runs is an interval up to ~3/N, not a perfect score. Definitions: "
        "`docs/results.md`.",
        "- Scores are computed by CI from the code; contributors submit detectors, not numbers. "
        "`results.csv` holds every figure (plain CSV); `results.json` says how it was made.",
        "",
        "## Overall",
        "",
        "All scenarios pooled: detection over the fault runs, false alarms over all runs.",
        "",
        *_table(suite, [r for r in rows if r["scenario"] == "overall"], fault=True),
        "",
        *_held_out(suite, rows),
    ]
    for s in suite.scenarios:
        sc = load_scenario(s)
        fault = sc.fault.kind != "none"
        lines += ["", f"## {sc.id}", "", sc.description + "."]
        if not fault:
            lines += ["Fault-free: false alarms only, not ranked."]
        lines += [""]
        lines += _table(suite, [r for r in rows if r["scenario"] == sc.id], fault=fault)
    return "\n".join(lines) + "\n"


def _previous_date(readme: Path, digest: str) -> str | None:
    if not readme.exists():
        return None
    m = re.search(r"Inputs last changed: (\d{4}-\d{2}-\d{2}) \(inputs hash `([0-9a-f]+)`", readme.read_text())
    return m.group(1) if m and m.group(2) == digest else None
