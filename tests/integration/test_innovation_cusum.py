"""``innovation-cusum``: passes the contract and detects faults other than the disconnection."""

from __future__ import annotations

import numpy as np
import pytest

from fddbench import load_scenario, simulate
from fddbench.detect.registry import make_detector
from fddbench.detector import NominalModel
from fddbench.score.metrics import detection_time

from ..cli.test_cli_simulate import fddbench


def test_page_cusum_on_constructed_data() -> None:
    from fddbench.detectors.innovation_cusum import page_cusum

    z = np.r_[np.zeros(10), np.full(5, 3.0), np.full(5, -3.0)]
    up, down = page_cusum(z, drift=0.5)
    assert up[9] == 0.0 and up[14] == pytest.approx(5 * 2.5) and down[14] == 0.0
    assert down[19] == pytest.approx(5 * 2.5) and up[19] == 0.0  # 12.5 - 5 * 3.5 < 0
    assert (up >= 0).all() and (down >= 0).all()


def test_check_detector_passes() -> None:
    res = fddbench("check-detector", "innovation-cusum", "--runs", "3")
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize("scenario", ["addsafe-runaway", "addsafe-sensor-bias"])
def test_detects_runaway_and_sensor_bias_in_90_percent_of_20_runs(scenario: str) -> None:
    sc = load_scenario(scenario)
    det = make_detector("innovation-cusum")
    hits = 0
    for run in range(20):
        trial = simulate(sc, run=run, seed=11)
        obs = trial.observations
        out = det.run(obs, NominalModel.from_scenario(sc, obs))
        td = detection_time(obs.t, out.alarm, trial.fault_time)
        hits += td is not None and td - trial.fault_time < 1.0
    assert hits >= 18, hits


def test_isolating_contender_gets_isolation_rate_and_confusion_csv(tmp_path) -> None:
    from pathlib import Path

    import pandas as pd

    plugin = Path(__file__).resolve().parents[1] / "fixtures" / "isolating_detector.py"
    res = fddbench("run", "-d", f"{plugin}:TrackingLoss", "-s", "addsafe-runaway", "-s", "addsafe-jamming",
                   "--runs", "4", "--out", str(tmp_path / "r"), "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    runs = pd.read_csv(tmp_path / "r" / "runs.csv")
    hit = runs[runs.detected.astype(str) == "True"]
    assert len(hit) and set(hit.isolated_kind) == {"runaway"}
    assert set(hit[hit.scenario == "addsafe-runaway"].isolated_correctly) == {True}
    conf = pd.read_csv(tmp_path / "r" / "confusion.csv")
    assert {"runaway"} <= set(conf.true_kind) and set(conf.isolated_kind) == {"runaway"}
    summary = pd.read_csv(tmp_path / "r" / "summary.csv").set_index("scenario")
    assert summary.loc["addsafe-runaway", "isolation_rate"] == 1.0
