"""``fddbench report``: one self-contained page per results folder of run, compare, sweep, replay."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fddbench", *args], capture_output=True, text=True, check=False
    )


def _self_contained(page: str) -> None:
    assert page.startswith("<!DOCTYPE html>") and "Content-Security-Policy" in page
    # Nothing fetched at view time: no external script, style, image or font.
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)
    assert "<svg" in page and "<table" in page


@pytest.mark.parametrize(
    ("command", "sections"),
    [
        (
            ["run", "-d", "ekf", "-d", "tests/fixtures/broken_detectors.py:Raises"],
            ["summary-table", "failures-table"],
        ),
        pytest.param(
            ["compare", "-d", "ekf", "-d", "aekf", "--calibrate-far", "0.2", "--calibration-runs", "10"],
            ["compare-table", "Trade-off curves", "calibrated threshold"],
            marks=pytest.mark.slow,  # a calibrated comparison (~12 s)
        ),
        (["sweep", "-d", "aekf", "--grid", "gamma0=4,6"], ["sweep-table", "2 grid points"]),
    ],
    ids=["run", "compare", "sweep"],
)
def test_report_of_each_kind_of_folder(command: list[str], sections: list[str], tmp_path: Path) -> None:
    out = tmp_path / "r"
    res = _cli(*command, "--runs", "3", "--out", str(out), "--quiet")
    assert res.returncode in (0, 1), res.stderr  # 1: the failing fixture's rows
    rep = _cli("report", str(out), "--out", str(tmp_path / "page.html"))
    assert rep.returncode == 0, rep.stderr
    page = (tmp_path / "page.html").read_text()
    _self_contained(page)
    for s in sections:
        assert s in page, s
    assert "What ran" in page and command[0] in page


def test_report_refuses_what_is_not_a_results_folder_and_an_edited_row(tmp_path: Path) -> None:
    res = _cli("report", str(tmp_path))
    assert res.returncode == 2 and "not a results folder" in res.stderr and "Traceback" not in res.stderr
    out = tmp_path / "r"
    assert _cli("run", "-d", "ekf", "--runs", "2", "--out", str(out), "--quiet").returncode == 0
    text = (out / "runs.csv").read_text().splitlines()
    text[1] = text[1].replace(",ok,", ",ok ,", 1) if ",ok," in text[1] else text[1] + " "
    (out / "runs.csv").write_text("\n".join(text) + "\n")
    res = _cli("report", str(out))
    assert res.returncode == 2 and "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
