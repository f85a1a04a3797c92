"""Recorded data through the same detectors and scoring: the log format, replay, campaign files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fddbench
from fddbench.score.results import TIMING_COLUMNS
from fddbench.sim.recording import RecordingError, read_recording

SCENARIOS = ["addsafe-disconnection", "addsafe-nominal"]
#: Columns that depend on the machine (time) or the folder (its key), not on the trial.
VOLATILE = (*TIMING_COLUMNS, "row_digest")


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fddbench", *args], capture_output=True, text=True,
                          check=False, **kw)  # fmt: skip


def _one_line_exit_2(res: subprocess.CompletedProcess, *fragments: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stdout[-400:], res.stderr)
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    for f in fragments:
        assert f in res.stderr, res.stderr


def _metrics(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[[c for c in frame.columns if c not in VOLATILE]].reset_index(drop=True)


@pytest.mark.parametrize("fmt", ["csv", pytest.param("parquet", marks=pytest.mark.slow)])
def test_simulate_then_replay_gives_the_rows_of_run(fmt: str, tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    for sid in SCENARIOS:
        for run in range(2):
            res = _cli("simulate", "--scenario", sid, "--run", str(run), "--seed", "5", "--format", fmt,
                       "--out", str(logs / f"{sid}-{run}.{fmt}"))  # fmt: skip
            assert res.returncode == 0, res.stderr
    # What a replay reads is what a detector may see: the truth and the labels are files apart.
    data = pd.read_parquet(logs / f"{SCENARIOS[0]}-0.parquet") if fmt == "parquet" else pd.read_csv(
        logs / f"{SCENARIOS[0]}-0.csv")  # fmt: skip
    assert list(data.columns) == ["t_s", "x_cmd_m", "u", "y_m", "qbar_pa", "alpha_rad", "p_rad_s", "v_mps"]
    assert (logs / f"{SCENARIOS[0]}-0.truth.{fmt}").exists() and (logs / f"{SCENARIOS[0]}-0.json").exists()
    contenders = ["ekf", "aekf", "linear-residual"]
    ran = fddbench.run_campaign(contenders, SCENARIOS, runs=2, seed=5, jobs=1, out=tmp_path / "run")
    picks = [a for c in contenders for a in ("-d", c)]
    res = _cli("replay", str(logs), *picks, "--out", str(tmp_path / "rp"),
               "--jobs", "2", "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    replayed = fddbench.load_results(tmp_path / "rp")
    pd.testing.assert_frame_equal(_metrics(replayed.runs), _metrics(ran.runs))  # bit for bit
    manifest = json.loads((tmp_path / "rp" / "manifest.json").read_text())
    assert len(manifest["recordings"]) == 4 and all(len(r["sha256"]) == 64 for r in manifest["recordings"])
    # compare and report work on replay results as on run's
    other = _cli("replay", str(logs), "-d", "aekf=paper", "--out", str(tmp_path / "rp2"), "--quiet")
    assert other.returncode == 0, other.stderr
    cmp = _cli("compare", str(tmp_path / "rp"), str(tmp_path / "rp2"))
    assert cmp.returncode == 0 and "aekf=paper" in cmp.stdout, cmp.stderr
    figs = _cli("plot", "campaign", str(tmp_path / "rp"))
    assert figs.returncode == 0 and (tmp_path / "rp" / "figures" / "campaign_rates.png").exists(), figs.stderr
    rep = _cli("report", str(tmp_path / "rp"))
    assert rep.returncode == 0 and "fddbench replay" in (tmp_path / "rp" / "report.html").read_text()


def _log(tmp_path: Path, name: str = "rec", labels: dict | None = None, **changes) -> Path:
    """A valid recording (a simulated run, no truth file) with some columns changed."""
    sc = fddbench.load_scenario("addsafe-disconnection")
    trial = fddbench.simulate(sc, run=0, seed=3)
    frame = trial.to_frame()
    for col, fn in changes.items():
        frame = fn(frame) if col == "frame" else frame.assign(**{col: fn(frame[col])})
    path = tmp_path / f"{name}.csv"
    frame.to_csv(path, index=False, float_format="%.17g")
    if labels is not None:
        path.with_suffix(".json").write_text(json.dumps(labels))
    return path


LABELS = {"fault_kind": "disconnection", "fault_time_s": 10.0, "model": "addsafe-disconnection"}


def _set_row(values: pd.Series, row: int, value) -> pd.Series:
    v = values.astype(object).copy()
    v.iloc[row] = value
    return v


@pytest.mark.parametrize(
    ("changes", "labels", "fragments"),
    [
        ({"frame": lambda f: f.drop(columns=["qbar_pa"])}, LABELS, ["qbar_pa", "column missing"]),
        ({"y_m": lambda c: _set_row(c, 41, np.nan)}, LABELS, ["y_m", "row 42", "missing (NaN)"]),
        ({"u": lambda c: _set_row(c, 7, "oops")}, LABELS, ["u", "row 8", "not a number"]),
        (
            {"frame": lambda f: f.drop(index=range(500, 520)).reset_index(drop=True)},
            LABELS,
            ["t_s", "row 501", "gap or jitter"],
        ),
        ({"t_s": lambda c: c + np.where(np.arange(len(c)) == 300, 0.004, 0.0)}, LABELS, ["t_s", "row 301"]),
        ({"t_s": lambda c: _set_row(c, 100, 0.5)}, LABELS, ["t_s", "does not increase"]),
        ({"alpha_rad": np.degrees}, LABELS, ["alpha_rad", "degrees?"]),
        ({"y_m": lambda c: c * 1000}, LABELS, ["y_m", "mm?"]),
        ({}, {**LABELS, "fault_kind": "meltdown"}, ["fault_kind", "not a fault kind", "disconnection"]),
        ({}, {**LABELS, "fault_time_s": 99.0}, ["fault_time_s", "outside the recording"]),
        ({}, {"fault_kind": "disconnection"}, ["fault_time_s", "the onset in seconds"]),
    ],
    ids=[
        "missing-column",
        "nan",
        "text",
        "gap",
        "jitter",
        "decreasing",
        "degrees",
        "millimetres",
        "bad-kind",
        "onset-outside",
        "no-onset",
    ],
)
def test_each_bad_log_is_one_line(changes: dict, labels: dict, fragments: list, tmp_path: Path) -> None:
    path = _log(tmp_path, labels=labels, **changes)
    with pytest.raises(RecordingError):
        read_recording(path)
    res = _cli("replay", str(path), "-d", "ekf", "--out", str(tmp_path / "o"), "--quiet", timeout=60)
    _one_line_exit_2(res, *fragments)
    assert not (tmp_path / "o" / "runs.csv").exists()  # refused before any run


def test_a_bad_sidecar_no_model_and_a_wrong_sample_rate_are_one_line(tmp_path: Path) -> None:
    path = _log(tmp_path, labels=LABELS)
    path.with_suffix(".json").write_text("{not json")
    _one_line_exit_2(_cli("replay", str(path), "-d", "ekf", "--quiet"), "rec.json", "not JSON")
    path.with_suffix(".json").write_text(json.dumps({"fault_kind": "none", "fault_time_s": None}))
    _one_line_exit_2(_cli("replay", str(path), "-d", "ekf", "--quiet"), "no nominal model", "--model")
    half = _log(tmp_path, "half", LABELS, frame=lambda f: f.iloc[::2].reset_index(drop=True))
    _one_line_exit_2(
        _cli("replay", str(half), "-d", "ekf", "--quiet"), "t_s", "sampled every 0.02 s", "0.01 s"
    )
    _one_line_exit_2(_cli("replay", str(tmp_path / "none.csv"), "-d", "ekf", "--quiet"), "no such file")


def test_an_unlabelled_log_gives_alarms_and_no_detection_metrics(tmp_path: Path) -> None:
    path = _log(tmp_path)  # no sidecar, no label columns
    res = fddbench.replay([path], ["ekf", "aekf"], model="addsafe-disconnection", out=tmp_path / "o", jobs=1)
    rows = res.runs
    assert set(rows["fault_kind"].astype(str)) == {"unlabelled"} and set(rows["status"].astype(str)) == {"ok"}
    assert rows["detected"].isna().all() and rows["detection_delay_s"].isna().all()
    assert rows["false_alarm_episodes"].notna().all() and rows["rmse_post_fault"].isna().all()
    assert (rows["scenario"].astype(str) == "rec").all() and (rows["run"] == 0).all()
    assert res.summary["fault_runs"].eq(0).all() and res.summary["false_alarm_rate"].notna().all()
    # Labels as constant columns work like the sidecar's.
    labelled = _log(tmp_path, "cols", frame=lambda f: f.assign(fault_kind="disconnection", fault_time_s=10.0))
    again = fddbench.replay([labelled], ["ekf"], model="addsafe-disconnection", jobs=1)
    assert bool(again.runs["detected"].iloc[0]) and again.runs["fault_kind"].iloc[0] == "disconnection"


@pytest.mark.slow  # an interrupted replay and its resume (~11 s)
def test_a_folder_of_logs_resumes_after_an_interruption(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    for run in range(4):
        assert (
            _cli(
                "simulate", "--run", str(run), "--format", "csv", "--out", str(logs / f"r{run}.csv")
            ).returncode
            == 0
        )
    whole = fddbench.replay([logs], ["ekf", "aekf"], out=tmp_path / "whole", jobs=1)
    out = tmp_path / "cut"
    fddbench.replay([logs], ["ekf", "aekf"], out=out, jobs=1)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    (out / "runs.csv").write_text("".join(lines[:4]))  # as if killed after three rows
    res = _cli("replay", str(logs), "-d", "ekf", "-d", "aekf", "--out", str(out), "--resume", "--quiet")
    assert res.returncode == 0, res.stderr
    pd.testing.assert_frame_equal(_metrics(fddbench.load_results(out).runs), _metrics(whole.runs))
    # A recording changed since: the resume is refused, in one line.
    (logs / "r0.json").write_text((logs / "r0.json").read_text().replace('"seed": 2026', '"seed": 2026 '))
    (logs / "r1.csv").write_text((logs / "r1.csv").read_text().replace("\n", "\r\n", 1))
    _one_line_exit_2(_cli("replay", str(logs), "-d", "ekf", "-d", "aekf", "--out", str(out), "--resume"),
                     "recordings")  # fmt: skip


def test_observations_from_frame_round_trip_and_errors() -> None:
    trial = fddbench.simulate(fddbench.load_scenario("addsafe-nominal"), run=1, seed=2)
    back = fddbench.Observations.from_frame(trial.to_frame())
    for name, values in vars(trial.observations).items():
        assert np.array_equal(getattr(back, name), values), name
    truth = trial.truth_frame()
    assert {"x4", "fault"} <= set(truth) and "x4" not in trial.to_frame()
    with pytest.raises(RecordingError, match="alpha_rad: row"):
        fddbench.Observations.from_frame(
            trial.to_frame().assign(alpha_rad=lambda f: np.degrees(f.alpha_rad) * 30)
        )


@pytest.mark.slow  # two CLI campaigns (~15 s)
def test_a_campaign_file_equals_the_same_command_line(tmp_path: Path) -> None:
    cfg = tmp_path / "campaign.toml"
    cfg.write_text('detector = ["ekf", "aekf=paper"]\nscenario = ["addsafe-nominal"]\nruns = 3\nseed = 11\n'
                   f'jobs = 1\nout = "{tmp_path / "a"}"\n')  # fmt: skip
    assert _cli("run", "--config", str(cfg), "--quiet").returncode == 0
    same = _cli("run", "-d", "ekf", "-d", "aekf=paper", "-s", "addsafe-nominal", "--runs", "3",
                "--seed", "11",
                "--jobs", "1", "--out", str(tmp_path / "b"), "--quiet")  # fmt: skip
    assert same.returncode == 0
    a, b = fddbench.load_results(tmp_path / "a"), fddbench.load_results(tmp_path / "b")
    pd.testing.assert_frame_equal(_metrics(a.runs), _metrics(b.runs))
    assert a.manifest["config"]["resolved"]["runs"] == 3 and "runs = 3" in a.manifest["config"]["text"]
    # The command line wins over the file.
    more = _cli("run", "--config", str(cfg), "--runs", "4", "--out", str(tmp_path / "c"), "--quiet")
    assert more.returncode == 0 and len(fddbench.load_results(tmp_path / "c").runs) == 8
    for bad, fragment in (("runz = 3", "runz: unknown key"), ('runs = "many"', "runs: 'many'"),
                          ('detector = "ekf"', "a list of strings")):  # fmt: skip
        cfg.write_text(bad + "\n")
        _one_line_exit_2(_cli("run", "--config", str(cfg)), str(cfg), fragment)


def test_run_campaign_rows_are_typed_as_load_results_reads_them(tmp_path: Path) -> None:
    res = fddbench.run_campaign(["ekf"], SCENARIOS, runs=2, seed=1, jobs=1, out=tmp_path / "o")
    loaded = fddbench.load_results(tmp_path / "o")
    assert res.runs.dtypes.astype(str).to_dict() == loaded.runs.dtypes.astype(str).to_dict()
    assert str(res.runs["detected"].dtype) == "boolean" and res.runs["isolated_kind"].isna().all()
    in_memory = fddbench.run_campaign(["ekf"], SCENARIOS, runs=2, seed=1, jobs=1, progress=True)
    assert in_memory.runs.dtypes.astype(str).to_dict() == loaded.runs.dtypes.astype(str).to_dict()


def test_plot_run_takes_a_recording(tmp_path: Path) -> None:
    path = _log(tmp_path, labels=LABELS)
    res = _cli(
        "plot", "run", "--recording", str(path), "-d", "ekf", "--no-aekf-q", "--out", str(tmp_path / "f")
    )
    assert res.returncode == 0, res.stderr
    f2 = pd.read_csv(tmp_path / "f" / "fig2_x4_estimates.csv")
    assert len(f2) == 2000 and f2["x4_true"].isna().all()  # a recording has no truth to draw


EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_the_shipped_example_logs_replay(tmp_path: Path) -> None:
    res = fddbench.replay([EXAMPLES / "replay" / "logs"], ["ekf"], out=tmp_path / "o", jobs=1)
    assert len(res.runs) == 3 and set(res.runs["status"].astype(str)) == {"ok"}
    assert res.runs["rmse_post_fault"].isna().all()  # no truth file shipped: nothing to compare with
    assert int(res.summary["fault_runs"].sum()) == 2


@pytest.mark.slow  # a 120-run campaign and a figure
def test_the_notebook_style_example_runs(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(EXAMPLES / "campaign_notebook.py")], cwd=tmp_path,
                         capture_output=True, text=True, check=False, timeout=600)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "results" / "notebook-example" / "notebook.png").stat().st_size > 10_000
