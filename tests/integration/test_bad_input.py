"""Bad input as a careless user types it: one line naming what is wrong, exit code 2, no row lost."""

from __future__ import annotations

import errno
import io
import json
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import fddbench.study.campaign as campaign
import fddbench.study.campaign.executors as executors
from fddbench.errors import InputError
from fddbench.score.results import RowWriter
from fddbench.study.campaign import Contender, run_campaign

NOMINAL = ["addsafe-nominal"]


def _cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fddbench", *args], capture_output=True, text=True, check=False, **kw
    )


def _one_line_exit_2(res: subprocess.CompletedProcess, *fragments: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    for f in fragments:
        assert f in res.stderr, res.stderr


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"uncertainty": {"E": {"dist": "normal", "mean": 1.0, "std": float("nan")}}}, "uncertainty.E.std"),
        ({"duration_s": float("inf")}, "duration_s"),
        ({"sensor": {"position_noise_m": float("nan")}}, "sensor.position_noise_m"),
        ({"command": {"amplitudes_m": [1e-3, float("nan"), 0.0, 0.0]}}, "command.amplitudes_m"),
    ],
)
def test_non_finite_numbers_in_a_scenario(scenario_file, changes: dict, key: str) -> None:
    path = scenario_file("addsafe-disconnection", changes)
    res = _cli("simulate", "--scenario", str(path), "--out", str(path.with_suffix(".csv")))
    _one_line_exit_2(res, str(path), key, "finite")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_tuning_override(tmp_path: Path, value: str) -> None:
    res = _cli(
        "run", "-d", "ekf", "--set", f"ekf.epsilon={value}", "--runs", "1", "--out", str(tmp_path / "o")
    )
    _one_line_exit_2(res, "epsilon", "finite")
    assert not (tmp_path / "o" / "runs.csv").exists()


def test_non_finite_value_in_a_tuning_file(tmp_path: Path) -> None:
    path = tmp_path / "t.toml"
    path.write_text('detector = "ekf"\n[params]\nepsilon = nan\n')
    res = _cli("run", "-d", "ekf", "--tuning", f"ekf={path}", "--runs", "1", "--out", str(tmp_path / "o"))
    _one_line_exit_2(res, str(path), "epsilon", "finite")


def test_file_errors_name_the_path(tmp_path: Path) -> None:
    latin = tmp_path / "latin.toml"
    latin.write_bytes('description = "caf\xe9"\n'.encode("latin-1"))
    _one_line_exit_2(
        _cli("simulate", "--scenario", str(latin), "--out", str(tmp_path / "a.csv")), "not UTF-8"
    )
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    _one_line_exit_2(
        _cli("simulate", "--scenario", str(folder), "--out", str(tmp_path / "b.csv")), "is a folder"
    )
    missing = tmp_path / "missing.toml"
    _one_line_exit_2(
        _cli("simulate", "--scenario", str(missing), "--out", str(tmp_path / "c.csv")), "not found"
    )
    tuning = tmp_path / "bad-tuning.toml"
    tuning.write_bytes(b"\xff\xfe[params]\n")
    res = _cli("run", "-d", "ekf", "--tuning", f"ekf={tuning}", "--runs", "1", "--out", str(tmp_path / "t"))
    _one_line_exit_2(res, str(tuning), "not UTF-8")


def test_out_paths_that_cannot_be_folders_or_files(tmp_path: Path) -> None:
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    res = _cli("run", "-d", "ekf", "--runs", "1", "-s", "addsafe-nominal", "--out", str(a_file / "sub"))
    _one_line_exit_2(res, "cannot write the output folder")
    res = _cli("run", "-d", "ekf", "--runs", "1", "-s", "addsafe-nominal", "--out", str(a_file))
    _one_line_exit_2(res, "not a folder")
    res = _cli("simulate", "--out", str(tmp_path))
    _one_line_exit_2(res, "is a folder")


def _campaign(out: Path, runs: int = 4, **kw) -> campaign.CampaignResult:
    return run_campaign(["ekf"], NOMINAL, runs=runs, seed=5, jobs=1, out=out, **kw)


def test_resume_refuses_fewer_runs_and_keeps_every_row(tmp_path: Path) -> None:
    out = tmp_path / "r"
    _campaign(out, runs=6)
    before = (out / "runs.csv").read_text()
    with pytest.raises(InputError, match="smaller than the 6 runs"):
        _campaign(out, runs=2, resume=True)
    assert (out / "runs.csv").read_text() == before
    res = _cli("run", "-d", "ekf", "-s", "addsafe-nominal", "--runs", "2", "--seed", "5", "--jobs", "1",
               "--out", str(out), "--resume")  # fmt: skip
    _one_line_exit_2(res, "--runs", "never deletes rows")
    assert (out / "runs.csv").read_text() == before
    assert len(_campaign(out, runs=8, resume=True).runs) == 8  # more runs extend it


