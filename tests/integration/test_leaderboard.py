"""Leaderboard generation, its --check, and the suite file's validation."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from fddbench.errors import InputError
from fddbench.study.leaderboard import GENERATED_BY, check, diff_results, generate, load_suite

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"

SUITE = """
description = "tiny suite for tests"
scenarios = ["addsafe-disconnection", "addsafe-nominal"]
runs = 3
seed = 1
calibration_runs = 40
false_alarm_budget = 0.25
tradeoff_budgets = [0.25, 0.5]
contenders = [
    { detector = "ekf" }, { detector = "ekf", tuning = "paper-si" }, { detector = "aekf", tuning = "paper" },
]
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
    assert GENERATED_BY in readme.splitlines()[0] and GENERATED_BY not in csv_text
    # The README: its headline table and a link to the page; the page: every table.
    assert "## Headline" in readme and "(index.html)" in readme and "`aekf=paper`" in readme
    assert f"from {suite_dir.name}/suite.toml" in readme.splitlines()[0]  # the suite it was made from
    page = (suite_dir / "index.html").read_text()
    assert GENERATED_BY in page[:600] and "id='addsafe-nominal'" in page and "aekf=paper" in page
    # Plain CSV: pandas reads it with no options; the "generated" note is in results.json.
    frame = pd.read_csv(suite_dir / "results.csv")
    assert {"rank", "contender", "aliases", "detection_rate_at_budget", "threshold_at_budget"} <= set(frame)
    assert (suite_dir / "results.json").exists()
    # ekf and ekf=paper-si resolve to the same parameters: one row per scenario, with its alias.
    # Sections: the two scenarios, overall, the held-out runs pooled. The disconnection's
    # fault-free twin flies addsafe-nominal's runs: one calibration condition, not two.
    assert suite.twins() == ("addsafe-nominal",)
    assert list(dict.fromkeys(frame["scenario"])) == [
        "addsafe-disconnection", "addsafe-nominal", "overall", "held-out fault-free"
    ]  # fmt: skip
    assert frame["contender"].tolist().count("ekf") == 4 and "ekf=paper-si" not in set(frame["contender"])
    assert set(frame.loc[frame["contender"] == "ekf", "aliases"]) == {"ekf=paper-si"}
    assert "`ekf` (= `ekf=paper-si`)" in readme
    # Fault-free scenarios are not ranked.
    assert frame.loc[frame["scenario"] == "addsafe-nominal", "rank"].isna().all()
    assert "False alarms at the budget, held out" in page and "id='held-out'" in page
    assert check(suite, suite_dir, jobs=2) == []
    lines = csv_text.splitlines()
    col = lines[0].split(",").index("detection_rate")
    cells = lines[1].split(",")
    cells[col] = "0.123"
    (suite_dir / "results.csv").write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")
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
    a = "rank,scenario,contender,detection_rate\n1,s,c,0.5\n"
    b = "rank,scenario,contender,detection_rate\n1,s,c,0.6\n1,s,d,0.1\n"
    assert diff_results(a, b) == ["s / d: new row", "s / c / detection_rate: committed '0.5', now '0.6'"]


FRESH = "rank,scenario,contender,detection_rate\n1,s,a,0.9\n2,s,b,0.5\n"


@pytest.mark.parametrize(
    ("committed", "expected"),
    [
        # A duplicate placed before the real row.
        ("rank,scenario,contender,detection_rate\n1,s,a,1.0\n1,s,a,0.9\n2,s,b,0.5\n", "duplicate row"),
        # An extra column.
        ("rank,scenario,contender,detection_rate,x\n1,s,a,0.9,1\n2,s,b,0.5,1\n", "extra columns ['x']"),
        # A missing column.
        ("rank,scenario,contender\n1,s,a\n2,s,b\n", "missing columns ['detection_rate']"),
        # Reordered rows.
        ("rank,scenario,contender,detection_rate\n2,s,b,0.5\n1,s,a,0.9\n", "row order differs"),
        # Reordered columns.
        ("scenario,rank,contender,detection_rate\ns,1,a,0.9\ns,2,b,0.5\n", "different order"),
        # CRLF line endings.
        (FRESH.replace("\n", "\r\n"), "CRLF"),
    ],
)
def test_check_is_strict(committed: str, expected: str) -> None:
    problems = diff_results(committed, FRESH)
    assert any(expected in p for p in problems), problems
    assert diff_results(FRESH, FRESH) == []


