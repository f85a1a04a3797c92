"""Computing the leaderboard: campaigns, calibration to one budget, aggregation and ranks."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pandas as pd

from ...score.results import is_missing
from ...score.stats import mcnemar_exact
from ...score.summary import failure_counts, summarise_group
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


#: The ``scenario`` of the rows pooling every held-out fault-free run (the twins and the
#: fault-free evaluated scenarios): the false-alarm rate the budget achieves beyond calibration.
HELD_OUT = "held-out fault-free"


def paired_detections(frame: pd.DataFrame, contender: str, scenario: str | None) -> pd.Series:
    """Whether ``contender`` detected each fault run (failures are misses), by (scenario, run)."""
    if frame.empty:
        return pd.Series(dtype=bool)
    sel = frame[frame["contender"] == contender]
    if scenario is not None:
        sel = sel[sel["scenario"] == scenario]
    flags = failure_counts(sel)
    fault = sel[flags["fault"]]
    index = pd.MultiIndex.from_arrays([fault["scenario"].astype(str), fault["run"].astype(int)])
    return pd.Series(flags.loc[fault.index, "detected"].to_numpy(bool), index=index)


def rank_groups(order: list[str], detections: dict[str, pd.Series], alpha: float = 0.05) -> dict[str, int]:
    """Competition ranks in which statistically indistinguishable contenders share one.

    ``order`` is best first. The best unranked contender opens a group; each contender after it
    is compared with it by the exact McNemar test on the runs both have, the p-values are
    Holm-corrected over those comparisons, and every contender not significantly different
    joins the group. The group's rank is one plus the number of contenders ranked before it.
    """
    ranks: dict[str, int] = {}
    remaining = list(order)
    while remaining:
        best, rest = remaining[0], remaining[1:]
        tests = []
        for name in rest:
            a, b = detections.get(best, pd.Series(dtype=bool)), detections.get(name, pd.Series(dtype=bool))
            both = a.index.intersection(b.index)
            if len(both) == 0:
                tests.append((0.0, name))  # nothing to pair: not shown to be a tie
                continue
            da, db = a.loc[both].to_numpy(bool), b.loc[both].to_numpy(bool)
            tests.append((mcnemar_exact(int(np.sum(da & ~db)), int(np.sum(~da & db))), name))
        tied = set(rest)
        for j, (p, name) in enumerate(sorted(tests)):
            if p <= alpha / (len(tests) - j):
                tied.discard(name)
            else:  # Holm stops at the first hypothesis it cannot reject
                break
        group = [best] + [n for n in rest if n in tied]
        rank = len(ranks) + 1
        for name in group:
            ranks[name] = rank
        remaining = [n for n in remaining if n not in group]
    return ranks


def _campaigns(suite: Suite, contenders: list[Contender], common: dict[str, Any]) -> tuple[Any, Any, Any]:
    """The evaluation, the pooled fault-free calibration and the held-out twins' runs.

    Evaluation: ``runs`` runs (indices ``0 .. runs - 1``) of each scenario. Calibration: each twin
    at indices ``runs ..``. Held-out: the twins that are not evaluated themselves, at the
    evaluation's indices (never used to calibrate); a fault-free evaluated scenario's own
    evaluation runs are its held-out runs.
    """
    res = run_campaign(contenders, suite.scenarios, runs=suite.runs, **common)
    twins = suite.twins()
    cal = run_campaign(
        contenders, twins, runs=suite.calibration_runs_per_twin(), first_run=suite.runs, **common
    )
    derived = [t for t in twins if t not in suite.scenarios]
    held = run_campaign(contenders, derived, runs=suite.runs, **common) if derived else None
    return res, cal, held


def compute(
    suite: Suite, jobs: int | None = None, progress=None
) -> tuple[list[dict[str, str]], dict[str, Any]]:
    """Run the suite; return the formatted, ranked rows and the calibration record.

    Every unique contender runs the evaluation, the pooled fault-free calibration and the
    held-out twins (:func:`_campaigns`); its threshold on ``indicator`` is set to meet each
    budget on the pooled calibration runs, and its evaluation and held-out runs are re-scored
    at that threshold. The rows: each evaluated scenario, ``overall``, then each derived twin
    (held-out false alarms at the budget).
    """
    from ...detect.sandbox.confine import FULL, isolation_level
    from ...errors import InputError

    level = isolation_level()
    if level != FULL:
        raise InputError(
            "fddbench leaderboard", "", f"needs the sandbox's full isolation; this machine gives {level}",
            "run as root on Linux 6.12 or newer with Landlock enabled",
        )  # fmt: skip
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
    res, cal, held = _campaigns(suite, contenders, common)
    evaluated = res if held is None else _merged(res, held)
    budgets = list(dict.fromkeys([suite.false_alarm_budget, *suite.tradeoff_budgets]))
    rescored: dict[float, pd.DataFrame] = {}
    thresholds: dict[str, dict[str, float]] = {c.name: {} for c in contenders}
    binding: dict[str, dict[str, str]] = {}
    for b in budgets:
        rows, calibrated = calibrate_contenders_tolerant(contenders, evaluated, cal, b)
        rescored[b] = pd.DataFrame(rows)
        for name, rec in calibrated.items():
            thresholds[name][f"{b:g}"] = rec["threshold"]
            binding.setdefault(name, {})[f"{b:g}"] = rec["binding_scenario"]

    def at(b: float, scope: str | list[str], name: str) -> pd.DataFrame:
        f = rescored[b]
        if f.empty:
            return f
        where = f["scenario"].isin(scope) if isinstance(scope, list) else f["scenario"] == scope
        return f[(f["contender"] == name) & where]

    loaded = [load_scenario(s) for s in suite.scenarios]
    sids = [sc.id for sc in loaded]
    fault_free = {sc.id for sc in loaded if sc.fault.kind == "none"}
    twin_ids = [load_scenario(t).id for t in suite.twins() if t not in suite.scenarios]
    runs = evaluated.runs
    cols = suite.columns()
    out_rows = []
    budget = suite.false_alarm_budget
    pools = {"overall": sids, HELD_OUT: twin_ids + [s for s in sids if s in fault_free]}
    for sid in [*sids, "overall", *twin_ids, HELD_OUT]:
        block = []
        for c in contenders:
            sel = runs["contender"] == c.name
            g = (
                runs[sel & runs["scenario"].isin(pools[sid])]
                if sid in pools
                else runs[sel & (runs["scenario"] == sid)]
            )
            agg = summarise_group(g)
            agg.update(scenario=sid, aliases=aliases[c.name])
            cal_rows = at(budget, pools.get(sid, sid), c.name)
            if len(cal_rows):
                at_b = summarise_group(cal_rows)
                for k in ("detection_rate", "false_alarm_rate"):
                    for suffix in ("", "_lo", "_hi"):
                        agg[f"{k}_at_budget{suffix}"] = at_b.get(f"{k}{suffix}")
                agg["delay_median_at_budget_s"] = at_b.get("delay_median_s")
                agg["delay_median_at_budget_s_lo"] = at_b.get("delay_median_s_lo")
                agg["delay_median_at_budget_s_hi"] = at_b.get("delay_median_s_hi")
                agg["threshold_at_budget"] = thresholds[c.name].get(f"{budget:g}")
                agg["false_alarm_runs_at_budget"] = at_b.get("false_alarm_runs")
                agg["detected_runs_at_budget"] = at_b.get("detected_runs")
                if at_b.get("isolated_runs"):  # only contenders that name fault kinds
                    agg["isolated_runs_at_budget"] = at_b.get("isolated_runs")
                    for suffix in ("", "_lo", "_hi"):
                        agg[f"isolation_rate_at_budget{suffix}"] = at_b.get(f"isolation_rate{suffix}")
                    agg["isolation_delay_median_at_budget_s"] = at_b.get("isolation_delay_median_s")
            for tb in suite.tradeoff_budgets:
                t_rows = at(tb, pools.get(sid, sid), c.name)
                if len(t_rows):
                    t_agg = summarise_group(t_rows)
                    for suffix in ("", "_lo", "_hi"):
                        agg[budget_column(tb) + suffix] = t_agg.get("detection_rate" + suffix)
            if agg.get("fault_runs") and agg.get("detected_runs") == 0:
                agg["flags"] = "native decision detects nothing"
            block.append({name: _fmt(agg.get(name), spec) for name, spec in cols if name != "rank"})
        if sid in fault_free or sid in twin_ids or sid == HELD_OUT:
            out_rows += [{"rank": "", **r} for r in block]
            continue
        block.sort(key=_rank_key)
        order = [r["contender"] for r in block]
        detections = {n: paired_detections(at(budget, pools.get(sid, sid), n), n, None) for n in order}
        ranks = rank_groups(order, detections)
        out_rows += [{"rank": str(ranks[r["contender"]]), **r} for r in block]
    per_twin = suite.calibration_runs_per_twin()
    record: dict[str, Any] = {
        "false_alarm_budget": budget,
        "budget_definition": "share of the fault-free calibration runs of each calibration "
        "scenario with at least one alarm episode (a failed or diverged run counts as one); the "
        "threshold is the largest of the scenarios' own",
        "calibration_scenarios": list(suite.twins()),
        "calibration_runs_per_scenario": per_twin,
        "calibration_run_indices": [suite.runs, suite.runs + per_twin - 1],
        "held_out_scenarios": twin_ids + [s for s in sids if s in fault_free],
        "held_out_run_indices": [0, suite.runs - 1],
        "thresholds": thresholds,
        "binding_scenario": binding,
        "confusion_at_budget": confusion_at_budget(rescored[budget], [c.name for c in contenders]),
        # Measured, so machine-dependent: written apart (cost.md), never in the checked files.
        "_cost": cost_table(res.runs, [c.name for c in contenders], aliases),
    }
    return out_rows, record


def confusion_at_budget(rows: pd.DataFrame, names: list[str]) -> dict[str, list[list[Any]]]:
    """Per contender that names kinds: ``[true kind, named kind, runs]`` over its fault runs
    detected at the budget (``""``: detected, no kind named), in a stable order."""
    out: dict[str, list[list[Any]]] = {}
    if rows.empty or "isolated_kind" not in rows:
        return out
    for n in names:
        g = rows[(rows["contender"] == n) & rows["detected"].eq(True)]
        kinds = g["isolated_kind"].map(lambda v: "" if v is None or is_missing(v) else str(v))
        if not (kinds != "").any():
            continue
        counts = pd.DataFrame({"true": g["fault_kind"].astype(str), "named": kinds}).value_counts()
        out[n] = [[t, k, int(v)] for (t, k), v in sorted(counts.items())]
    return out


def cost_table(runs: pd.DataFrame, names: list[str], aliases: dict[str, str]) -> list[dict[str, Any]]:
    """Per contender: the median and the worst 99.9th percentile of the per-sample cost, in us.

    From the evaluation runs' ``step_s_median`` / ``step_s_p999`` (measured in the sandbox
    child: a streaming step, or the run's CPU time per sample), and the ratio to ``ekf``'s median.
    """
    out: list[dict[str, Any]] = []
    for n in names:
        g = runs[(runs["contender"] == n) & (runs["status"] == "ok")]
        med = pd.to_numeric(g.get("step_s_median"), errors="coerce").dropna()
        p999 = pd.to_numeric(g.get("step_s_p999"), errors="coerce").dropna()
        out.append({"contender": n, "aliases": aliases.get(n, ""), "runs": len(g),
                    "median_us": float(med.median() * 1e6) if len(med) else math.nan,
                    "p999_max_us": float(p999.max() * 1e6) if len(p999) else math.nan})  # fmt: skip
    ref = next((r["median_us"] for r in out if r["contender"] == "ekf"), math.nan)
    for r in out:
        r["ratio"] = r["median_us"] / ref if ref == ref and ref > 0 else math.nan
    return sorted(out, key=lambda r: (r["median_us"] != r["median_us"], r["median_us"]))


def _merged(a: Any, b: Any) -> Any:
    """One campaign result holding the rows and indicators of two (the evaluation and the held-out twins)."""
    import dataclasses

    scoring = {**a.manifest.get("scoring", {}), **b.manifest.get("scoring", {})}
    return dataclasses.replace(
        a,
        runs=pd.concat([a.runs, b.runs], ignore_index=True),
        indicators={**a.indicators, **b.indicators},
        isolations={**a.isolations, **b.isolations},
        manifest={**a.manifest, "scoring": scoring},
    )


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
            r, rec = calibrate_contenders([c], res, cal, budget, suffix="", per_scenario=True)
        except CalibrationError:
            continue
        rows += r
        record.update(rec)
    return rows, record