def test_resume_refuses_a_changed_plugin_file(tmp_path: Path) -> None:
    plugin = tmp_path / "plug.py"
    src = (Path(__file__).resolve().parents[1] / "fixtures" / "hostile_detectors.py").read_text()
    plugin.write_text(src)
    det = Contender(f"{plugin}:Mutates", label="m")
    run_campaign([det], NOMINAL, runs=2, seed=5, jobs=1, out=tmp_path / "p")
    plugin.write_text(src + "\n# edited\n")
    with pytest.raises(InputError, match="contender code"):
        run_campaign([Contender(f"{plugin}:Mutates", label="m")], NOMINAL, runs=2, seed=5, jobs=1,
                     out=tmp_path / "p", resume=True)  # fmt: skip


def test_resume_refuses_a_seed_changed_in_manifest_and_command_line(tmp_path: Path) -> None:
    out = tmp_path / "s"
    _campaign(out, runs=3)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["seed"] = 9
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InputError, match="computed with seed 5"):
        run_campaign(["ekf"], NOMINAL, runs=3, seed=9, jobs=1, out=out, resume=True)


@pytest.mark.parametrize(
    ("key", "old"), [("fddbench_schema_version", 3), ("fddbench_numerics_version", None)]
)
def test_resume_refuses_a_folder_of_another_schema_or_numerics_version(tmp_path: Path, key, old) -> None:
    out = tmp_path / "v"
    _campaign(out, runs=2)
    manifest = json.loads((out / "manifest.json").read_text())
    if old is None:  # a folder from before the key existed: numerics 1
        del manifest[key]
    else:
        manifest[key] = old
    (out / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InputError, match=key):
        _campaign(out, runs=2, resume=True)


@pytest.mark.parametrize(
    ("mangle", "fragment"),
    [
        (lambda t: t + "addsafe-nominal,ekf,ekf\n", "corrupt row"),
        (lambda t: t.replace(",0,5,", ",zero,5,", 1), "not an integer"),
    ],
)
def test_resume_refuses_corrupt_rows(tmp_path: Path, mangle, fragment: str) -> None:
    out = tmp_path / "c"
    _campaign(out, runs=3)
    (out / "runs.csv").write_text(mangle((out / "runs.csv").read_text()))
    with pytest.raises(InputError, match=fragment):
        _campaign(out, runs=3, resume=True)


def test_resume_refuses_a_corrupt_manifest(tmp_path: Path) -> None:
    out = tmp_path / "m"
    _campaign(out, runs=2)
    (out / "manifest.json").write_text("{ not json")
    res = _cli(
        "run",
        "-d",
        "ekf",
        "-s",
        "addsafe-nominal",
        "--runs",
        "2",
        "--seed",
        "5",
        "--out",
        str(out),
        "--resume",
    )
    _one_line_exit_2(res, "corrupt manifest")


def test_disk_full_keeps_the_rows_written(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "d"
    real = RowWriter.write
    calls = {"n": 0}

    def write(self, rows):
        calls["n"] += 1
        if calls["n"] > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, rows)

    monkeypatch.setattr(RowWriter, "write", write)
    with pytest.raises(InputError, match=r"No space left on device.*rows already written are kept"):
        _campaign(out, runs=5)
    assert len(pd.read_csv(out / "runs.csv")) == 2
    monkeypatch.setattr(RowWriter, "write", real)
    res = _campaign(out, runs=5, resume=True)
    assert res.computed_tasks == 3 and len(res.runs) == 5


@pytest.mark.slow
def test_unreachable_or_bad_scheduler_is_one_line_within_10_s(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    res = _cli(
        "run", "-d", "ekf", "--runs", "1", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path / "a")
    )
    assert time.perf_counter() - t0 < 25  # 10 s to connect, plus start-up
    _one_line_exit_2(res, "--scheduler", "cannot reach")
    res = _cli("run", "-d", "ekf", "--runs", "1", "--scheduler", "nonsense", "--out", str(tmp_path / "b"))
    _one_line_exit_2(res, "not a scheduler address")


def test_jobs_are_capped_at_the_number_of_tasks(monkeypatch) -> None:
    seen = []
    real = executors.ProcessPoolExecutor

    def pool(*args, **kw):
        seen.append(kw["max_workers"])
        return real(*args, **kw)

    monkeypatch.setattr(executors, "ProcessPoolExecutor", pool)
    run_campaign(["ekf"], NOMINAL, runs=3, seed=1, jobs=1000)
    assert seen == [3]