def test_fast_but_noisy_contender_does_not_rank_first_at_the_budget(tmp_path: Path) -> None:
    noisy = f"{FIXTURES / 'noisy_detector.py'}:FastNoisy"
    (tmp_path / "suite.toml").write_text(
        'description = "fast-but-noisy"\n'
        'scenarios = ["addsafe-disconnection"]\n'
        "runs = 8\nseed = 3\ncalibration_runs = 100\nfalse_alarm_budget = 0.1\n"
        f'contenders = [{{ detector = "{noisy}", label = "noisy" }}, {{ detector = "aekf" }}]\n'
    )
    suite = load_suite(tmp_path / "suite.toml")
    generate(suite, tmp_path, jobs=2)
    frame = pd.read_csv(tmp_path / "results.csv").set_index(["scenario", "contender"])
    row_noisy, row_aekf = (
        frame.loc[("addsafe-disconnection", "noisy")],
        frame.loc[("addsafe-disconnection", "aekf")],
    )
    # Natively the noisy contender "detects" everything and has many false-alarm runs ...
    assert row_noisy["detection_rate"] >= 0.85
    assert row_noisy["false_alarm_rate"] > 0.5
    # ... at the budget it is worse and ranks below aekf.
    assert row_noisy["detection_rate_at_budget"] < row_aekf["detection_rate_at_budget"]
    assert row_aekf["rank"] == 1 and row_noisy["rank"] == 2


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("scenarios = []\nruns = 3\nseed = 1\n", "scenarios"),
        ('scenarios = ["addsafe-nominal"]\nruns = 0\nseed = 1\n', "runs"),
        ('scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\ncolour = 2\n', "colour"),
        ('scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\ncontenders = 5\n', "contenders"),
        ('scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\ncalibration_runs = 200\n', "calibration_runs"),
        (
            'scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\ncalibration_scenario = "x"\n',
            "calibration_scenario",
        ),
        (
            'scenarios = ["addsafe-nominal"]\nruns = 3\nseed = 1\n'
            'calibration_scenarios = ["addsafe-runaway"]\n',
            "calibration_scenarios",
        ),
    ],
)
def test_suite_validation(tmp_path: Path, text: str, key: str) -> None:
    (tmp_path / "suite.toml").write_text(text)
    with pytest.raises(InputError, match=f": {key}:"):
        load_suite(tmp_path / "suite.toml")


def test_builtin_suite_lists_every_builtin_tuning() -> None:
    suite = load_suite(Path(__file__).resolve().parents[2] / "leaderboard" / "suite.toml")
    names = {c.name for c in suite.contenders}
    assert {"ekf", "ekf=paper", "ekf=paper-si", "ekf=aekf-q", "ekf=aekf-q-si", "aekf", "aekf=paper",
            "aekf=paper-si", "aekf=boizot", "linear-residual"} <= names  # fmt: skip
    assert {"addsafe-disconnection", "addsafe-nominal", "addsafe-quiet"} <= set(suite.scenarios)
    from fddbench.sim.faults import FAULTS

    assert {f"addsafe-{k}" for k in FAULTS if k not in ("none", "disconnection")} <= set(suite.scenarios)


def test_tied_contenders_share_a_rank() -> None:
    import numpy as np

    from fddbench.study.leaderboard.compute import rank_groups

    idx = pd.MultiIndex.from_arrays([["s"] * 40, list(range(40))])
    detections = {
        "a": pd.Series(np.arange(40) < 36, index=idx),  # 36 of 40
        "b": pd.Series(np.arange(40) < 35, index=idx),  # 35: one discordant pair, a tie
        "c": pd.Series(np.arange(40) < 10, index=idx),  # 10: 26 discordant pairs, worse
        "d": pd.Series(np.arange(40) < 9, index=idx),
    }
    assert rank_groups(["a", "b", "c", "d"], detections) == {"a": 1, "b": 1, "c": 3, "d": 3}
    # Everyone at zero (addsafe-quiet) is one group, as is everyone at one.
    zero = {k: pd.Series(False, index=idx) for k in "abc"}
    assert set(rank_groups(["a", "b", "c"], zero).values()) == {1}


