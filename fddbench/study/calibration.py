"""Threshold calibration on fault-free runs, re-scoring with the calibrated threshold, trade-offs.

A detector's native decision and its threshold are not comparable across detectors. Here the
harness picks, per contender, the threshold on ``indicator`` that meets a false-alarm budget on
fault-free *calibration* runs (run indices past the evaluation's, so no evaluation seed is
ever used), and re-scores the evaluation runs with it, keeping the contender's persistence time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..detector import persistence_samples as detector_persistence
from ..detector import persistent
from ..score import metrics as m
from ..score.results import is_missing


def persistent_max(indicator: np.ndarray, samples: int) -> float:
    """Largest level the indicator exceeds for ``samples`` consecutive samples.

    ``max_k min(indicator[k - samples + 1 .. k])``: a threshold below it raises a persistent alarm.
    """
    x = np.asarray(indicator, dtype=float)
    if samples <= 1 or x.size < samples:
        return float(np.max(x)) if samples <= 1 else -math.inf
    win = np.lib.stride_tricks.sliding_window_view(x, samples)
    return float(np.max(win.min(axis=1)))


def calibrate_threshold(indicators: list[np.ndarray], samples: int, far: float, failures: int = 0) -> float:
    """Threshold such that at most ``floor(far N)`` of the N fault-free runs raise an alarm.

    A run alarms when its indicator stays strictly above the threshold for ``samples`` samples.
    ``failures`` more runs (failed or diverged: counted as false-alarm runs whatever the
    threshold) are part of the N and use up the budget first; with more failures than the
    budget allows, the threshold is +inf (no alarm at all meets it).
    """
    if not indicators and not failures:
        raise ValueError("no calibration runs")
    peaks = np.sort([persistent_max(x, samples) for x in indicators] + [math.inf] * failures)[::-1]
    allowed = math.floor(far * len(peaks) + 1e-9)
    return float(peaks[min(allowed, len(peaks) - 1)])


def persistence_samples(params: dict[str, Any], sample_period_s: float) -> int:
    """Samples of persistence from a tuning's ``persistence_s`` (1 when it has none)."""
    return detector_persistence(float(params.get("persistence_s", 0.0)), sample_period_s)


def rescore(
    row: dict[str, Any],
    indicator: np.ndarray,
    Ts: float,
    threshold: float,
    samples: int,
    merge_gap_s: float = m.DEFAULT_MERGE_GAP_S,
    isolation: tuple[Any, str | None] | None = None,
) -> dict[str, Any]:
    """A copy of ``row`` whose detection metrics use ``indicator > threshold`` (with persistence).

    With ``isolation`` (the run's per-sample labels or None, and its one-string fault class or
    None, as :attr:`CampaignResult.isolations` keeps them) the isolation columns are re-scored
    from the new detection time too; without it they are the native decision's, as the row had.
    A failed row without an indicator (``error``, ``timeout``, ``crashed``) is returned as it
    is: the summary counts it as a miss and a false-alarm run at any threshold. A diverged row
    is re-scored on its prefix (the indicator it kept).
    """
    if row.get("status", "ok") not in ("ok", "diverged") or len(indicator) < 2:
        return dict(row)
    t = np.arange(len(indicator)) * Ts
    raw = row.get("fault_time_s")
    t_f = None if raw is None or is_missing(raw) else float(raw)
    alarm = persistent(np.asarray(indicator) > threshold, samples)
    out = dict(row)
    out.update(m.detection_metrics(t, alarm, t_f, merge_gap_s))
    if isolation is not None:
        labels, fault_class = isolation
        kind = str(row.get("fault_kind") or "none")
        out.update(
            m.isolation(bool(out["detected"]), fault_class, kind, t, labels, out["detection_time_s"], t_f)
        )
    return out


def tradeoff_curve(
    rows: list[dict[str, Any]],
    indicators: dict[tuple, tuple[np.ndarray, float]],
    samples: int,
    levels: int = 40,
    merge_gaps: dict[str, float] | None = None,
) -> list[dict[str, float]]:
    """Detection delay and rates against the threshold (a DET-style curve) for one contender.

    Thresholds span the runs' persistent maxima; each point re-scores every run (with its
    scenario's merge gap from ``merge_gaps``, default 1 s). A row without an indicator (a failed
    run) counts at every threshold as a false-alarm run and, with a fault, as a miss.
    """
    gaps = merge_gaps or {}
    keyed, failed = [], []
    for r in rows:
        key = (r["scenario"], r["contender"], int(r["run"]))
        if r.get("status", "ok") == "ok" and key in indicators:
            keyed.append((r, *indicators[key]))
        else:
            failed.append(r)
    if not keyed:
        return []
    failed_fault = sum(1 for r in failed if not is_missing(r.get("fault_time_s")))
    peaks = np.array([persistent_max(x, samples) for _, x, _ in keyed])
    finite = peaks[np.isfinite(peaks)]
    grid: Any = np.unique(np.quantile(finite, np.linspace(0.0, 1.0, levels))) if finite.size else []
    out = []
    for thr in grid:
        scored = [
            rescore(r, x, Ts, float(thr), samples, gaps.get(r["scenario"], m.DEFAULT_MERGE_GAP_S))
            for r, x, Ts in keyed
        ]
        fault = [s["detected"] for s in scored if s["detected"] is not None] + [False] * failed_fault
        delays = [
            s["detection_delay_s"] for s in scored if s["detected"] and s["detection_delay_s"] is not None
        ]
        alarms = [s["false_alarm_episodes"] > 0 for s in scored] + [True] * len(failed)
        out.append(
            {
                "threshold": float(thr),
                "false_alarm_rate": float(np.mean(alarms)),
                "detection_rate": float(np.mean(fault)) if fault else math.nan,
                "delay_median_s": float(np.median(delays)) if delays else math.nan,
            }
        )
    return out


