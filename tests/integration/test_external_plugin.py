"""The example external plugin installs, registers, passes the checks and runs like a built-in."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "external-detector"


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(args, capture_output=True, text=True, check=False)


@pytest.fixture(scope="module")
def installed():
    res = _run(sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", str(EXAMPLE))
    if res.returncode != 0:
        pytest.fail(f"pip install of the example plugin failed: {res.stderr[-2000:]}")
    try:
        yield
    finally:
        _run(sys.executable, "-m", "pip", "uninstall", "--quiet", "-y", "fddbench-cusum-example")


@pytest.mark.slow
def test_external_plugin_is_listed_checked_and_runs(installed, tmp_path: Path) -> None:
    fdd = [sys.executable, "-m", "fddbench"]
    res = _run(*fdd, "list", "detectors")
    assert res.returncode == 0 and "cusum" in res.stdout and "fddbench-cusum-example" in res.stdout
    res = _run(*fdd, "check-detector", "cusum")
    assert res.returncode == 0, res.stdout + res.stderr
    res = _run(
        *fdd, "run", "-d", "cusum", "-d", "ekf", "--runs", "2", "--out", str(tmp_path / "o"), "--quiet"
    )
    assert res.returncode == 0, res.stderr
    assert "cusum" in res.stdout and "ekf" in res.stdout


def test_external_plugin_is_not_on_the_builtin_leaderboard(installed) -> None:
    suite = EXAMPLE.parents[1] / "leaderboard" / "suite.toml"
    out = _run(sys.executable, "-c", "from fddbench.study.leaderboard import load_suite; "
               f"print([c.name for c in load_suite({str(suite)!r}).contenders])")  # fmt: skip
    assert out.returncode == 0, out.stderr
    names = eval(out.stdout)  # a printed list of str
    assert "cusum" not in names and "innovation-cusum" in names
