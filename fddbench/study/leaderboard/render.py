"""Rendering the leaderboard: ``results.csv``, ``results.json`` and the README's tables."""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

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
            cells += [
                _interval(
                    r,
                    "detection_rate_at_budget",
                    "detection_rate_at_budget_lo",
                    "detection_rate_at_budget_hi",
                ),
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


def render_readme(suite: Suite, rows: list[dict[str, str]], digest: str, changed: str) -> str:
    """``leaderboard/README.md`` text."""
    b = f"{suite.false_alarm_budget:g}"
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
        f"- **False-alarm budget {b}**: for each contender the harness sets the threshold on its "
        f"`indicator` so that at most a share {b} of {suite.calibration_runs} fault-free runs of "
        f"`{suite.calibration_scenario}` (run indices {suite.runs}.."
        f"{suite.runs + suite.calibration_runs - 1}, "
        "disjoint from the evaluation's) raise an alarm, keeping its own persistence, and re-scores "
        "its evaluation runs at that threshold (`@ FA` columns). `native` columns are the contender's "
        "own decision. `detection @ FA x` at the other budgets shows the trade-off without one "
        "threshold; it can fall at a larger budget, since a lower threshold starts more episodes "
        "before the fault, and an episode that starts before the fault is a false alarm, not a "
        "detection.",
        f"- {RANK_RULE.capitalize()}.",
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
