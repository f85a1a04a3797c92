"""``fddbench compare`` and ``fddbench sweep`` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from ..cli.test_cli_simulate import fddbench


def test_compare_detects_a_clearly_worse_tuning(tmp_path: Path) -> None:
    res = fddbench(
        "compare",
        "-d",
        "ekf",
        "-d",
        "ekf=aekf-q-si",
        "-d",
        "ekf",
        "--label",
        "ekf",
        "--label",
        "rigid",
        "--label",
        "ekf-again",
        "--scenario",
        "addsafe-disconnection",
        "--runs",
        "12",
        "--out",
        str(tmp_path / "c"),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    cmp = pd.read_csv(tmp_path / "c" / "compare.csv").set_index(["contender", "metric"])
    # It never alarms, so it also has fewer false alarms than ekf: worse, but at another threshold.
    assert cmp.loc[("rigid", "detection_rate"), "verdict"].startswith("trade-off: worse detection but fewer")
    assert set(cmp.loc["ekf-again", "verdict"]) == {"no significant difference at 95 %"}
    assert "trade-off" in res.stdout and (tmp_path / "c" / "runs.csv").exists()


def test_calibration_never_uses_an_evaluation_seed(tmp_path: Path) -> None:
    res = fddbench(
        "compare",
        "-d",
        "aekf",
        "-d",
        "ekf",
        "--scenario",
        "addsafe-disconnection",
        "--runs",
        "6",
        "--calibrate-far",
        "0.1",
        "--calibration-runs",
        "10",
        "--out",
        str(tmp_path / "k"),
        "--quiet",
        "--plot",
    )
    assert res.returncode == 0, res.stderr
    cal = json.loads((tmp_path / "k" / "manifest.json").read_text())["calibration"]
    evaluation = set(range(cal["evaluation_run_indices"][0], cal["evaluation_run_indices"][1] + 1))
    calibration = set(range(cal["run_indices"][0], cal["run_indices"][1] + 1))
    assert evaluation == set(range(6)) and len(calibration) == 10 and not evaluation & calibration
    assert set(cal["contenders"]) == {"aekf", "ekf"} and all(
        "threshold" in v for v in cal["contenders"].values()
    )
    calibrated = pd.read_csv(tmp_path / "k" / "calibrated_runs.csv")
    assert set(calibrated["contender"]) == {"aekf@far=0.1", "ekf@far=0.1"}
    assert set(calibrated["run"]) == evaluation
    cmp = pd.read_csv(tmp_path / "k" / "compare.csv")
    # Verdicts at equal false-alarm rate: calibrated contender against the calibrated baseline.
    assert set(cmp.loc[cmp["contender"] == "ekf@far=0.1", "baseline"]) == {"aekf@far=0.1"}
    trade = pd.read_csv(tmp_path / "k" / "tradeoff.csv")
    assert {"threshold", "false_alarm_rate", "detection_rate", "delay_median_s"} <= set(trade.columns)
    assert (tmp_path / "k" / "figures" / "tradeoff.png").exists()


def test_compare_names_the_tradeoff_of_a_noisy_contender(tmp_path: Path) -> None:
    noisy = str(Path(__file__).resolve().parents[1] / "fixtures" / "noisy_detector.py") + ":FastNoisy"
    res = fddbench(
        "compare",
        "-d",
        "aekf",
        "-d",
        noisy,
        "--label",
        "aekf",
        "--label",
        "noisy",
        "--scenario",
        "addsafe-disconnection",
        "--runs",
        "10",
        "--out",
        str(tmp_path / "t"),
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    cmp = pd.read_csv(tmp_path / "t" / "compare.csv").set_index(["contender", "metric"])
    assert cmp.loc[("noisy", "false_alarm_rate"), "difference"] > 0.5
    for metric in ("detection_rate", "detection_delay_s"):
        verdict = cmp.loc[("noisy", metric), "verdict"]
        assert "--calibrate-far" in verdict and ("trade-off" in verdict or "different false-alarm" in verdict)
        assert verdict not in ("better", "no significant difference at 95 %")
    assert "--calibrate-far" in res.stdout


@pytest.mark.slow
def test_compare_result_folders_and_refuse_unpaired(tmp_path: Path) -> None:
    common = ["--scenario", "addsafe-nominal", "--runs", "3", "--quiet"]
    for name, det, seed in (("a", "ekf", "1"), ("b", "aekf", "1"), ("c", "aekf", "2")):
        assert (
            fddbench("run", "-d", det, "--seed", seed, "--out", str(tmp_path / name), *common).returncode == 0
        )
    res = fddbench("compare", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "ab"))
    assert res.returncode == 0, res.stderr
    assert "aekf" in pd.read_csv(tmp_path / "ab" / "compare.csv")["contender"].tolist()
    res = fddbench("compare", str(tmp_path / "a"), str(tmp_path / "c"), "--out", str(tmp_path / "ac"))
    assert res.returncode == 2 and "master seed differ" in res.stderr


@pytest.mark.slow
def test_sweep_writes_grid_rows_with_pareto_flags(tmp_path: Path) -> None:
    res = fddbench(
        "sweep",
        "-d",
        "aekf",
        "--grid",
        "gamma0=4,5",
        "--grid",
        "gamma1=linspace(8,9,2)",
        "--scenario",
        "addsafe-disconnection",
        "--runs",
        "4",
        "--out",
        str(tmp_path / "s"),
        "--quiet",
        "--plot",
    )
    assert res.returncode == 0, res.stderr
    sweep = pd.read_csv(tmp_path / "s" / "sweep.csv")
    assert len(sweep) == 4 and {"gamma0", "gamma1", "pareto", "delay_median_s", "false_alarm_rate"} <= set(
        sweep
    )
    assert sweep["pareto"].any()
    assert (tmp_path / "s" / "figures" / "sweep_pareto.png").exists()
    res = fddbench("sweep", "-d", "aekf", "--grid", "gamma3=1,2", "--out", str(tmp_path / "bad"))
    assert res.returncode == 2 and "allowed:" in res.stderr and not (tmp_path / "bad").exists()