def test_sweep_grid_size_limit(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    grid = ["--grid", "epsilon=linspace(0.01,0.05,10000)", "--grid", "r_scale=linspace(1,2,10000)"]
    res = _cli("sweep", "-d", "ekf", *grid, "--out", str(tmp_path / "g"))
    _one_line_exit_2(res, "10000 grid points", "--max-grid")  # the first item alone is too many
    assert time.perf_counter() - t0 < 20 and not (tmp_path / "g").exists()


def test_integrator_step_floor_and_sample_limit(scenario_file) -> None:
    path = scenario_file("addsafe-disconnection", {"integrator_dt_s": 1e-9, "sample_rate_hz": 1e3})
    res = _cli("simulate", "--scenario", str(path), "--out", str(path.with_suffix(".csv")))
    _one_line_exit_2(res, "integrator_dt_s", "1e-06")
    path = scenario_file("addsafe-disconnection", {"duration_s": 1e5})
    res = _cli("simulate", "--scenario", str(path), "--out", str(path.with_suffix(".csv")))
    _one_line_exit_2(res, "duration_s", "samples")


def _audit_inputs(tmp: Path) -> list[tuple[list[str], tuple[str, ...]]]:
    """The audit's bad inputs (issue 30) and the words of their one-line refusal."""
    (tmp / "empty.toml").write_text("")
    (tmp / "nan.csv").write_text("t_s,x_cmd_m\n0,0\n1,nan\n2,0\n")
    (tmp / "csv.toml").write_text(
        'id = "csv"\ndescription = "x"\nduration_s = 2.0\n[command]\nkind = "csv"\npath = "nan.csv"\n'
        '[fault]\nkind = "none"\n'
    )
    (tmp / "zero.toml").write_text(
        'id = "z"\ndescription = "x"\nduration_s = 2.0\n[fault]\nkind = "none"\n'
        '[uncertainty]\nE = { dist = "uniform", low = 0.0, high = 1.0 }\n'
    )
    (tmp / "grid.toml").write_text(
        'id = "g"\ndescription = "x"\nduration_s = 2.0\n[fault]\nkind = "none"\n[flight.grid]\n'
        f"mach = [{', '.join(['0.5'] * 200)}]\naltitude_ft = [{', '.join(['30000'] * 200)}]\n"
    )
    (tmp / "garbage").mkdir()
    (tmp / "garbage" / "runs.csv").write_text('x,"unterminated\n')
    (tmp / "garbage" / "summary.csv").write_text("x\n")
    (tmp / "garbage" / "manifest.json").write_text("{not json")
    out = str(tmp / "o")
    run = ["run", "-d", "ekf", "--runs", "1", "--quiet", "--out", out]
    return [
        (["run", "-d", "ekf", "--runs", "100000000000000000000"], ("--runs", "1000000")),
        ([*run, "--time-limit", "nan"], ("--time-limit", "finite")),
        (["sweep", "-d", "aekf", "--grid", "gamma0=1,,2", "--runs", "1", "--out", out], ("empty value",)),
        (["sweep", "-d", "aekf", "--grid", "gamma0=linspace(1,2,100000000)", "--runs", "1", "--out", out],
         ("100000000 grid points",)),
        (["sweep", "-d", "aekf", "--grid", f"gamma0=linspace(1,2,{10**15})", "--runs", "1", "--out", out],
         ("grid points",)),
        ([*run, "--scenario", "addsafe-disconnection[plant.E=0]"], ("plant.E", "(0, inf]")),
        ([*run, "--scenario", "addsafe-oscillation[fault.frequency_hz=0]"], ("fault.frequency_hz",)),
        ([*run, "--scenario", str(tmp / "zero.toml")], ("uncertainty.E", "can be 0")),
        (["run", "-d", f"ekf={tmp / 'empty.toml'}", "--runs", "1", "--out", out], ("sets no parameter",)),
        ([*run, "--scenario", str(tmp / "csv.toml")], ("x_cmd_m is not a finite number at row 3",)),
        ([*run, "--scenario", str(tmp / "grid.toml")], ("40000 grid points",)),
        (["compare", str(tmp / "garbage"), str(tmp / "garbage")], ("not a manifest fddbench wrote",)),
        (["export", str(tmp / "garbage"), "--format", "parquet"], ("not a",)),
        (["new-detector", "a" * 300], ("invalid detector id",)),
        (["new-detector", "abc", "--package", str(tmp / "empty.toml")], ("--package is a file",)),
    ]  # fmt: skip


def test_the_audits_bad_inputs_are_refused_at_once(tmp_path: Path) -> None:
    for args, words in _audit_inputs(tmp_path):
        t0 = time.perf_counter()
        res = _cli(*args, cwd=tmp_path)
        _one_line_exit_2(res, *words)
        assert time.perf_counter() - t0 < 20, args  # refused before anything is materialised
        assert not (tmp_path / "o" / "runs.csv").exists(), args


def test_resume_of_a_campaign_killed_before_its_manifest_starts_it(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()  # what a campaign killed at once leaves
    res = run_campaign(["ekf"], NOMINAL, runs=1, seed=1, jobs=1, out=out, resume=True)
    assert len(res.runs) == 1 and (out / "manifest.json").exists()
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "runs.csv").write_text("scenario,contender\n")
    with pytest.raises(InputError, match=r"runs\.csv without its manifest\.json"):
        run_campaign(["ekf"], NOMINAL, runs=1, seed=1, jobs=1, out=tmp_path / "p", resume=True)


def test_suite_sizes_are_bounded(tmp_path: Path) -> None:
    from fddbench.study.leaderboard import load_suite

    base = 'scenarios = ["addsafe-nominal"]\nseed = 1\n'
    for text, key in ((base + "runs = 1000000000\n", "runs"), (base + "runs = true\n", "runs"),
                      (base + "runs = 3\ncalibration_runs = 1000000000\n", "calibration_runs")):  # fmt: skip
        (tmp_path / "suite.toml").write_text(text)
        with pytest.raises(InputError, match=key):
            load_suite(tmp_path / "suite.toml")


def test_a_row_edited_by_hand_is_refused_by_resume_compare_and_load(tmp_path: Path) -> None:
    import csv

    from fddbench import compare_folders, load_results

    out = tmp_path / "o"
    run_campaign(["ekf"], NOMINAL, runs=3, seed=2, jobs=1, out=out)
    assert load_results(out).runs["row_digest"].str.len().eq(32).all()
    rows = list(csv.reader((out / "runs.csv").open()))
    col = rows[0].index("false_alarm_episodes")
    rows[2][col] = "7"  # a forged count for run 1
    with (out / "runs.csv").open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)
    for attempt in (
        lambda: run_campaign(["ekf"], NOMINAL, runs=4, seed=2, jobs=1, out=out, resume=True),
        lambda: load_results(out),
        lambda: compare_folders([out, out], tmp_path / "c"),
    ):
        with pytest.raises(InputError, match=r"line 3: row addsafe-nominal / ekf / run 1 does not match"):
            attempt()
    res = _cli("compare", str(out), str(out))
    _one_line_exit_2(res, "does not match its digest")


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 256 kB filesystem with 16 kB left (a tmpfs: needs root, as CI runs)."""
    import os
    import shutil

    disk = tmp_path / "disk"
    disk.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a small filesystem needs root")
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(disk)], check=False)
    if made.returncode != 0:
        pytest.skip("this machine does not let root mount a tmpfs")
    st = os.statvfs(disk)
    (disk / "filler").write_bytes(b"0" * (st.f_bavail * st.f_frsize - 16384))
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


@pytest.mark.slow  # two CLI campaigns on a tmpfs (~13 s)
def test_a_full_disk_is_one_line_and_resume_completes_the_rows(small_disk: Path) -> None:
    out = small_disk / "out"
    args = ("run", "-d", "ekf", "-s", "addsafe-nominal", "--runs", "60", "--out", str(out), "--quiet")
    t0 = time.monotonic()
    _one_line_exit_2(_cli(*args), f"{out / 'runs.csv'}: cannot write", "No space left", "--resume")
    # The rows written whole before the disk filled (the last line may have been cut mid-row:
    # resume computes that run again), parsed without it, so that a cut cell types no column.
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    kept = pd.read_csv(io.StringIO("".join(lines[:-1])))
    assert 0 < len(kept) < 60
    # The manifest cannot be rewritten either: one line, naming it.
    _one_line_exit_2(_cli(*args, "--resume"), "cannot write", "No space left")
    assert time.monotonic() - t0 < 60
    (small_disk / "filler").unlink()
    done = _cli(*args, "--resume")
    assert done.returncode == 0, done.stderr
    rows = pd.read_csv(out / "runs.csv")
    assert len(rows) == 60 and sorted(rows["run"]) == list(range(60))
    # Those rows are kept as they were.
    whole = kept.sort_values("run").reset_index(drop=True)
    again = rows[rows["run"].isin(whole["run"])].sort_values("run").reset_index(drop=True)
    pd.testing.assert_frame_equal(again, whole, check_dtype=False)