@pytest.mark.slow  # ~1 100 runs of the EKF
def test_pooled_calibration_holds_its_budget_on_a_held_out_envelope_twin() -> None:
    # Calibrated on addsafe-nominal alone, the ekf false-alarmed in 5 of 100 runs of the envelope
    # (all at low dynamic pressure): the nominal runs never saw those flight points.
    from fddbench.score.stats import wilson_interval
    from fddbench.study.calibration import calibrate_contenders
    from fddbench.study.campaign import Contender, run_campaign
    from fddbench.study.leaderboard.suite import load_suite

    budget, runs = 0.01, 100
    suite = load_suite(Path(__file__).resolve().parents[2] / "leaderboard" / "suite.toml")
    twins = list(suite.twins())
    assert "addsafe-envelope:fault-free" in twins and len(twins) == 3
    ekf = Contender("ekf")
    cal = run_campaign([ekf], twins, runs=334, first_run=runs, seed=20261213, jobs=2, keep_indicators=True)
    held = run_campaign([ekf], ["addsafe-envelope:fault-free"], runs=runs, seed=20261213, jobs=2,
                        keep_indicators=True)  # fmt: skip
    rows, record = calibrate_contenders([ekf], held, cal, budget, suffix="", per_scenario=True)
    alarmed = sum(r["false_alarm_episodes"] > 0 for r in rows)
    lo, hi = wilson_interval(alarmed, runs)
    assert lo <= budget <= hi, (alarmed, runs, record)


def test_check_is_byte_exact_on_the_three_files(suite_dir: Path, tmp_path: Path) -> None:
    import shutil

    from fddbench.study.leaderboard.check import compare_boards

    suite = load_suite(suite_dir / "suite.toml")
    fresh = tmp_path / "fresh"
    generate(suite, fresh, jobs=1)
    board = tmp_path / "board"

    def edited(name: str, change) -> list[str]:
        shutil.rmtree(board, ignore_errors=True)
        shutil.copytree(fresh, board)
        (board / name).write_bytes(change((fresh / name).read_bytes()))
        return compare_boards(board, fresh)

    shutil.copytree(fresh, board)
    assert compare_boards(board, fresh) == []
    for name in ("results.csv", "results.json", "README.md"):
        assert edited(name, lambda b: b.rstrip(b"\n")), name  # the final newline removed
    assert edited("README.md", lambda b: b.replace(b"\n", b"\x0c", 1))  # a form feed for a newline
    assert edited("README.md", lambda b: b.replace(b"\n", "\u2028".encode(), 1))
    quoted = edited("results.csv", lambda b: b.replace(b",ekf,", b',"ekf",', 1))
    assert quoted and "not byte for byte" in quoted[0], quoted


@pytest.mark.slow  # a git history and two boards (~13 s)
def test_a_hand_edited_date_is_caught_from_the_history(suite_dir: Path) -> None:
    import json
    import os
    import subprocess

    def git(*args: str, date: str = "2026-01-02T12:00:00") -> None:
        who = {f"GIT_{r}_{k}": "t" for r in ("AUTHOR", "COMMITTER") for k in ("NAME", "EMAIL")}
        env = {**os.environ, **who, "GIT_COMMITTER_DATE": date, "GIT_AUTHOR_DATE": date}
        subprocess.run(["git", *args], cwd=suite_dir, check=True, capture_output=True, env=env)

    suite = load_suite(suite_dir / "suite.toml")
    generate(suite, suite_dir, jobs=1)
    git("init", "-q")
    git("add", "-A")
    git("commit", "-qm", "board")  # the inputs' hash first committed on 2026-01-02
    assert check(suite, suite_dir, jobs=1) != []  # the files say today; the history says 01-02
    generate(suite, suite_dir, jobs=1)
    meta = json.loads((suite_dir / "results.json").read_text())
    assert meta["inputs_last_changed"] == "2026-01-02"
    git("commit", "-qam", "dated from the history", date="2026-01-03T12:00:00")
    assert check(suite, suite_dir, jobs=1) == []
    # A consistent hand edit of the date in README and JSON no longer passes.
    for name in ("README.md", "results.json"):
        path = suite_dir / name
        path.write_text(path.read_text().replace("2026-01-02", "2025-06-30"))
    git("commit", "-qam", "forged date", date="2026-01-04T12:00:00")
    problems = check(suite, suite_dir, jobs=1)
    assert any("2025-06-30" in p for p in problems), problems


