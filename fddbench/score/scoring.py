"""One CSV row from a trial and a detector's output (the scorer stage)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..aot import compiled_unchecked
from ..detector import DetectorOutput
from ..sim.trial import Trial
from . import metrics as m
from .layout import FIELDS


def score_run(
    trial: Trial,
    out: DetectorOutput,
    seconds: float,
    epsilon: float = 0.02,
    merge_gap_s: float = m.DEFAULT_MERGE_GAP_S,
    post_window_s: float = m.DEFAULT_POST_WINDOW_S,
) -> dict[str, Any]:
    """Metrics of one detector on one trial (README, "Results", defines each column).

    The values are those of :func:`score_run_reference`, which composes the definitions of
    :mod:`fddbench.score.metrics`, bit for bit (tests hold them equal on constructed data); the
    counts and times come from one compiled pass (:mod:`fddbench.score.kernels`), when it was
    compiled at install (else the reference scores the row): campaigns score every row.

    Parameters
    ----------
    trial : Trial
        Truth and observations.
    out : DetectorOutput
        Validated output (arrays of the trial's length).
    seconds : float
        Wall time of ``run`` [s]; reported per sample.
    epsilon : float
        Band for the convergence time of the estimate.
    merge_gap_s : float
        Alarm onsets closer than this [s] to the previous alarm sample are one episode.
    post_window_s : float
        Length [s] of the post-fault window of the consistency metrics.
    """
    counts = compiled_unchecked("score_counts")  # every argument conforms: _kernel_array, floats
    if counts is None:  # not compiled at install: numba's JIT would cost more than it saves
        return score_run_reference(trial, out, seconds, epsilon, merge_gap_s, post_window_s)
    t = _kernel_array(trial.observations.t, np.float64)
    t_f = trial.fault_time
    n = len(t)
    has_est = out.estimate is not None
    has_var = has_est and out.variance is not None
    est = _kernel_array(out.estimate, np.float64) if has_est else _EMPTY
    truth = _kernel_array(trial.truth.x[:, 3], np.float64) if has_est else _EMPTY
    var = _kernel_array(out.variance, np.float64) if has_var else _EMPTY
    c = counts(
        t,
        _kernel_array(out.alarm, np.bool_),
        est,
        var,
        truth,
        np.nan if t_f is None else float(t_f),
        float(merge_gap_s),
        m._TOL,
        float(post_window_s),
        float(epsilon),
    )
    if n and c[_F["increasing"]] != 1.0:  # windows that are not index ranges: the definitions
        return score_run_reference(trial, out, seconds, epsilon, merge_gap_s, post_window_s)
    Ts = trial.observations.sample_period_s
    n_pre = int(c[_F["n_pre"]])
    n_post = n - n_pre  # the samples at or after the fault (of a faulty run)
    td = None if math.isnan(c[_F["detection_time"]]) else float(c[_F["detection_time"]])
    delay = None if td is None or t_f is None else max(0.0, td - t_f)
    row: dict[str, Any] = {
        "duration_s": n * Ts,
        "pre_fault_s": (n * Ts) if t_f is None else float(n_pre) * Ts,
        "detected": None if t_f is None else delay is not None,
        "detection_time_s": td,
        "detection_delay_s": delay,
        "false_alarm_episodes": int(c[_F["episodes_pre"]]),
        "alarm_onsets_pre_fault": int(c[_F["onsets_pre"]]),
        "false_alarm_fraction": _share(c[_F["alarm_pre"]], n_pre, 0.0),
        "true_detection_fraction": None if t_f is None else _share(c[_F["alarm_post"]], n_post, None),
        "detector_s_per_sample": seconds / n,
    }
    row.update(m.isolation(bool(row["detected"]), out.fault_class, trial.truth.fault_kind,
                           trial.observations.t, out.fault_labels, row["detection_time_s"], t_f))  # fmt: skip
    if has_est:
        # For increasing t the pre-fault samples are the first n_pre, the post-fault the rest;
        # the kernel sums their squared errors as numpy sums an array (np.mean = sum / size).
        row["rmse_pre_fault"] = math.sqrt(float(c[_F["sq_error_pre"]]) / n_pre) if n_pre else None
        row["rmse_post_fault"] = math.sqrt(float(c[_F["sq_error_post"]]) / n_post) if n_post else None
        conv = c[_F["convergence"]]
        row["convergence_time_s"] = None if math.isnan(conv) else max(0.0, float(conv))
        if has_var:
            start, stop = c[_F["window_start"]], c[_F["window_stop"]]
            row["within_3sigma_pre_fault"] = _share(c[_F["within_pre"]], n_pre, None)
            row["within_3sigma_post_fault"] = None
            row["nees_x4_post_fault"] = None
            if t_f is not None and not math.isnan(start):
                a, b = int(start), int(stop)
                row["within_3sigma_post_fault"] = _share(c[_F["within_window"]], b - a, None)
                # The kernel's sum of (x4_hat - x4)^2 / max(P44, 1e-300) over the window.
                row["nees_x4_post_fault"] = float(c[_F["nees_window"]]) / (b - a)
    return row


def score_run_reference(
    trial: Trial,
    out: DetectorOutput,
    seconds: float,
    epsilon: float = 0.02,
    merge_gap_s: float = m.DEFAULT_MERGE_GAP_S,
    post_window_s: float = m.DEFAULT_POST_WINDOW_S,
) -> dict[str, Any]:
    """:func:`score_run` as the metric definitions of :mod:`fddbench.score.metrics`, composed.

    The readable reference of the compiled scorer, and what it falls back on when the sample
    times are not increasing. Same parameters and row as :func:`score_run`.
    """
    t = trial.observations.t
    t_f = trial.fault_time
    n = len(t)
    Ts = trial.observations.sample_period_s
    row: dict[str, Any] = {
        "duration_s": n * Ts,
        "pre_fault_s": (n * Ts) if t_f is None else float(np.sum(t < t_f - 1e-9)) * Ts,
        **m.detection_metrics(t, out.alarm, t_f, merge_gap_s),
        "detector_s_per_sample": seconds / n,
    }
    row.update(m.isolation(bool(row["detected"]), out.fault_class, trial.truth.fault_kind,
                           trial.observations.t, out.fault_labels, row["detection_time_s"], t_f))  # fmt: skip
    if out.estimate is not None:
        truth = trial.truth.x[:, 3]
        pre, post = m.estimate_rmse(t, out.estimate, truth, t_f)
        row["rmse_pre_fault"], row["rmse_post_fault"] = pre, post
        row["convergence_time_s"] = m.convergence_time(t, out.estimate, t_f, epsilon)
        if out.variance is not None:
            row.update(m.consistency(t, out.estimate, out.variance, truth, t_f, post_window_s))
    return row


_F = {name: i for i, name in enumerate(FIELDS)}
_EMPTY = np.zeros(0)


def _share(count: float, total: int, empty: float | None) -> float | None:
    """``count / total`` as numpy's mean of a boolean array gives it; ``empty`` when none."""
    return float(count) / total if total else empty


def _kernel_array(a: Any, dtype: Any) -> np.ndarray:
    """``a`` as an aligned, writeable, C-contiguous array (the compiled kernel's argument type);
    a copy only when it is not one already."""
    if isinstance(a, np.ndarray) and a.dtype == dtype:
        flags = a.flags
        if flags.c_contiguous and flags.writeable and flags.aligned:
            return a
    return np.array(a, dtype=dtype)
