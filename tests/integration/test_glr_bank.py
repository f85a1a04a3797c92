"""The isolating built-in ``glr-bank``: its labels' timing, and its isolation target."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import fddbench
from fddbench.detector import NominalModel

FAULT_SCENARIOS = ["addsafe-disconnection", "addsafe-jamming", "addsafe-runaway", "addsafe-oscillation",
                   "addsafe-sensor-bias", "addsafe-sensor-drift", "addsafe-sensor-stuck", "addsafe-leakage",
                   "addsafe-pressure-loss"]  # fmt: skip


def test_labels_come_after_the_alarm_and_name_the_runaway() -> None:
    sc = fddbench.load_scenario("addsafe-runaway")
    trial = fddbench.simulate(sc, 1, 20261213)
    det = fddbench.make_detector("glr-bank")
    out = det.run(trial.observations, NominalModel.from_scenario(sc, trial.observations))
    labels = np.asarray(out.fault_labels, dtype=object)
    ka = int(np.argmax(out.alarm))
    named = np.flatnonzero(labels != "")
    assert out.alarm.any() and named.size
    first_decision = ka + round(det.tuning.first_decision_s / sc.sample_period_s)
    assert named[0] == first_decision and labels[named[0]] == "runaway"
    assert out.traces["isolation_decision"][named[0]] == 1.0
    # The label is latched from its first decision to the end of the run.
    assert set(labels[named[0] :]) == {"runaway"} and named[-1] == labels.size - 1


def test_a_campaign_scores_its_isolation() -> None:
    res = fddbench.run_campaign(["glr-bank"], ["addsafe-runaway", "addsafe-sensor-stuck"], runs=3, seed=5,
                                jobs=1)  # fmt: skip
    rows = res.runs
    assert rows["detected"].all() and rows["isolated_kind"].notna().all()
    assert (rows["isolated_kind"].astype(str) == rows["fault_kind"].astype(str)).sum() >= 5
    assert (rows["isolation_delay_s"] >= rows["detection_delay_s"]).all()
    assert res.confusion is not None and set(res.confusion["true_kind"]) == {"runaway", "sensor-stuck"}


@pytest.mark.slow
def test_isolates_at_least_six_of_the_nine_kinds() -> None:
    """The issue's target on a small seed set: isolation rate >= 0.8 among detected runs for at
    least 6 of the 9 kinds (12 runs each, native threshold)."""
    res = fddbench.run_campaign(["glr-bank"], FAULT_SCENARIOS, runs=12, seed=20261213, jobs=2)
    s: pd.DataFrame = res.summary.set_index("scenario")
    rates = {
        sid: float(s.loc[sid, "isolation_rate"]) for sid in FAULT_SCENARIOS if s.loc[sid, "detected_runs"] > 0
    }
    assert sum(r >= 0.8 for r in rates.values()) >= 6, rates