class CalibrationError(ValueError):
    """A contender's threshold cannot be calibrated (no successful fault-free run)."""


def check_same_fit(contenders: Sequence[Any], *manifests: dict[str, Any]) -> None:
    """Refuse a learning contender whose campaigns hold different fitted states.

    Each campaign fits a learning detector on the same training set; a threshold set on one
    fitted state and applied to another's indicator would mean nothing. So a fit must give the
    same state from the same trials, and this says in one line when it did not.

    Raises
    ------
    InputError
        Naming the contender whose fitted states differ.
    """
    from ..errors import InputError

    for c in contenders:
        hashes = {
            m["training"]["fitted"][c.name]["sha256"]
            for m in manifests
            if c.name in (m.get("training") or {}).get("fitted", {})
        }
        if len(hashes) > 1:
            raise InputError(
                c.name, "fit", "its fit gave different states on the same training runs, so a threshold "
                "calibrated on one cannot score the other", "a deterministic fit (seed any randomness)",
            )  # fmt: skip


def calibrate_contenders(
    contenders: Sequence[Any],
    evaluation: Any,
    calibration: Any,
    far: float,
    suffix: str | None = None,
    per_scenario: bool = False,
) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Calibrate every contender's threshold to ``far`` and re-score its evaluation runs.

    Parameters
    ----------
    contenders : sequence of Contender
        The contenders of both campaigns.
    evaluation, calibration : CampaignResult
        Campaigns run with ``keep_indicators=True``; the calibration one on fault-free runs whose
        indices are disjoint from the evaluation's.
    far : float
        False-alarm budget: share of fault-free calibration runs allowed to raise an alarm.
    suffix : str, optional
        Appended to each contender's label in the re-scored rows (default ``@far=<far>``).
    per_scenario : bool
        Meet the budget on the calibration runs of each scenario, not only on their pool: the
        threshold is the largest of the scenarios' own (recorded as ``binding_scenario``).

    Returns
    -------
    rows : list of dict
        Every evaluation row re-scored at the calibrated thresholds (failed ones unchanged:
        the summary counts them against the contender), under the new labels.
    record : dict
        Per contender: threshold, persistence samples, new label, number of calibration runs.

    Raises
    ------
    CalibrationError
        When a contender has no successful calibration run.
    """
    suffix = f"@far={far:g}" if suffix is None else suffix
    check_same_fit(contenders, evaluation.manifest, calibration.manifest)
    gaps = {sid: v["merge_gap_s"] for sid, v in evaluation.manifest.get("scoring", {}).items()}
    rows: list[dict[str, Any]] = []
    record: dict[str, dict[str, Any]] = {}
    for c in contenders:
        cal = calibration.runs
        mine = cal[cal["contender"] == c.name]
        ok_keys = {(r["scenario"], int(r["run"])) for r in mine[mine["status"] == "ok"].to_dict("records")}
        own: dict[str, list[tuple[np.ndarray, float]]] = {}
        for (sid, name, run), (x, ts) in calibration.indicators.items():
            if name == c.name and (sid, run) in ok_keys:
                own.setdefault(sid if per_scenario else "", []).append((x, ts))
        failed = mine[mine["status"] != "ok"]
        failures = len(failed)
        if not own:
            raise CalibrationError(
                f"{c.name}: no successful fault-free calibration run to set a threshold from"
            )
        samples = persistence_samples(c.describe()["params"], next(iter(own.values()))[0][1])
        # Each scenario's own threshold meets the budget on its runs; the largest meets it on
        # every one of them (and on the pool).
        per = {
            sid: calibrate_threshold(
                [x for x, _ in group],
                samples,
                far,
                int((failed["scenario"] == sid).sum()) if per_scenario else failures,
            )
            for sid, group in own.items()
        }
        binding = max(per, key=lambda k: per[k])
        thr = per[binding]
        label = c.name + suffix
        runs = evaluation.runs
        empty = np.zeros(0)
        for r in runs[runs["contender"] == c.name].to_dict("records"):
            key = (r["scenario"], r["contender"], int(r["run"]))
            x, ts = evaluation.indicators.get(key, (empty, 0.0))
            gap = gaps.get(r["scenario"], m.DEFAULT_MERGE_GAP_S)
            iso = getattr(evaluation, "isolations", {}).get(key)
            rows.append({**rescore(r, x, ts, thr, samples, gap, iso), "contender": label})
        record[c.name] = {
            "threshold": thr,
            "persistence_samples": samples,
            "calibrated_label": label,
            "calibration_runs": sum(len(g) for g in own.values()) + failures,
            "calibration_failures": failures,
            **({"binding_scenario": binding} if per_scenario else {}),
        }
    return rows, record
