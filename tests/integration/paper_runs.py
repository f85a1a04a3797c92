"""Shared Monte Carlo runs for the paper's acceptance tests (computed once per session)."""

from __future__ import annotations

from functools import cache

import numpy as np

from fddbench import load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.score.metrics import consistency, detection_time, false_alarm_episodes

RUNS = 20
SEED = 7


@cache
def paper_runs(scenario_id: str, detector: str, tuning: str | None = None) -> list[dict]:
    """Per-run facts of ``detector`` on ``RUNS`` runs of ``scenario_id``."""
    sc = load_scenario(scenario_id)
    det = make_detector(detector, tuning)
    rows = []
    for run in range(RUNS):
        trial = simulate(sc, run=run, seed=SEED)
        obs = trial.observations
        out = det.run(obs, NominalModel.from_scenario(sc, obs))
        t, t_f = obs.t, trial.fault_time
        pre = (t >= 2.0) & (t < (t_f if t_f is not None else np.inf))
        post = t >= (t_f if t_f is not None else np.inf)
        err = out.estimate - trial.truth.x[:, 3]
        rows.append(
            {
                "t_f": t_f,
                "detection": detection_time(t, out.alarm, t_f),
                "false_alarms": false_alarm_episodes(t, out.alarm, t_f),
                "pre_std": float(np.std(out.estimate[pre])),
                "inside_3sigma": np.abs(err) <= 3.0 * np.sqrt(out.variance),
                **consistency(t, out.estimate, out.variance, trial.truth.x[:, 3], t_f),
                "theta_pre_max": float(np.max(out.traces["theta"][pre])) if "theta" in out.traces else None,
                "theta_post_max": float(np.max(out.traces["theta"][post]))
                if "theta" in out.traces and post.any()
                else None,
                "theta_end": float(out.traces["theta"][-1]) if "theta" in out.traces else None,
            }
        )
    return rows
