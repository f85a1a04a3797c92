"""One CSV row from a trial and a detector's output (the scorer stage)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..detector import DetectorOutput, output_problem
from ..sim.trial import Trial
from . import metrics as m


def score_run(trial: Trial, out: DetectorOutput, seconds: float, epsilon: float = 0.02) -> dict[str, Any]:
    """Metrics of one detector on one trial (see DESIGN.md, "Metrics").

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
    """
    t = trial.observations.t
    t_f = trial.fault_time
    n = len(t)
    Ts = trial.observations.sample_period
    delay = m.detection_delay(t, out.alarm, t_f)
    row: dict[str, Any] = {
        "duration_s": n * Ts,
        "pre_fault_s": (n * Ts) if t_f is None else float(np.sum(t < t_f - 1e-9)) * Ts,
        "detected": None if t_f is None else delay is not None,
        "detection_time_s": m.detection_time(t, out.alarm, t_f),
        "detection_delay_s": delay,
        "false_alarms": m.false_alarms(t, out.alarm, t_f),
        "false_alarm_fraction": m.false_alarm_fraction(t, out.alarm, t_f),
        "true_detection_fraction": m.true_detection_fraction(t, out.alarm, t_f),
        "detector_s_per_sample": seconds / n,
    }
    if out.estimate is not None:
        truth = trial.truth.x[:, 3]
        pre, post = m.estimate_rmse(t, out.estimate, truth, t_f)
        row["rmse_pre_fault"], row["rmse_post_fault"] = pre, post
        row["convergence_time_s"] = m.convergence_time(t, out.estimate, t_f, epsilon)
        if out.variance is not None:
            row["within_3sigma_fraction"] = m.within_3_sigma(out.estimate, out.variance, truth)
    return row


def validate_output(out: object, n: int) -> DetectorOutput:
    """Raise ValueError with a clear message when an output cannot be scored."""
    problem = output_problem(out, n)
    if problem:
        raise ValueError(problem)
    out.alarm = np.asarray(out.alarm, dtype=bool)
    return out
