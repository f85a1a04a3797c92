"""``fddbench new-detector`` writes skeletons that pass the contract checks as generated."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from .test_cli_simulate import fddbench


# The streaming skeleton runs by default; the batch one (the same checks) with -m slow.
@pytest.mark.parametrize("streaming", [pytest.param(False, marks=pytest.mark.slow), True])
def test_generated_skeleton_passes_check_detector_and_its_own_test(tmp_path, streaming) -> None:
    args = ["new-detector", "my-test-det", "--root", str(tmp_path)] + (["--streaming"] if streaming else [])
    res = fddbench(*args)
    assert res.returncode == 0, res.stderr
    assert 'my-test-det = "fddbench.detectors.my_test_det:MyTestDet"' in res.stdout
    module = tmp_path / "detectors" / "my_test_det.py"
    assert (tmp_path / "detectors" / "tunings" / "my-test-det" / "sensitive.toml").exists()
    res = fddbench("check-detector", f"{module}:MyTestDet")
    assert res.returncode == 0, res.stdout
    res = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path / "tests")],
        capture_output=True, text=True, check=False, cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout[-2000:]
    res = fddbench(*args)
    assert res.returncode == 2 and "already exists" in res.stderr


def test_bad_name_is_refused() -> None:
    res = fddbench("new-detector", "My Detector!")
    assert res.returncode == 2 and "invalid detector id" in res.stderr


@pytest.mark.parametrize("streaming", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_the_package_skeleton_passes_mypy_strict_and_imports_only_public_names(tmp_path, streaming) -> None:
    root = tmp_path / "pkg"
    res = fddbench(
        "new-detector", "my-typed", "--package", str(root), *(["--streaming"] if streaming else [])
    )
    assert res.returncode == 0, res.stderr
    for path in root.rglob("*.py"):
        internals = [
            ln for ln in path.read_text().splitlines() if re.match(r"from fddbench\.(?!detector\b)", ln)
        ]
        assert not internals, (path.name, internals)
    # An editable install is invisible to mypy: MYPYPATH names the checkout (CONTRIBUTING.md).
    env = {**os.environ, "MYPYPATH": str(Path(__file__).resolve().parents[2])}
    res = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-incremental", "--cache-dir", str(tmp_path / "cache")],
        capture_output=True, text=True, check=False, cwd=root, env=env,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout[-3000:]
