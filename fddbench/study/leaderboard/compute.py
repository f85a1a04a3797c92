"""Computing the leaderboard: campaigns, calibration to one budget, aggregation and ranks."""

from __future__ import annotations

import json
import math
from typing import Any

import pandas as pd

from ...score.summary import summarise_group
from ...sim.scenario import load_scenario
from ..calibration import CalibrationError, calibrate_contenders
from ..campaign import Contender, run_campaign
from .suite import Suite, budget_column


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if spec == "s":
        return str(value)
    if spec == "d":
        return str(int(value))
    return format(float(value), spec)


def unique_contenders(contenders: tuple[Contender, ...]) -> list[tuple[Contender, list[str]]]:
    """Contenders whose detector and resolved parameters are identical, run once: (first, aliases)."""
    groups: dict[str, tuple[Contender, list[str]]] = {}
    for c in contenders:
        key = json.dumps([c.detector, c.describe()["params"]], sort_keys=True, default=str)
        if key in groups:
            groups[key][1].append(c.name)
        else:
            groups[key] = (c, [])
    return list(groups.values())


def _rank_key(row: dict[str, str]) -> tuple[float, float]:
    def num(name: str, missing: float) -> float:
        v = row.get(name, "")
        return float(v) if v != "" else missing

    return (-num("detection_rate_at_budget", -1.0), num("delay_median_at_budget_s", math.inf))


def compute(
    suite: Suite, jobs: int | None = None, progress=None
) -> tuple[list[dict[str, str]], dict[str, Any]]:
    """Run the suite; return the formatted, ranked rows and the calibration record.

    Every unique contender runs the evaluation (``runs`` per scenario) and the fault-free
    calibration runs (indices ``runs .. runs + calibration_runs - 1`` of the calibration
    scenario, so no evaluation seed is reused); its threshold on ``indicator`` is set to meet
    each budget there, and its evaluation runs are re-scored at that threshold.
    """
    unique = unique_contenders(suite.contenders)
    contenders = [c for c, _ in unique]
    aliases = {c.name: " ".join(a) for c, a in unique}
    common = dict(
        seed=suite.seed,
        jobs=jobs,
        progress=progress,
        keep_indicators=True,
        merge_gap_s=suite.merge_gap_s,
        post_window_s=suite.post_window_s,
    )
    res = run_campaign(contenders, suite.scenarios, runs=suite.runs, **common)
    cal = run_campaign(
        contenders, [suite.calibration_scenario], runs=suite.calibration_runs, first_run=suite.runs, **common
    )
    budgets = list(dict.fromkeys([suite.false_alarm_budget, *suite.tradeoff_budgets]))
    rescored: dict[float, pd.DataFrame] = {}
    thresholds: dict[str, dict[str, float]] = {c.name: {} for c in contenders}
    for b in budgets:
        rows, calibrated = calibrate_contenders_tolerant(contenders, res, cal, b)
        rescored[b] = pd.DataFrame(rows)
        for name, rec in calibrated.items():
            thresholds[name][f"{b:g}"] = rec["threshold"]

    def at(b: float, sid: str | None, name: str) -> pd.DataFrame:
        f = rescored[b]
        if f.empty:
            return f
        sel = f["contender"] == name
        return f[sel & (f["scenario"] == sid)] if sid is not None else f[sel]

    loaded = [load_scenario(s) for s in suite.scenarios]
    sids = [sc.id for sc in loaded]
    fault_free = {sc.id for sc in loaded if sc.fault.kind == "none"}
    runs = res.runs
    cols = suite.columns()
    out_rows = []
    for sid in [*sids, "overall"]:
        block = []
        for c in contenders:
            sel = runs["contender"] == c.name
            g = runs[sel & (runs["scenario"] == sid)] if sid != "overall" else runs[sel]
            agg = summarise_group(g)
            agg.update(scenario=sid, aliases=aliases[c.name])
            scope = None if sid == "overall" else sid
            cal_rows = at(suite.false_alarm_budget, scope, c.name)
            if len(cal_rows):
                at_b = summarise_group(cal_rows)
                for k in ("detection_rate", "false_alarm_rate"):
                    for suffix in ("", "_lo", "_hi"):
                        agg[f"{k}_at_budget{suffix}"] = at_b.get(f"{k}{suffix}")
                agg["delay_median_at_budget_s"] = at_b.get("delay_median_s")
                agg["delay_median_at_budget_s_lo"] = at_b.get("delay_median_s_lo")
                agg["delay_median_at_budget_s_hi"] = at_b.get("delay_median_s_hi")
                agg["threshold_at_budget"] = thresholds[c.name].get(f"{suite.false_alarm_budget:g}")
            for tb in suite.tradeoff_budgets:
                t_rows = at(tb, scope, c.name)
                if len(t_rows):
                    t_agg = summarise_group(t_rows)
                    for suffix in ("", "_lo", "_hi"):
                        agg[budget_column(tb) + suffix] = t_agg.get("detection_rate" + suffix)
            block.append({name: _fmt(agg.get(name), spec) for name, spec in cols if name != "rank"})
        if sid in fault_free:
            out_rows += [{"rank": "", **r} for r in block]
            continue
        block.sort(key=_rank_key)
        prev, rank = None, 0
        for i, r in enumerate(block, start=1):
            key = _rank_key(r)
            rank = rank if key == prev else i
            prev = key
            out_rows.append({"rank": str(rank), **r})
    record: dict[str, Any] = {
        "false_alarm_budget": suite.false_alarm_budget,
        "budget_definition": "share of fault-free calibration runs with at least one alarm episode",
        "calibration_scenario": suite.calibration_scenario,
        "calibration_run_indices": [suite.runs, suite.runs + suite.calibration_runs - 1],
        "thresholds": thresholds,
    }
    return out_rows, record


def calibrate_contenders_tolerant(
    contenders: list[Contender], res: Any, cal: Any, budget: float
) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """:func:`calibrate_contenders` per contender, leaving out one that has no calibration run.

    A contender whose every calibration run failed has no threshold; its at-budget cells stay
    empty (its failed runs show in ``failed_runs``) instead of hiding everyone else's results.
    """
    rows: list[dict[str, Any]] = []
    record: dict[str, dict[str, Any]] = {}
    for c in contenders:
        try:
            r, rec = calibrate_contenders([c], res, cal, budget, suffix="")
        except CalibrationError:
            continue
        rows += r
        record.update(rec)
    return rows, record
