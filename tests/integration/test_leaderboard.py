"""Leaderboard generation, its --check, and the suite file's validation."""

from __future__ import annotations

from pathlib import Path

import pytest

from fddbench.errors import InputError
from fddbench.study.leaderboard import GENERATED_BY, check, diff_results, generate, load_suite

SUITE = """
description = "tiny suite for tests"
scenarios = ["addsafe-disconnection", "addsafe-nominal"]
runs = 3
seed = 1
contenders = [{ detector = "ekf" }, { detector = "aekf", tuning = "paper" }]
"""


@pytest.fixture
def suite_dir(tmp_path: Path) -> Path:
    (tmp_path / "suite.toml").write_text(SUITE)
    return tmp_path


def test_generate_then_check_is_clean_and_edits_are_caught(suite_dir: Path) -> None:
    suite = load_suite(suite_dir / "suite.toml")
    generate(suite, suite_dir, jobs=1)
    csv_text = (suite_dir / "results.csv").read_text()
    readme = (suite_dir / "README.md").read_text()
    assert csv_text.startswith(f"# {GENERATED_BY}") and GENERATED_BY in readme.splitlines()[0]
    assert "## Overall" in readme and "## addsafe-nominal" in readme and "`aekf=paper`" in readme
    assert check(suite, suite_dir, jobs=2) == []
    lines = csv_text.splitlines()
    cells = lines[2].split(",")
    cells[7] = "0.123"  # detection_rate of the first ranked row
    (suite_dir / "results.csv").write_text(
        "\n".join([lines[0], lines[1], ",".join(cells), *lines[3:]]) + "\n"
    )
    problems = check(suite, suite_dir, jobs=1)
    assert any("detection_rate: committed '0.123'" in p for p in problems), problems


def test_readme_keeps_its_date_while_inputs_are_unchanged(suite_dir: Path) -> None:
    suite = load_suite(suite_dir / "suite.toml")
    generate(suite, suite_dir, jobs=1)
    text = (
        (suite_dir / "README.md").read_text().replace("Inputs last changed: 20", "Inputs last changed: 19", 1)
    )
    old_date = text.split("Inputs last changed: ")[1][:10]
    (suite_dir / "README.md").write_text(text)
    generate(suite, suite_dir, jobs=1)
    assert f"Inputs last changed: {old_date}" in (suite_dir / "README.md").read_text()


def test_diff_results_names_rows_and_cells() -> None:
    a = "# x\nrank,scenario,contender,detection_rate\n1,s,c,0.5\n"
    b = "# x\nrank,scenario,contender,detection_rate\n1,s,c,0.6\n1,s,d,0.1\n"
    assert diff_results(a, b) == ["s / c / detection_rate: committed '0.5', now '0.6'", "s / d: new row"]


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("scenarios = []\nruns = 3\nseed = 1\n", "scenarios"),
        ('scenarios = ["addsafe-nominal"]\nruns = 0\nseed = 1\n', "runs"),
        ('scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\ncolour = 2\n', "colour"),
        ('scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\ncontenders = 5\n', "contenders"),
    ],
)
def test_suite_validation(tmp_path: Path, text: str, key: str) -> None:
    (tmp_path / "suite.toml").write_text(text)
    with pytest.raises(InputError, match=f": {key}:"):
        load_suite(tmp_path / "suite.toml")


def test_builtin_suite_lists_every_builtin_tuning() -> None:
    suite = load_suite(Path(__file__).resolve().parents[2] / "leaderboard" / "suite.toml")
    names = {c.name for c in suite.contenders}
    assert {"ekf", "ekf=paper", "ekf=aekf-q", "aekf", "aekf=paper", "aekf=boizot", "linear-residual"} <= names
    assert {"addsafe-disconnection", "addsafe-nominal", "addsafe-quiet"} <= set(suite.scenarios)
