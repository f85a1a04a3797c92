"""One CSV row from a trial and a detector's output (the scorer stage)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..detector import DetectorOutput
from ..sim.trial import Trial
from . import metrics as m


def score_run(
    trial: Trial,
    out: DetectorOutput,
    seconds: float,
    epsilon: float = 0.02,
    merge_gap_s: float = m.DEFAULT_MERGE_GAP_S,
    post_window_s: float = m.DEFAULT_POST_WINDOW_S,
) -> dict[str, Any]:
    """Metrics of one detector on one trial (README, "Results", defines each column).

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
    t = trial.observations.t
    t_f = trial.fault_time
    n = len(t)
    Ts = trial.observations.sample_period
    row: dict[str, Any] = {
        "duration_s": n * Ts,
        "pre_fault_s": (n * Ts) if t_f is None else float(np.sum(t < t_f - 1e-9)) * Ts,
        **m.detection_metrics(t, out.alarm, t_f, merge_gap_s),
        "detector_s_per_sample": seconds / n,
    }
    row.update(m.isolation(bool(row["detected"]), out.fault_class, trial.truth.fault_kind))
    if out.estimate is not None:
        truth = trial.truth.x[:, 3]
        pre, post = m.estimate_rmse(t, out.estimate, truth, t_f)
        row["rmse_pre_fault"], row["rmse_post_fault"] = pre, post
        row["convergence_time_s"] = m.convergence_time(t, out.estimate, t_f, epsilon)
        if out.variance is not None:
            row.update(m.consistency(t, out.estimate, out.variance, truth, t_f, post_window_s))
    return row
