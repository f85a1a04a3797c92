"""Scenario references with overridden keys, and the scenario-grid sweep built on them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fddbench import load_scenario, simulate
from fddbench.errors import ScenarioError
from fddbench.sim.overrides import format_ref, parse_value, split_ref

from ..cli.test_cli_simulate import fddbench


def test_an_overridden_key_changes_the_scenario_and_only_it() -> None:
    base = load_scenario("addsafe-disconnection")
    ref = "addsafe-disconnection[sensor.position_noise_m=4e-5]"
    sc = load_scenario(ref)
    assert sc.id == ref and sc.sensor.position_noise_m == 4e-5 and sc.text == base.text
    assert sc.plant == base.plant and sc.flight == base.flight and sc.fault == base.fault
    a, b = simulate(base, run=2, seed=3), simulate(sc, run=2, seed=3)
    # The same draws with the same noise stream, scaled: the measurement differs, the plant's
    # parameters do not.
    assert a.parameters["E_pa"] == b.parameters["E_pa"] and not np.array_equal(
        a.observations.y, b.observations.y
    )
    assert split_ref(ref) == ("addsafe-disconnection", (("sensor.position_noise_m", "4e-5"),))
    assert format_ref(*split_ref(ref)) == ref and split_ref("addsafe-nominal") == ("addsafe-nominal", ())
    assert parse_value("4e-5") == 4e-5 and parse_value("true") is True and parse_value("normal") == "normal"


@pytest.mark.parametrize(
    ("ref", "fragment"),
    [
        ("addsafe-disconnection[servo_valve.bandwidth=40]", "servo_valve.bandwidth: unknown key"),
        ("addsafe-disconnection[sensor.position_noise_m=-1]", "out of range"),
        ("addsafe-disconnection[sensor.position_noise_m]", "expected key=value"),
        ("addsafe-disconnection[duration_s.x=3]", "is a value, not a table"),
    ],
)
def test_bad_overrides_are_one_line_errors(ref: str, fragment: str) -> None:
    with pytest.raises(ScenarioError, match=fragment) as info:
        load_scenario(ref)
    assert "\n" not in str(info.value)


def test_scenario_grid_sweep_reports_every_point_and_contender(tmp_path: Path) -> None:
    res = fddbench(
        "sweep", "-d", "ekf", "-d", "aekf=paper", "--scenario-grid", "sensor.position_noise_m=1e-5,8e-5",
        "--scenario", "addsafe-disconnection", "--runs", "3", "--out", str(tmp_path / "r"), "--quiet",
        "--plot",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    frame = pd.read_csv(tmp_path / "r" / "robustness.csv")
    assert len(frame) == 4 and list(frame["contender"]) == ["ekf", "aekf=paper"] * 2
    assert list(frame["sensor.position_noise_m"]) == [1e-5, 1e-5, 8e-5, 8e-5]
    for name in ("detection_rate", "delay_median_s", "false_alarm_rate"):
        assert {name, f"{name}_lo", f"{name}_hi"} <= set(frame)
    assert (frame["runs"] == 3).all()
    runs = pd.read_csv(tmp_path / "r" / "runs.csv")
    assert set(runs["scenario"]) == {
        "addsafe-disconnection[sensor.position_noise_m=1e-5]",
        "addsafe-disconnection[sensor.position_noise_m=8e-5]",
    }
    assert (tmp_path / "r" / "figures" / "robustness.png").exists()
    assert "detection [95 %]" in res.stdout and "8e-5" in res.stdout


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--scenario-grid", "valve.bandwidth_hz=20,40"], "valve: unknown key"),
        (["--scenario-grid", "sensor.position_noise_m"], "expected KEY=VALUES"),
        (["--grid", "gamma0=4", "--scenario-grid", "sensor.position_noise_m=1e-5"], "either --grid"),
        ([], "either --grid"),
    ],
)
def test_scenario_grid_bad_input_is_exit_2_one_line(tmp_path: Path, args: list[str], fragment: str) -> None:
    res = fddbench("sweep", "-d", "ekf", *args, "--runs", "2", "--out", str(tmp_path / "bad"))
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert fragment in res.stderr and "Traceback" not in res.stderr and not (tmp_path / "bad").exists()
