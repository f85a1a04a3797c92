"""Campaigns: determinism across executors, resume after kill -9, failures as rows, Dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import fddbench
from fddbench import load_scenario
from fddbench.errors import InputError
from fddbench.score.results import RUN_COLUMNS, SCHEMA_VERSION, VOLATILE_COLUMNS, read_runs_frame
from fddbench.study import campaign
from fddbench.study.campaign import Contender, execute, executors, run_campaign

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "broken_detectors.py"


def _same_rows(a: pd.DataFrame, b: pd.DataFrame) -> None:
    cols = [c for c in RUN_COLUMNS if c not in VOLATILE_COLUMNS]
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True), b[cols].reset_index(drop=True))


def test_rows_do_not_depend_on_jobs_and_match_the_files(tmp_path: Path) -> None:
    serial = run_campaign(["ekf", "aekf"], runs=4, seed=3, jobs=1)
    parallel = run_campaign(["ekf", "aekf"], runs=4, seed=3, jobs=2, out=tmp_path / "p")
    _same_rows(serial.runs, parallel.runs)
    _same_rows(parallel.runs, fddbench.load_results(tmp_path / "p").runs)
    assert list(parallel.runs.columns) == list(RUN_COLUMNS)
    assert len(serial.runs) == 2 * 4 * 2 and set(serial.runs["status"]) == {"ok"}
    manifest = json.loads((tmp_path / "p" / "manifest.json").read_text())
    assert (
        manifest["complete"]
        and manifest["seed"] == 3
        and manifest["fddbench_schema_version"] == SCHEMA_VERSION == 7
    )
    assert {c["label"] for c in manifest["contenders"]} == {"ekf", "aekf"}
    assert set(manifest["kernels"]) == {"_aot_filters", "_aot_truth", "_aot_plant"}
    assert manifest["scenarios"][0]["text"].startswith('id = "addsafe-disconnection"')
    summary = pd.read_csv(tmp_path / "p" / "summary.csv")
    assert len(summary) == 4 and {"detection_rate_lo", "false_alarm_rate_hi", "delay_median_s"} <= set(
        summary
    )


def test_runs_simulated_in_lockstep_give_the_rows_of_runs_alone(monkeypatch) -> None:
    # Campaigns integrate a unit's runs in lockstep (execute_tasks); units of one run do not.
    scenarios = ["addsafe-disconnection-matched", "addsafe-runaway"]
    batched = run_campaign(["ekf", "aekf"], scenarios=scenarios, runs=3, seed=5, jobs=1)
    units = executors._units
    monkeypatch.setattr(executors, "_units", lambda tasks, workers=1: units(tasks, workers, lanes=1))
    alone = run_campaign(["ekf", "aekf"], scenarios=scenarios, runs=3, seed=5, jobs=1)
    _same_rows(batched.runs, alone.runs)


def test_a_run_that_fails_to_simulate_does_not_fail_its_batch_mates(monkeypatch) -> None:
    sc = load_scenario("addsafe-nominal")
    tasks = [campaign.Task(campaign.ScenarioRef.of(sc), run, 1, (Contender("ekf"),)) for run in (0, 1)]
    real = execute.simulate

    def simulate(scenario, run, seed):
        if run == 1:
            raise ZeroDivisionError("made up")
        return real(scenario, run=run, seed=seed)

    def simulate_batch(*args, **kwargs):
        raise ZeroDivisionError("made up")

    monkeypatch.setattr(execute, "simulate", simulate)
    monkeypatch.setattr(execute, "simulate_batch", simulate_batch)
    first, second = campaign.execute_tasks(tasks)
    assert [r["status"] for r in first] == ["ok"]
    assert [r["status"] for r in second] == ["error"] and "made up" in second[0]["message"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers inherit the patch by fork")
def test_a_worker_that_dies_loses_no_run(tmp_path: Path, monkeypatch) -> None:
    """A pool worker killed once (here on run 17, in a batch of several units) takes its batch
    and the others in flight with it; they are run again, one unit per message, and every run
    ends with the rows of an undisturbed campaign."""
    marker = tmp_path / "died"
    real = executors.execute_tasks

    def dies_once(tasks):
        if any(t.run == 17 for t in tasks) and not marker.exists():
            marker.touch()
            os._exit(9)
        return real(tasks)

    clean = run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=80, seed=2, jobs=2)
    batches: list[list[list[int]]] = []
    real_batches = executors._batches

    def recorded(*args):
        batches.append(list(real_batches(*args)))
        return iter(batches[-1])

    monkeypatch.setattr(executors, "_batches", recorded)
    monkeypatch.setattr(executors, "execute_tasks", dies_once)
    hit = run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=80, seed=2, jobs=2)
    assert marker.exists() and set(hit.runs["status"]) == {"ok"}
    _same_rows(clean.runs, hit.runs)
    # Before: units of several runs; after the death, each run alone, one per message.
    assert all(len(b) == 1 for b in batches[1])


def test_work_units_are_lockstep_batches_that_keep_every_worker_busy() -> None:
    a, b = (campaign.ScenarioRef.of(load_scenario(s)) for s in ("addsafe-nominal", "addsafe-disconnection"))
    tasks = [campaign.Task(ref, run, 1, ()) for ref in (a, b) for run in range(10)]
    assert [len(u) for u in executors._units(tasks)] == [8, 8, 4]
    assert [t.run for t in executors._units(tasks)[1]] == [8, 9, 0, 1, 2, 3, 4, 5]  # across scenarios
    assert [len(u) for u in executors._units(tasks, workers=4)] == [5, 5, 5, 5]
    assert [len(u) for u in executors._units(tasks[:3], workers=8)] == [1, 1, 1]
    assert [len(u) for u in executors._units(tasks, lanes=1)] == [1] * 20


def test_out_folder_rules(tmp_path: Path) -> None:
    out = tmp_path / "o"
    run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=1, jobs=1, out=out)
    with pytest.raises(InputError, match="not empty"):
        run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=1, jobs=1, out=out)
    with pytest.raises(InputError, match="different contenders"):
        run_campaign(["aekf"], scenarios=["addsafe-nominal"], runs=1, jobs=1, out=out, resume=True)
    with pytest.raises(InputError, match="different seed"):
        run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=1, seed=9, jobs=1, out=out, resume=True)
    res = run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=1, jobs=1, out=out, resume=True)
    assert res.computed_tasks == 0 and len(res.runs) == 1
    res = run_campaign(["ekf"], scenarios=["addsafe-nominal"], runs=2, jobs=1, out=out, force=True)
    assert res.computed_tasks == 2


def test_failing_detectors_are_rows_and_the_campaign_goes_on() -> None:
    contenders = [
        Contender(f"{FIXTURES}:Raises", label="raises"),
        Contender(f"{FIXTURES}:ReturnsNaN", label="nan"),
        Contender(f"{FIXTURES}:Sleeps", overrides=(("sleep_s", "3.0"),), label="sleeps"),
        Contender("ekf"),
    ]
    res = run_campaign(contenders, scenarios=["addsafe-disconnection"], runs=2, jobs=1, time_limit_s=0.5)
    by = {c: g for c, g in res.runs.groupby("contender")}
    assert set(by["raises"]["status"]) == {"error"} and by["raises"]["message"].str.contains("boom").all()
    nan = by["nan"]
    assert set(nan["status"]) == {"diverged"} and nan["message"].str.contains("indicator non-finite").all()
    assert nan["message"].str.contains("diverged at sample 0").all() and nan["duration_s"].isna().all()
    assert set(by["sleeps"]["status"]) == {"timeout"}
    assert set(by["ekf"]["status"]) == {"ok"}
    assert res.failed == 6


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fddbench", *args], capture_output=True, text=True, check=False, **kw
    )


def test_cli_failed_runs_exit_1_unknown_detector_exit_2(tmp_path: Path) -> None:
    res = _cli("run", "--detector", f"{FIXTURES}:Raises", "--detector", "ekf", "--runs", "1",
               "--scenario", "addsafe-nominal", "--out", str(tmp_path / "a"), "--quiet")  # fmt: skip
    assert res.returncode == 1, res.stderr
    assert "failed" in res.stderr
    res = _cli("run", "--detector", "kalman9000", "--out", str(tmp_path / "b"))
    assert res.returncode == 2
    assert (
        res.stderr.count("\n") == 1 and "aekf, ekf, glr-bank, innovation-cusum, linear-residual" in res.stderr
    )
    res = _cli("run", "--detector", "ekf", "--tuning", "ekf=fastest", "--out", str(tmp_path / "c"))
    assert res.returncode == 2 and "aekf-q" in res.stderr and "Traceback" not in res.stderr


@pytest.mark.slow
def test_resume_after_kill_9_gives_the_uninterrupted_rows(tmp_path: Path) -> None:
    args = ["run", "--detector", "ekf", "--detector", "aekf", "--scenario", "addsafe-disconnection",
            "--runs", "60", "--seed", "5", "--jobs", "1", "--quiet"]  # fmt: skip
    full = tmp_path / "full"
    assert _cli(*args, "--out", str(full)).returncode == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen([sys.executable, "-m", "fddbench", *args, "--out", str(cut)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    runs_csv = cut / "runs.csv"
    deadline = time.time() + 60
    while time.time() < deadline:
        if runs_csv.exists() and runs_csv.read_text().count("\n") > 20:
            break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = runs_csv.read_text().count("\n") - 1
    assert 0 < partial < 120, partial
    res = _cli(*args, "--out", str(cut), "--resume")
    assert res.returncode == 0, res.stderr
    computed = int(res.stdout.split("(")[-1].split(" runs computed")[0])
    assert computed <= 60 - partial // 2 + 1
    _same_rows(read_runs_frame(full / "runs.csv"), read_runs_frame(runs_csv))


@pytest.mark.slow  # starts a Dask LocalCluster (~10 s)
def test_dask_cluster_gives_the_local_rows(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    local = run_campaign(["ekf", "aekf"], runs=3, seed=11, jobs=1)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        remote = run_campaign(["ekf", "aekf"], runs=3, seed=11, scheduler=cluster.scheduler_address,
                              out=tmp_path / "d")  # fmt: skip
    _same_rows(local.runs, remote.runs)
    assert (tmp_path / "d" / "summary.csv").exists()
    # A detector that learns: its fitted state travels to the workers; the same rows and hash.
    scen = ["addsafe-sensor-bias"]
    fitted_local = run_campaign(["pca-t2spe"], scen, runs=3, seed=11, jobs=1, train_runs=4)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        fitted_remote = run_campaign(["pca-t2spe"], scen, runs=3, seed=11, train_runs=4,
                                     scheduler=cluster.scheduler_address)  # fmt: skip
    _same_rows(fitted_local.runs, fitted_remote.runs)
    sha = [r.manifest["training"]["fitted"]["pca-t2spe"]["sha256"] for r in (fitted_local, fitted_remote)]
    assert sha[0] == sha[1]


def test_merge_gap_is_a_scoring_setting_recorded_and_checked_on_resume(tmp_path: Path) -> None:
    common = dict(scenarios=["addsafe-nominal"], runs=6, seed=7, jobs=1)
    merged = run_campaign(["ekf"], out=tmp_path / "m", **common)
    raw = run_campaign(["ekf"], merge_gap_s=0.0, **common)
    a, b = merged.runs["false_alarm_episodes"], raw.runs["false_alarm_episodes"]
    # Every onset is an episode without merging; merging can only reduce the count.
    assert (b == merged.runs["alarm_onsets_pre_fault"]).all() and (a <= b).all()
    assert merged.manifest["scoring"]["addsafe-nominal"] == {"merge_gap_s": 1.0, "post_window_s": 2.0}
    assert raw.manifest["scoring"]["addsafe-nominal"]["merge_gap_s"] == 0.0
    with pytest.raises(InputError, match="scoring"):
        run_campaign(["ekf"], merge_gap_s=0.5, out=tmp_path / "m", resume=True, **common)


def _processes_mentioning(text: str) -> list[int]:
    found = []
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            with open(f"/proc/{p}/cmdline", "rb") as fh:
                if text.encode() in fh.read():
                    found.append(int(p))
        except OSError:
            continue
    return found


# --jobs 1 (the slower variant) runs with the slow tests, so the default suite stays near 5 min.
@pytest.mark.parametrize("jobs", [pytest.param(1, marks=pytest.mark.slow), 2])
def test_ctrl_c_is_one_line_leaves_no_process_and_resume_completes(jobs: int, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = [
        "run",
        "-d",
        "ekf",
        "-d",
        "aekf",
        "--runs",
        "120",
        "--jobs",
        str(jobs),
        "--out",
        str(out),
        "--quiet",
    ]
    proc = subprocess.Popen([sys.executable, "-m", "fddbench", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        runs = out / "runs.csv"
        if runs.exists() and runs.read_bytes().count(b"\n") > 30:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the campaign ended before it could be interrupted"
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole foreground group
    _, err = proc.communicate(timeout=30)
    took = time.monotonic() - t0
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert "rows kept in" in err and "--resume" in err
    assert took < 2.0, took
    time.sleep(0.5)
    assert _processes_mentioning(str(out)) == [] and _processes_mentioning(f", {proc.pid})") == []
    again = err.split("continue with `")[1].rstrip("`\n").split()[1:]
    assert _cli(*again).returncode == 0
    whole = tmp_path / "whole"
    assert _cli(*args[:-3], "--out", str(whole), "--quiet").returncode == 0
    cols = ["scenario", "contender", "run", "status", "detected", "detection_delay_s", "false_alarm_episodes"]
    resumed = pd.read_csv(out / "runs.csv")[cols]
    pd.testing.assert_frame_equal(resumed, pd.read_csv(whole / "runs.csv")[cols])