def test_a_custom_suite_never_overwrites_a_file_it_did_not_write(suite_dir: Path) -> None:
    mine = "# My project\n\nThis README is mine.\n"
    (suite_dir / "README.md").write_text(mine)
    res = subprocess.run(
        [sys.executable, "-m", "fddbench", "leaderboard", "--suite", str(suite_dir / "suite.toml"),
         "--quiet"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert (
        len(res.stderr.strip().splitlines()) == 1 and "README.md" in res.stderr and "untouched" in res.stderr
    )
    assert (suite_dir / "README.md").read_text() == mine and not (suite_dir / "results.csv").exists()
    out = suite_dir / "board"
    res = subprocess.run(
        [sys.executable, "-m", "fddbench", "leaderboard", "--suite", str(suite_dir / "suite.toml"), "--out",
         str(out), "--quiet", "--jobs", "1"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert (suite_dir / "README.md").read_text() == mine
    assert {p.name for p in out.iterdir()} == {
        "results.csv",
        "results.json",
        "README.md",
        "index.html",
        "cost.md",
    }
    assert f"from {suite_dir.name}/suite.toml" in (out / "README.md").read_text().splitlines()[0]


ISOLATING_SUITE = """
description = "isolation and cost"
scenarios = ["addsafe-runaway", "addsafe-sensor-stuck", "addsafe-nominal"]
runs = 4
seed = 3
calibration_runs = 40
false_alarm_budget = 0.25
tradeoff_budgets = [0.25]
contenders = [{ detector = "glr-bank" }, { detector = "innovation-cusum" }, { detector = "pca-t2spe" }]
"""


def test_the_board_ranks_isolating_contenders_and_writes_their_cost(tmp_path: Path) -> None:
    (tmp_path / "suite.toml").write_text(ISOLATING_SUITE)
    suite = load_suite(tmp_path / "suite.toml")
    generate(suite, tmp_path, jobs=2)
    frame = pd.read_csv(tmp_path / "results.csv")
    overall = frame[frame["scenario"] == "overall"].set_index("contender")
    # Only the contender that names kinds has an isolation rate, at the budget's detections.
    assert overall.loc["glr-bank", "isolation_rate_at_budget"] >= 0.5
    assert pd.isna(overall.loc["innovation-cusum", "isolation_rate_at_budget"])
    readme = (tmp_path / "README.md").read_text()
    section = readme.split("## Isolation", 1)[1].split("\n## ", 1)[0]
    assert "glr-bank" in section and "innovation-cusum" not in section and "runaway" in section
    page = (tmp_path / "index.html").read_text()
    assert 'id="isolation-table"' in page and "glr-bank: kind named, share of the detected runs" in page
    confusion = json.loads((tmp_path / "results.json").read_text())["calibration"]["confusion_at_budget"]
    assert set(confusion) == {"glr-bank"} and {t for t, _, _ in confusion["glr-bank"]} == {
        "runaway",
        "sensor-stuck",
    }
    # The cost: one row per contender, positive, in a file --check does not compare.
    cost = (tmp_path / "cost.md").read_text()
    assert GENERATED_BY in cost.splitlines()[0] and "(cost.md)" in readme
    rows = [line.split("|") for line in cost.splitlines() if line.startswith("| `")]
    assert {r[1].strip().strip("`") for r in rows} == {"glr-bank", "innovation-cusum", "pca-t2spe"}
    assert all(float(r[2]) > 0 and float(r[3]) >= float(r[2]) for r in rows)
    (tmp_path / "cost.md").write_text(cost.replace(rows[0][2], " 9999.99 "))
    assert check(suite, tmp_path, jobs=2) == []
