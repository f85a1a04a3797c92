"""The built-in UKF: the filterpy example's filter, compiled; the built-ins' decision."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import fddbench
from fddbench.detector import NominalModel

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ukf-filterpy"


@pytest.fixture(scope="module")
def filterpy_ukf():
    pytest.importorskip("filterpy")
    sys.path.insert(0, str(EXAMPLE))
    try:
        from fddbench_ukf_example import UkfFilterpy
    finally:
        sys.path.remove(str(EXAMPLE))
    return UkfFilterpy


@pytest.mark.parametrize(("scenario", "run"), [("addsafe-disconnection", 0), ("addsafe-envelope", 2)])
def test_ukf_equals_the_filterpy_example(filterpy_ukf, scenario: str, run: int) -> None:
    sc = fddbench.load_scenario(scenario)
    trial = fddbench.simulate(sc, run=run, seed=2026)
    model = NominalModel.from_scenario(sc, trial.observations)
    ref = filterpy_ukf().run(trial.observations, model)
    mine = fddbench.make_detector("ukf").run(trial.observations, model)
    assert np.max(np.abs(mine.estimate - ref.estimate)) < 1e-6
    assert np.max(np.abs(mine.variance - ref.variance)) < 1e-6
    assert np.array_equal(mine.alarm, ref.alarm) and mine.threshold == ref.threshold


def test_ukf_detects_the_disconnection_and_scores_its_estimate() -> None:
    res = fddbench.run_campaign(["ukf"], ["addsafe-disconnection", "addsafe-nominal"], runs=4, seed=3, jobs=1)
    fault = res.summary[res.summary["scenario"] == "addsafe-disconnection"].iloc[0]
    assert fault["detection_rate"] >= 0.75 and set(res.runs["status"].astype(str)) == {"ok"}
    fault_rows = res.runs[res.runs["scenario"] == "addsafe-disconnection"]
    assert fault_rows["rmse_post_fault"].notna().all()  # an estimate, scored against the truth


def test_ukf_tuning_is_validated() -> None:
    from fddbench.errors import InputError

    for key, value in (("alpha", "0"), ("kappa", "-5"), ("substeps", "0"), ("p0", "0,1,1,1")):
        with pytest.raises(InputError, match=key):
            fddbench.make_detector("ukf", None, {key: value})
