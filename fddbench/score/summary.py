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
    "failed_rate",
    "diverged_runs",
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
    "isolation_delay_median_s",
    "isolation_delay_median_s_lo",
    "isolation_delay_median_s_hi",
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
    "step_s_median",
    "step_s_p999_max",
)


def _named(rows: pd.DataFrame) -> pd.Series:
    """Rows whose detector named a fault kind (an empty cell names none)."""
    if "isolated_kind" not in rows:
        return pd.Series(False, index=rows.index)
    kind = rows["isolated_kind"]
    return kind.notna() & (kind.astype(str).str.strip() != "")


def _mean(s: pd.Series) -> float:
    v = pd.to_numeric(s, errors="coerce").dropna()
    return float(v.mean()) if len(v) else math.nan


def _true(s: pd.Series) -> pd.Series:
    return s.astype(str).str.lower() == "true"


def _col(g: pd.DataFrame, name: str) -> pd.Series:
    """Column ``name`` of ``g``, or an empty one (rows built by hand may lack a metric)."""
    return g[name] if name in g else pd.Series(math.nan, index=g.index, dtype=object)


def _num(g: pd.DataFrame, name: str) -> pd.Series:
    return pd.to_numeric(_col(g, name), errors="coerce")


def _median(values: Any) -> float:
    v = pd.to_numeric(values, errors="coerce").dropna() if values is not None else []
    return float(np.median(v)) if len(v) else math.nan


def _max(values: Any) -> float:
    v = pd.to_numeric(values, errors="coerce").dropna() if values is not None else []
    return float(np.max(v)) if len(v) else math.nan


def failure_counts(g: pd.DataFrame) -> pd.DataFrame:
    """Per run of ``g``: whether it counts as detected and as a false-alarm run, failures included.

    No contender can rise by failing: a fault run is detected only when an alarm came at or
    after the onset on the samples scored (all of an ``ok`` run, the prefix of a ``diverged``
    one); an ``error``, ``timeout`` or ``crashed`` run is a miss. A run is a false-alarm run
    when its scored samples hold a false-alarm episode, when it failed without scored samples,
    or when it diverged before its fault (or in a fault-free run). Such a failure adds one
    false-alarm episode to the per-hour rate, over the run's pre-fault flight time (a failed
    run's, or a diverged run's scored part).

    Returns
    -------
    DataFrame
        Columns ``fault`` (a fault run), ``detected``, ``fa_run`` and ``episodes`` (false-alarm
        episodes, a counted failure as one), on ``g``'s index.
    """
    status = g["status"].astype(str)
    fault_t = _num(g, "fault_time_s")
    scored = (status == "ok") | ((status == "diverged") & _col(g, "duration_s").notna())
    episodes = _num(g, "false_alarm_episodes").fillna(0).where(scored, 0)
    diverged_at = _num(g, "diverged_at_s")
    early_divergence = (status == "diverged") & (fault_t.isna() | (diverged_at < fault_t - 1e-9))
    failed_unscored = ~status.isin(["ok"]) & ~scored
    counted_failure = (failed_unscored | early_divergence) & (episodes == 0)
    return pd.DataFrame(
        {
            "fault": fault_t.notna(),
            "detected": fault_t.notna() & scored & _true(_col(g, "detected")),
            "fa_run": (episodes > 0) | counted_failure,
            "episodes": episodes + counted_failure.astype(int),
            "hours": _num(g, "pre_fault_s").fillna(0) / 3600.0,
        },
        index=g.index,
    )


