"""``fddbench simulate`` and ``fddbench list scenarios`` from a user's shell."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd

from fddbench.cli.simulate_cmd import HIDDEN_COLUMNS, TRACE_COLUMNS


def fddbench(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fddbench", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        check=False,
    )


def test_simulate_writes_trace_and_parameters(tmp_path) -> None:
    out = tmp_path / "trace.csv"
    res = fddbench(
        "simulate",
        "--scenario",
        "addsafe-disconnection",
        "--run",
        "2",
        "--seed",
        "9",
        "--out",
        str(out),
    )
    assert res.returncode == 0, res.stderr
    frame = pd.read_csv(out)
    # The benchmark case has the realistic truth: its own states follow the matched ones.
    assert tuple(frame.columns) == TRACE_COLUMNS + HIDDEN_COLUMNS
    assert len(frame) == 2000
    assert json.loads(out.with_suffix(".json").read_text())["truth_dynamics"]["servo_valve"]["enabled"]
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["fault_time_s"] == 10.0
    assert meta["parameters"]["E_pa"] > 0
    assert frame.loc[frame.t_s >= 10.0, "fault"].all() and not frame.loc[frame.t_s < 10.0, "fault"].any()
    assert (frame.loc[frame.fault == 1, "x4"] == 0).all()
    # The local gust is in the true alpha only; the measured one is the lagged aircraft alpha.
    assert frame.alpha_true_rad.std() > 2 * frame.alpha_rad.std()
    assert frame.p_true_rad_s.std() > 0


def test_simulate_a_catalogue_fault_records_its_drawn_values(tmp_path) -> None:
    out = tmp_path / "t.csv"
    res = fddbench("simulate", "--scenario", "addsafe-runaway", "--seed", "1", "--out", str(out))
    assert res.returncode == 0, res.stderr
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["fault_kind"] == "runaway" and meta["fault_values"]["target"] in (-1.0, 1.0)
    assert 8.0 <= meta["parameters"]["fault_time_s"] <= 12.0


def test_list_faults_shows_keys_with_units() -> None:
    res = fddbench("list", "faults")
    assert res.returncode == 0
    for text in ("runaway", "sensor-stuck", "bias_m [m]", "frequency_hz [Hz]", "fraction [-]"):
        assert text in res.stdout, text


def test_list_scenarios() -> None:
    res = fddbench("list", "scenarios")
    assert res.returncode == 0
    for sid in ("addsafe-disconnection", "addsafe-nominal", "addsafe-quiet"):
        assert sid in res.stdout


def test_bad_scenario_file_is_one_line_exit_2(scenario_file, tmp_path) -> None:
    path = scenario_file(changes={"sensor": {"position_noise_m": -1.0}})
    res = fddbench("simulate", "--scenario", str(path), "--out", str(tmp_path / "t.csv"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "sensor.position_noise_m" in lines[0] and str(path) in lines[0]
    assert "Traceback" not in res.stderr


def test_scenario_path_works_like_an_id(scenario_file, tmp_path) -> None:
    path = scenario_file(base="addsafe-quiet")
    res = fddbench("simulate", "--scenario", str(path), "--out", str(tmp_path / "t.csv"))
    assert res.returncode == 0, res.stderr


def test_option_errors_are_one_line_exit_2() -> None:
    for args in (
        ["run", "-d", "aekf", "--runs", "0"],
        ["run", "--detectr", "aekf"],
        ["simulate", "--run", "-1"],
    ):
        res = fddbench(*args)
        assert res.returncode == 2, args
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error (fddbench "), res.stderr
        assert "Traceback" not in res.stderr
