"""Aggregates per (scenario, contender) with intervals: the ``summary.csv`` rows."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd

from .stats import bootstrap_intervals, clustered_rate_interval, p95, wilson_interval

SUMMARY_COLUMNS = (
    "scenario",
    "contender",
    "detector",
    "tuning",
    "runs",
    "ok_runs",
    "failed_runs",
    "fault_runs",
    "detected_runs",
    "detection_rate",
    "detection_rate_lo",
    "detection_rate_hi",
    "false_alarm_runs",
    "false_alarm_rate",
    "false_alarm_rate_lo",
    "false_alarm_rate_hi",
    "false_alarm_episodes",
    "alarm_onsets_pre_fault",
    "pre_fault_hours",
    "false_alarms_per_hour",
    "false_alarms_per_hour_lo",
    "false_alarms_per_hour_hi",
    "isolated_runs",
    "isolation_rate",
    "isolation_rate_lo",
    "isolation_rate_hi",
    "delay_median_s",
    "delay_median_s_lo",
    "delay_median_s_hi",
    "delay_mean_s",
    "delay_mean_s_lo",
    "delay_mean_s_hi",
    "delay_p95_s",
    "delay_p95_s_lo",
    "delay_p95_s_hi",
    "rmse_pre_fault_mean",
    "rmse_post_fault_mean",
    "convergence_time_median_s",
    "within_3sigma_pre_fault_mean",
    "within_3sigma_post_fault_mean",
    "nees_x4_post_fault_mean",
    "detector_s_per_sample_mean",
)


def _mean(s: pd.Series) -> float:
    v = pd.to_numeric(s, errors="coerce").dropna()
    return float(v.mean()) if len(v) else math.nan


def summarise_group(g: pd.DataFrame) -> dict[str, Any]:
    """Aggregates of one (scenario, contender) group of run rows.

    Rates use Wilson 95 % intervals over ok runs (zero in N is an upper bound ~3/N, not zero);
    false-alarm episodes per pre-fault flight hour use an interval that resamples whole runs
    (episodes cluster within runs; see :func:`clustered_rate_interval`); delay statistics use
    seeded percentile-bootstrap intervals over the detected runs.
    """
    first = g.iloc[0]
    ok = g[g["status"] == "ok"]
    fault = ok[ok["fault_time_s"].notna()]
    detected = fault[fault["detected"].astype(str).str.lower() == "true"]
    delays = pd.to_numeric(detected["detection_delay_s"], errors="coerce").dropna().to_numpy()
    episodes = pd.to_numeric(ok["false_alarm_episodes"], errors="coerce").fillna(0).to_numpy()
    run_hours = pd.to_numeric(ok["pre_fault_s"], errors="coerce").fillna(0).to_numpy() / 3600.0
    fa_runs = int((episodes > 0).sum())
    fa_total = int(episodes.sum())
    hours = float(run_hours.sum())
    row: dict[str, Any] = {
        "scenario": first["scenario"],
        "contender": first["contender"],
        "detector": first["detector"],
        "tuning": first["tuning"],
        "runs": len(g),
        "ok_runs": len(ok),
        "failed_runs": len(g) - len(ok),
        "fault_runs": len(fault),
        "detected_runs": len(detected),
        "false_alarm_runs": fa_runs,
        "false_alarm_episodes": fa_total,
        "alarm_onsets_pre_fault": int(
            pd.to_numeric(ok["alarm_onsets_pre_fault"], errors="coerce").fillna(0).sum()
        ),
        "pre_fault_hours": hours,
    }
    if len(fault):
        lo, hi = wilson_interval(len(detected), len(fault))
        row.update(detection_rate=len(detected) / len(fault), detection_rate_lo=lo, detection_rate_hi=hi)
    if len(ok):
        lo, hi = wilson_interval(fa_runs, len(ok))
        row.update(false_alarm_rate=fa_runs / len(ok), false_alarm_rate_lo=lo, false_alarm_rate_hi=hi)
    if hours > 0:
        lo, hi = clustered_rate_interval(episodes, run_hours)
        row.update(
            false_alarms_per_hour=fa_total / hours, false_alarms_per_hour_lo=lo, false_alarms_per_hour_hi=hi
        )
    named = detected[detected["isolated_kind"].notna()] if "isolated_kind" in detected else detected.iloc[0:0]
    if len(named):
        right = int((named["isolated_correctly"].astype(str).str.lower() == "true").sum())
        lo, hi = wilson_interval(right, len(named))
        row.update(isolated_runs=len(named), isolation_rate=right / len(named), isolation_rate_lo=lo,
                   isolation_rate_hi=hi)  # fmt: skip
    if delays.size:
        stats: tuple[tuple[str, Callable[..., Any]], ...] = (
            ("median", np.median),
            ("mean", np.mean),
            ("p95", p95),
        )
        intervals = bootstrap_intervals(delays, [fn for _, fn in stats])
        for (name, fn), (lo, hi) in zip(stats, intervals, strict=True):
            row[f"delay_{name}_s"] = float(fn(delays))
            row[f"delay_{name}_s_lo"], row[f"delay_{name}_s_hi"] = lo, hi
    conv = pd.to_numeric(fault.get("convergence_time_s"), errors="coerce").dropna() if len(fault) else []
    row.update(
        rmse_pre_fault_mean=_mean(ok["rmse_pre_fault"]),
        rmse_post_fault_mean=_mean(ok["rmse_post_fault"]),
        convergence_time_median_s=float(np.median(conv)) if len(conv) else math.nan,
        within_3sigma_pre_fault_mean=_mean(ok["within_3sigma_pre_fault"]),
        within_3sigma_post_fault_mean=_mean(fault["within_3sigma_post_fault"]) if len(fault) else math.nan,
        nees_x4_post_fault_mean=_mean(fault["nees_x4_post_fault"]) if len(fault) else math.nan,
        detector_s_per_sample_mean=_mean(ok["detector_s_per_sample"]),
    )
    return row


def summarise(
    runs: pd.DataFrame, scenario_order: list[str] | None = None, contender_order: list[str] | None = None
) -> pd.DataFrame:
    """One summary row per (scenario, contender), in the given orders."""
    if runs.empty:
        return pd.DataFrame(columns=list(SUMMARY_COLUMNS))
    scenario_order = scenario_order or list(dict.fromkeys(runs["scenario"]))
    contender_order = contender_order or list(dict.fromkeys(runs["contender"]))
    rows = []
    for s in scenario_order:
        for c in contender_order:
            g = runs[(runs["scenario"] == s) & (runs["contender"] == c)]
            if len(g):
                rows.append(summarise_group(g))
    return pd.DataFrame(rows).reindex(columns=list(SUMMARY_COLUMNS))


def summarise_overall(runs: pd.DataFrame, contender_order: list[str] | None = None) -> pd.DataFrame:
    """One row per contender with every scenario pooled (``scenario = "overall"``)."""
    contender_order = contender_order or list(dict.fromkeys(runs["contender"]))
    rows = []
    for c in contender_order:
        g = runs[runs["contender"] == c]
        if len(g):
            row = summarise_group(g)
            row["scenario"] = "overall"
            rows.append(row)
    return pd.DataFrame(rows).reindex(columns=list(SUMMARY_COLUMNS))


def confusion_matrix(runs: pd.DataFrame) -> pd.DataFrame:
    """Isolation confusion counts: one row per (contender, true kind, named kind) over the
    detected fault runs whose detector named a kind; empty when no contender isolates."""
    cols = ["contender", "true_kind", "isolated_kind", "runs"]
    if "isolated_kind" not in runs:
        return pd.DataFrame(columns=cols)
    ok = runs[(runs["status"] == "ok") & runs["isolated_kind"].notna() & (runs["isolated_kind"] != "")]
    if ok.empty:
        return pd.DataFrame(columns=cols)
    g = ok.groupby(["contender", "fault_kind", "isolated_kind"], sort=False).size().reset_index(name="runs")
    return g.rename(columns={"fault_kind": "true_kind"})[cols]
