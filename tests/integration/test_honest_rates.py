"""No contender can rise by failing: failures count in every rate, divergence is scored on its prefix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fddbench.score.summary import summarise_group
from fddbench.study.campaign import Contender, run_campaign
from fddbench.study.compare import compare

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
GAMING = f"{FIXTURES / 'gaming_detectors.py'}"


def _summary(res, contender: str, scenario: str) -> dict:
    runs = res.runs
    return summarise_group(runs[(runs["contender"] == contender) & (runs["scenario"] == scenario)])


def test_a_contender_that_fails_instead_of_alarming_early_gains_nothing() -> None:
    contenders = [Contender("ekf"), Contender(f"{GAMING}:FailsInsteadOfAlarmingEarly", label="gaming")]
    res = run_campaign(contenders, ["addsafe-nominal"], runs=30, seed=20261213, jobs=2)
    honest, gaming = _summary(res, "ekf", "addsafe-nominal"), _summary(res, "gaming", "addsafe-nominal")
    assert honest["false_alarm_runs"] >= 1  # else this test could not fail
    assert gaming["failed_runs"] >= 1 and gaming["failed_rate"] == gaming["failed_runs"] / 30
    assert gaming["false_alarm_rate"] >= honest["false_alarm_rate"]
    # Each failed run is one episode over its pre-fault flight time: the same exposure.
    assert gaming["pre_fault_hours"] == pytest.approx(honest["pre_fault_hours"])
    # compare pairs every run, failed ones included, and says how many each side failed.
    table = compare(res)
    fa = table[table["metric"] == "false_alarm_rate"].iloc[0]
    assert (
        fa["pairs"] == 30 and fa["contender_failed"] == gaming["failed_runs"] and fa["baseline_failed"] == 0
    )
    assert fa["contender_value"] >= fa["baseline_value"]


def test_a_crashing_contenders_failed_runs_are_misses_and_false_alarm_runs() -> None:
    crashing = Contender(f"{FIXTURES / 'broken_detectors.py'}:Raises", label="raises")
    res = run_campaign([crashing], ["addsafe-disconnection"], runs=3, seed=5, jobs=1)
    row = _summary(res, "raises", "addsafe-disconnection")
    assert row["failed_runs"] == 3 and row["failed_rate"] == 1.0
    assert row["fault_runs"] == 3 and row["detection_rate"] == 0.0
    assert row["false_alarm_runs"] == 3 and row["false_alarm_rate"] == 1.0


def test_a_diverging_filter_is_diverged_and_scored_on_its_prefix() -> None:
    blows = Contender(f"{GAMING}:AlarmsThenBlowsUp", label="blows")
    late = Contender(f"{GAMING}:AlarmsThenBlowsUp", overrides=(("alarm_s", "15.0"),), label="late")
    res = run_campaign([blows, late], ["addsafe-disconnection"], runs=2, seed=5, jobs=1)
    for label in ("blows", "late"):
        rows = res.runs[res.runs["contender"] == label]
        assert set(rows["status"]) == {"diverged"}
        assert rows["message"].str.contains("diverged at sample 1200: variance non-finite").all()
        assert rows["diverged_at_s"].astype(float).to_numpy() == pytest.approx([12.0, 12.0])
        assert rows["duration_s"].astype(float).to_numpy() == pytest.approx([12.0, 12.0])
    early = res.runs[res.runs["contender"] == "blows"]
    # The alarm at 10.5 s came before the blow-up at 12 s: a detection, 0.5 s after the fault.
    assert early["detected"].all()
    assert early["detection_delay_s"].astype(float).to_numpy() == pytest.approx([0.5, 0.5])
    assert _summary(res, "blows", "addsafe-disconnection")["detection_rate"] == 1.0
    # An alarm that would have come only after the blow-up is a miss.
    assert _summary(res, "late", "addsafe-disconnection")["detection_rate"] == 0.0


@pytest.mark.slow  # 330 runs: every built-in tuning on the runaway (~15 s)
def test_the_builtin_filters_do_not_fail_on_the_runaway() -> None:
    # The +1 hard-over drove x2..x4 to their bounds and P22 / P33 to 1e149-1e248 before the
    # covariance was kept within the state domain (issue 29): 44 failed runs of 330.
    from fddbench.study.leaderboard.compute import unique_contenders
    from fddbench.study.leaderboard.suite import load_suite

    suite = load_suite(Path(__file__).resolve().parents[2] / "leaderboard" / "suite.toml")
    contenders = [c for c, _ in unique_contenders(suite.contenders)]
    res = run_campaign(contenders, ["addsafe-runaway"], runs=30, seed=20261213, jobs=2)
    failed = res.runs[res.runs["status"] != "ok"]
    assert failed.empty, failed[["contender", "run", "status", "message"]].to_string()
    assert isinstance(res.runs, pd.DataFrame) and len(res.runs) == 30 * len(contenders)


def test_isolation_fields_are_empty_for_a_detector_that_names_no_kind(tmp_path: Path) -> None:
    from fddbench.score.load import load_results

    res = run_campaign(["ekf"], ["addsafe-disconnection"], runs=3, seed=5, jobs=1, out=tmp_path / "o")
    for summary in (res.summary, load_results(tmp_path / "o").summary):
        row = summary.iloc[0]
        assert row["detected_runs"] >= 1  # something to isolate, had it named a kind
        assert pd.isna(row["isolated_runs"]) and pd.isna(row["isolation_rate"])
    import csv

    with open(tmp_path / "o" / "summary.csv", newline="") as f:
        cells = next(csv.DictReader(f))
    assert cells["isolated_runs"] == "" and cells["isolation_rate"] == ""


def test_per_sample_labels_through_the_sandbox_give_isolation_times(tmp_path: Path) -> None:
    plugin = Path(__file__).resolve().parents[1] / "fixtures" / "isolating_detector.py"
    res = run_campaign([f"{plugin}:LabelledTrackingLoss"], ["addsafe-runaway"], runs=4, seed=3, jobs=1,
                                out=tmp_path / "o")  # fmt: skip
    det = res.runs[res.runs["detected"].fillna(False)]
    assert len(det) >= 2
    named = det[det["isolated_kind"].notna()]
    assert (named["isolated_kind"].astype(str) == "runaway").all() and named["isolated_correctly"].all()
    # Named 0.2 s after an alarm starts: at the detection's onset + 0.2 s (20 samples at 100 Hz).
    gap = (named["isolation_time_s"] - named["detection_time_s"]).to_numpy(float)
    assert np.allclose(gap, 0.2, atol=1e-9), gap
    assert ((named["isolation_delay_s"] - named["detection_delay_s"]).to_numpy(float) > 0).all()
    s = res.summary.iloc[0]
    assert s["isolation_rate"] == pytest.approx(len(named) / len(det))
    assert s["isolation_delay_median_s"] == pytest.approx(float(np.median(named["isolation_delay_s"])))
    assert (tmp_path / "o" / "confusion.csv").exists()


def test_the_confusion_matrix_is_a_campaign_figure(tmp_path: Path) -> None:
    from fddbench.study.plots import plot_campaign

    plugin = Path(__file__).resolve().parents[1] / "fixtures" / "isolating_detector.py"
    contenders = [f"{plugin}:TrackingLoss", f"{plugin}:LabelledTrackingLoss"]
    run_campaign(
        contenders, ["addsafe-runaway", "addsafe-jamming"], runs=3, seed=3, jobs=1, out=tmp_path / "o"
    )
    paths = plot_campaign(tmp_path / "o")
    png = next(p for p in paths if p.name == "campaign_confusion.png")
    assert png.stat().st_size > 10_000
    conf = pd.read_csv(next(p for p in paths if p.name == "campaign_confusion.csv"))
    assert set(conf["contender"]) == set(contenders)  # the API's labels: the references given
