"""Terminal behaviour: --version, plain help, progress lines in logs, labels, table columns."""

from __future__ import annotations

import io
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from fddbench.cli.options import Progress
from fddbench.study.terminal import render_table

from .test_cli_simulate import fddbench

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def test_version() -> None:
    from fddbench import __version__

    res = fddbench("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"fddbench {__version__}"
    # The module's constant is what the build wrote into the installed metadata (pyproject
    # reads it): one version, wherever it is asked for.
    from importlib.metadata import version

    assert version("fddbench") == __version__


def test_listing_imports_no_heavy_module() -> None:
    """Start-up: ``list`` needs neither the summary's modules nor pydantic (typer 0.29 imports
    it for every parameter's coercion, ~0.2 s a call: pyproject keeps typer below 0.29)."""
    code = (
        "import sys\n"
        "from fddbench.cli.app import main\n"
        "sys.argv = ['fddbench', 'list', 'detectors']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "heavy = ('pydantic', 'pandas', 'scipy.stats', 'matplotlib', 'numba', 'distributed')\n"
        "print('heavy:', sorted(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "heavy: []"


def test_help_keeps_units_and_shows_flags_as_flags() -> None:
    res = fddbench("run", "--help")
    assert "[s]" in res.stdout and "<bool>" not in res.stdout
    assert "--resume " in res.stdout and "--label" in res.stdout


def test_progress_off_a_terminal_prints_lines_with_rate_and_time_left() -> None:
    buf = io.StringIO()  # not a terminal
    p = Progress("runs", every_s=0.02, stream=buf)
    for i in range(1, 11):
        p(i, 10)
        time.sleep(0.01)
    lines = buf.getvalue().splitlines()
    assert 2 <= len(lines) <= 10 and lines[-1].startswith("runs: 10/10 (100 %)")
    assert all("/s" in line and "left" in line for line in lines)
    quiet = io.StringIO()
    Progress("runs", quiet=True, stream=quiet)(1, 1)
    assert quiet.getvalue() == ""


def test_table_sizes_columns_to_long_labels() -> None:
    label = "path/to/a/very/long/plugin_file_name.py:SomeDetectorClass,threshold=3.5"
    text = render_table(["scenario", "contender", "rate"], [["s", label, "0.50 [0.1, 0.9]"]], "note [s]")
    row = next(line for line in text.splitlines() if label in line)
    assert "0.50 [0.1, 0.9]" in row and "note [s]" in text


def _summary() -> pd.DataFrame:
    from fddbench import run_campaign

    return run_campaign(["ekf", "aekf"], ["addsafe-disconnection"], runs=2, seed=1, jobs=1).summary


def test_the_summary_table_fits_80_and_200_columns() -> None:
    summary = _summary()
    text80 = _summary_at(summary, 80)
    assert max(len(line) for line in text80.splitlines()) <= 80
    assert "left out to fit 80 columns: FA episodes/h, p95 [s]" in " ".join(text80.split())
    assert any("aekf" in line and "1.00 [" in line for line in text80.splitlines())  # rows stay whole
    text200 = _summary_at(summary, 200)
    assert max(len(line) for line in text200.splitlines()) <= 200 and "left out" not in text200
    for col in ("p95 [s]", "FA episodes/h", "delay median [s]"):
        assert col in text200
    assert sum("aekf" in line for line in text200.splitlines()) == 1  # one line per row: no wrap


def test_the_summary_table_shows_isolation_only_when_a_contender_isolates() -> None:
    summary = _summary()
    assert "isolated right" not in _summary_at(summary, 200)
    named = summary.assign(isolation_rate=0.75, isolation_rate_lo=0.4, isolation_rate_hi=0.9)
    text = _summary_at(named, 200)
    assert "isolated right" in text and "0.75 [0.40, 0.90]" in text
    assert "isolated right" in " ".join(_summary_at(named, 80).split())  # left out, and said so


def _summary_at(summary: pd.DataFrame, width: int) -> str:
    import os

    from fddbench.study.terminal import summary_table

    old = os.environ.get("FDDBENCH_COLUMNS")
    os.environ["FDDBENCH_COLUMNS"] = str(width)
    try:
        return summary_table(summary)
    finally:
        if old is None:
            del os.environ["FDDBENCH_COLUMNS"]
        else:
            os.environ["FDDBENCH_COLUMNS"] = old


def test_piped_tables_are_full_width(tmp_path: Path) -> None:
    import os

    env = {**os.environ, "COLUMNS": "80"}  # a terminal's setting; a pipe is full width anyway
    cmd = [sys.executable, "-m", "fddbench", "run", "-d", "ekf", "-d", "aekf", "--runs", "2",
           "--out", str(tmp_path / "o"), "--quiet"]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    assert res.returncode == 0, res.stderr
    rows = [line for line in res.stdout.splitlines() if line.strip().startswith("addsafe-")]
    assert len(rows) == 4 and all("[" in r for r in rows) and "left out" not in res.stdout


def test_run_label_and_short_file_plugin_labels(tmp_path: Path) -> None:
    plugin = f"{FIXTURES / 'isolating_detector.py'}:TrackingLoss"
    from fddbench.study.campaign import build_contenders

    # The plugin's id, not its path; --label replaces every name.
    assert [c.name for c in build_contenders([plugin, "ekf"])] == ["tracking-loss", "ekf"]
    res = fddbench("run", "-d", plugin, "-d", "ekf", "--label", "tl", "--label", "paper-ekf", "--runs", "1",
                   "-s", "addsafe-runaway", "--out", str(tmp_path / "b"), "--quiet")  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert set(pd.read_csv(tmp_path / "b" / "runs.csv")["contender"]) == {"tl", "paper-ekf"}
    res = fddbench("run", "-d", "ekf", "--label", "a", "--label", "b", "--runs", "1", "--quiet")
    assert res.returncode == 2 and "--label" in res.stderr
