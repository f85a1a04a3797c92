"""External packages: the `new-detector --package` scaffold and the filterpy UKF example install
(into a scratch folder on PYTHONPATH), register, pass check-detector, and find their tunings."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _install(src: Path, site: Path, deps: bool = False) -> None:
    args = [sys.executable, "-m", "pip", "install", "--quiet", "--target", str(site), str(src)]
    res = subprocess.run(args if deps else [*args, "--no-deps"], capture_output=True, text=True, check=False)
    if res.returncode != 0:
        pytest.fail(f"pip install {src} failed: {res.stderr[-2000:]}")


def _fdd(site: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-m", "fddbench", *args], capture_output=True, text=True,
                          check=False, env=env, cwd=cwd)  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("streaming", [False, True])
def test_scaffold_package_installs_is_listed_checked_and_its_tuning_found(
    tmp_path: Path, streaming: bool
) -> None:
    pkg, site = tmp_path / "pkg", tmp_path / "site"
    flag = ["--streaming"] if streaming else []
    res = _fdd(site, "new-detector", "my-plugin", *flag, "--package", str(pkg))
    assert res.returncode == 0, res.stderr
    _install(pkg, site)
    res = _fdd(site, "list", "detectors", cwd=tmp_path)
    assert "my-plugin" in res.stdout and "fddbench-my-plugin" in res.stdout
    res = _fdd(site, "list", "tunings", "my-plugin", cwd=tmp_path)
    assert "sensitive" in res.stdout, res.stdout
    res = _fdd(site, "check-detector", "my-plugin", "--runs", "3", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    res = _fdd(site, "run", "-d", "my-plugin", "--tuning", "my-plugin=sensitive", "--runs", "2",
               "--out", str(tmp_path / "r"), "--quiet", cwd=tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert set(pd.read_csv(tmp_path / "r" / "runs.csv")["tuning"]) == {"sensitive"}
    env = {**os.environ, "PYTHONPATH": str(site)}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(pkg / "tests")]
    test = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, cwd=tmp_path)
    assert test.returncode == 0, test.stdout[-2000:]


@pytest.mark.slow
def test_filterpy_ukf_example_runs_a_short_campaign(tmp_path: Path) -> None:
    pytest.importorskip("filterpy")
    site = tmp_path / "site"
    _install(ROOT / "examples" / "ukf-filterpy", site)
    res = _fdd(site, "check-detector", "ukf-filterpy", "--runs", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    res = _fdd(site, "run", "-d", "ukf-filterpy", "-d", "ekf", "-s", "addsafe-disconnection", "--runs", "2",
               "--out", str(tmp_path / "r"), "--quiet", cwd=tmp_path)  # fmt: skip
    assert res.returncode == 0, res.stderr
    runs = pd.read_csv(tmp_path / "r" / "runs.csv")
    ukf = runs[runs.contender == "ukf-filterpy"]
    assert (ukf.status == "ok").all() and ukf.detected.all() and ukf.rmse_post_fault.notna().all()
    res = _fdd(site, "list", "tunings", "ukf-filterpy", cwd=tmp_path)
    assert "aekf-q" in res.stdout