def summarise_group(g: pd.DataFrame) -> dict[str, Any]:
    """Aggregates of one (scenario, contender) group of run rows.

    Every run counts (:func:`failure_counts`): detection over all fault runs, false alarms over
    all runs, a failure as a miss and as a false-alarm run. Rates use Wilson 95 % intervals
    (zero in N is an upper bound ~3/N, not zero); false-alarm episodes per pre-fault flight
    hour use an interval that resamples whole runs (episodes cluster within runs; see
    :func:`clustered_rate_interval`); delay statistics use seeded bootstrap intervals over the
    detected runs. The estimation metrics are means over the runs that have them.
    """
    first = g.iloc[0]
    status = g["status"].astype(str)
    flags = failure_counts(g)
    # The groups of rows as masks, each column taken where needed (not copies of the frame).
    ok = status.isin(["ok", "diverged"]).to_numpy()
    fault = flags["fault"].to_numpy(dtype=bool)
    detected = flags["detected"].to_numpy(dtype=bool)
    scored_fault = ok & fault

    def col(name: str, rows: np.ndarray) -> pd.Series:
        return _col(g, name)[rows]

    delays = pd.to_numeric(col("detection_delay_s", detected), errors="coerce").dropna().to_numpy()
    episodes = flags["episodes"].to_numpy(dtype=float)
    run_hours = flags["hours"].to_numpy(dtype=float)
    fa_runs = int(flags["fa_run"].sum())
    fa_total = int(episodes.sum())
    hours = float(run_hours.sum())
    failed = int((status != "ok").sum())
    n_fault, n_detected = int(fault.sum()), int(detected.sum())
    row: dict[str, Any] = {
        "scenario": first["scenario"],
        "contender": first["contender"],
        "detector": first["detector"],
        "tuning": first["tuning"],
        "runs": len(g),
        "ok_runs": len(g) - failed,
        "failed_runs": failed,
        "failed_rate": failed / len(g),
        "diverged_runs": int((status == "diverged").sum()),
        "fault_runs": n_fault,
        "detected_runs": n_detected,
        "false_alarm_runs": fa_runs,
        "false_alarm_episodes": fa_total,
        "alarm_onsets_pre_fault": int(
            pd.to_numeric(col("alarm_onsets_pre_fault", ok), errors="coerce").fillna(0).sum()
        ),
        "pre_fault_hours": hours,
    }
    if n_fault:
        lo, hi = wilson_interval(n_detected, n_fault)
        row.update(detection_rate=n_detected / n_fault, detection_rate_lo=lo, detection_rate_hi=hi)
    lo, hi = wilson_interval(fa_runs, len(g))
    row.update(false_alarm_rate=fa_runs / len(g), false_alarm_rate_lo=lo, false_alarm_rate_hi=hi)
    if hours > 0:
        lo, hi = clustered_rate_interval(episodes, run_hours)
        row.update(
            false_alarms_per_hour=fa_total / hours, false_alarms_per_hour_lo=lo, false_alarms_per_hour_hi=hi
        )
    named = detected & _named(g).to_numpy(dtype=bool)
    if named.any():
        # Among the detected runs, named or not: naming a kind rarely must not look precise.
        right = int((col("isolated_correctly", named).astype(str).str.lower() == "true").sum())
        lo, hi = wilson_interval(right, n_detected)
        row.update(isolated_runs=int(named.sum()), isolation_rate=right / n_detected, isolation_rate_lo=lo,
                   isolation_rate_hi=hi)  # fmt: skip
        iso = pd.to_numeric(col("isolation_delay_s", named), errors="coerce").dropna().to_numpy()
        if iso.size:
            ((lo, hi),) = bootstrap_intervals(iso, [np.median])
            row.update(isolation_delay_median_s=float(np.median(iso)), isolation_delay_median_s_lo=lo,
                       isolation_delay_median_s_hi=hi)  # fmt: skip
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
    scored = scored_fault.any()
    conv = pd.to_numeric(col("convergence_time_s", scored_fault), errors="coerce").dropna() if scored else []
    row.update(
        rmse_pre_fault_mean=_mean(col("rmse_pre_fault", ok)),
        rmse_post_fault_mean=_mean(col("rmse_post_fault", ok)),
        convergence_time_median_s=float(np.median(conv)) if len(conv) else math.nan,
        within_3sigma_pre_fault_mean=_mean(col("within_3sigma_pre_fault", ok)),
        within_3sigma_post_fault_mean=_mean(col("within_3sigma_post_fault", scored_fault))
        if scored
        else math.nan,
        nees_x4_post_fault_mean=_mean(col("nees_x4_post_fault", scored_fault)) if scored else math.nan,
        detector_s_per_sample_mean=_mean(col("detector_s_per_sample", ok)),
        step_s_median=_median(col("step_s_median", ok)),
        step_s_p999_max=_max(col("step_s_p999", ok)),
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
    ok = runs[(runs["status"] == "ok") & _named(runs)]
    if ok.empty:
        return pd.DataFrame(columns=cols)
    g = ok.groupby(["contender", "fault_kind", "isolated_kind"], sort=False).size().reset_index(name="runs")
    return g.rename(columns={"fault_kind": "true_kind"})[cols]
