"""Real-time cost per sample, measured in the sandbox child: streaming steps and whole runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import fddbench


def test_per_sample_cost_columns_are_present_and_positive() -> None:
    from types import SimpleNamespace

    from fddbench.detect.sandbox.child import step_cost

    res = fddbench.run_campaign(["ekf", "aekf"], ["addsafe-nominal"], runs=2, seed=1, jobs=1)
    for col in ("step_s_median", "step_s_p999"):
        assert (res.runs[col] > 0).all() and (res.runs[col] < 1e-3).all(), col
    # A whole-trial detector's cost is its run's CPU time per sample, for both figures: at most
    # its wall time (which counts other processes' turns on a loaded machine).
    assert (res.runs["step_s_median"] == res.runs["step_s_p999"]).all()
    assert (res.runs["step_s_median"] <= res.runs["detector_s_per_sample"] * 1.05 + 1e-7).all()
    assert (res.summary["step_s_median"] > 0).all() and (res.summary["step_s_p999_max"] > 0).all()

    det = SimpleNamespace(step_seconds_=np.r_[np.full(999, 1e-6), 1e-3])  # as StreamingDetector.run keeps
    cost = step_cost(det, 1.0, 1000)
    assert cost["step_s_median"] == 1e-6 and 1e-6 < cost["step_s_p999"] <= 1e-3
    assert step_cost(object(), 2.0, 1000) == {"step_s_median": 2e-3, "step_s_p999": 2e-3}


def test_a_streaming_detector_reports_its_steps_tail() -> None:
    example = Path(__file__).resolve().parents[2] / "examples" / "ukf-filterpy" / "fddbench_ukf_example"
    import pytest

    pytest.importorskip("filterpy")
    res = fddbench.run_campaign(
        [f"{example / '__init__.py'}:UkfFilterpy"], ["addsafe-nominal"], runs=1, jobs=1
    )
    row = res.runs.iloc[0]
    assert 0 < row["step_s_median"] <= row["step_s_p999"]
    assert row["step_s_median"] > 1e-5  # filterpy's Python UKF: tens of microseconds a step
