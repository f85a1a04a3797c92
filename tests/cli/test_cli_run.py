"""``fddbench run`` as a user types it."""

from __future__ import annotations

import json

import pandas as pd

from .test_cli_simulate import fddbench


def test_run_aekf_writes_results_and_prints_the_summary(tmp_path) -> None:
    res = fddbench("run", "--detector", "aekf", "--runs", "4", "--jobs", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "addsafe-disconnection" in res.stdout and "addsafe-nominal" in res.stdout
    assert "detection rate" in res.stdout
    out = tmp_path / res.stdout.split("results: ")[-1].split()[0]
    assert out.parent.name == "results" and "aekf" in out.name
    for name in ("runs.csv", "summary.csv", "manifest.json"):
        assert (out / name).exists(), name
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 8 and set(runs["status"]) == {"ok"}
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command_line"].startswith("fddbench run --detector aekf")
    assert manifest["versions"]["numpy"]


def test_run_json_summary_with_tuning_and_set(tmp_path) -> None:
    res = fddbench(
        "run", "-d", "ekf", "-d", "aekf", "--tuning", "aekf=paper", "--set", "ekf.persistence_s=0.05",
        "--scenario", "addsafe-quiet", "--runs", "2", "--out", str(tmp_path / "o"),
        "--format", "json", "--quiet",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r["contender"] for r in rows] == ["ekf,persistence_s=0.05", "aekf=paper"]
    assert rows[0]["scenario"] == "addsafe-quiet"


def test_bad_set_and_resume_without_out(tmp_path) -> None:
    res = fddbench("run", "-d", "ekf", "--set", "aekf.gamma0=1", "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and "not in --detector" in res.stderr
    res = fddbench("run", "-d", "ekf", "--resume")
    assert res.returncode == 2 and "--out" in res.stderr
