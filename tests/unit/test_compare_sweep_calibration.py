"""Paired statistics, grid parsing, Pareto fronts and threshold calibration on constructed data."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from fddbench.errors import InputError
from fddbench.score.stats import mcnemar_exact
from fddbench.study.calibration import calibrate_threshold, persistent_max, rescore
from fddbench.study.campaign import Contender
from fddbench.study.compare import NSD, compare_frame
from fddbench.study.sweep import grid_contenders, pareto_mask, parse_grid_item


def _runs(
    name: str, detected: list[bool], delays: list[float], fa: list[int], scenario: str = "s"
) -> list[dict]:
    return [
        {"scenario": scenario, "contender": name, "run": i, "status": "ok", "fault_time_s": 10.0,
         "detected": "true" if d else "false", "detection_delay_s": dl if d else math.nan,
         "false_alarm_episodes": f}
        for i, (d, dl, f) in enumerate(zip(detected, delays, fa, strict=True))
    ]  # fmt: skip


def test_mcnemar_known_values() -> None:
    assert mcnemar_exact(0, 0) == 1.0
    assert np.isclose(mcnemar_exact(10, 0), 2 * 0.5**10)
    assert np.isclose(mcnemar_exact(1, 9), 2 * (1 + 10) * 0.5**10)


def test_paired_differences_on_constructed_runs() -> None:
    n = 30
    base = _runs("a", [True] * n, [1.0] * n, [0] * n)
    # b detects the same runs 0.5 s earlier, misses nothing, adds false alarms on 12 runs.
    better = _runs("b", [True] * n, [0.5 + 0.01 * i for i in range(n)], [1] * 12 + [0] * 18)
    # c misses 12 runs that a detects.
    worse = _runs("c", [False] * 12 + [True] * 18, [1.0] * n, [0] * n)
    cmp = compare_frame(pd.DataFrame(base + better + worse), ["a", "b", "c"], ["s"]).set_index(
        ["contender", "metric"]
    )
    # Faster, but with more false alarms: an operating point, not a better detector.
    assert cmp.loc[("b", "detection_delay_s"), "verdict"].startswith("trade-off: better delay but more false")
    assert "--calibrate-far" in cmp.loc[("b", "detection_delay_s"), "verdict"]
    assert cmp.loc[("b", "detection_delay_s"), "ci_hi"] < 0
    assert cmp.loc[("b", "detection_rate"), "verdict"].startswith(NSD + ", at different false-alarm rates")
    assert cmp.loc[("b", "false_alarm_rate"), "verdict"] == "worse"
    assert np.isclose(cmp.loc[("b", "false_alarm_rate"), "p_value"], mcnemar_exact(12, 0))
    assert cmp.loc[("c", "detection_rate"), "verdict"] == "worse"
    assert np.isclose(cmp.loc[("c", "detection_rate"), "difference"], -12 / 30)


def test_tradeoff_verdict_needs_opposite_directions_and_a_margin() -> None:
    n = 30
    base = _runs("a", [True] * n, [1.0] * n, [1] * 6 + [0] * 24)
    # Faster and with fewer false alarms: better, no trade-off.
    both = _runs("b", [True] * n, [0.5 + 0.01 * i for i in range(n)], [0] * n)
    # Faster with one more false-alarm run of 30 (0.033 > FA_MARGIN, not significant): trade-off.
    slight = _runs("c", [True] * n, [0.5 + 0.01 * i for i in range(n)], [1] * 7 + [0] * 23)
    # Same false-alarm runs: a plain verdict.
    same = _runs("d", [True] * n, [0.5 + 0.01 * i for i in range(n)], [1] * 6 + [0] * 24)
    cmp = compare_frame(pd.DataFrame(base + both + slight + same), ["a", "b", "c", "d"], ["s"])
    cmp = cmp.set_index(["contender", "metric"])
    assert cmp.loc[("b", "detection_delay_s"), "verdict"] == "better"
    assert cmp.loc[("c", "false_alarm_rate"), "verdict"] == NSD
    assert cmp.loc[("c", "detection_delay_s"), "verdict"].startswith("trade-off: better delay but more false")
    assert cmp.loc[("d", "detection_delay_s"), "verdict"] == "better"
    calibrated = compare_frame(pd.DataFrame(base + slight), ["a", "c"], ["s"], calibrated=True)
    verdict = calibrated.set_index("metric").loc["detection_delay_s", "verdict"]
    assert verdict.startswith("trade-off") and "--calibrate-far" not in verdict


def test_identical_contenders_are_not_significantly_different() -> None:
    rng = np.random.default_rng(0)
    det = list(rng.random(40) < 0.8)
    a = _runs("a", det, list(rng.exponential(1.0, 40)), list(rng.integers(0, 2, 40)))
    b = [{**r, "contender": "b"} for r in a]
    cmp = compare_frame(pd.DataFrame(a + b), ["a", "b"], ["s"])
    assert set(cmp["verdict"]) == {NSD}


def test_contender_spec() -> None:
    c = Contender.parse("aekf=paper,gamma0=4,lam=0.3")
    assert (c.detector, c.tuning, c.overrides, c.name) == (
        "aekf",
        "paper",
        (("gamma0", "4"), ("lam", "0.3")),
        "aekf=paper,gamma0=4,lam=0.3",
    )
    assert Contender.parse("ekf", "base").name == "base"
    with pytest.raises(InputError):
        Contender.parse("ekf,gamma0")


def test_grid_forms_and_validation() -> None:
    assert parse_grid_item("window_s=0.1,0.3") == ("window_s", ["0.1", "0.3"])
    k, v = parse_grid_item("gamma1=linspace(10, 40, 4)")
    assert k == "gamma1" and [float(x) for x in v] == [10.0, 20.0, 30.0, 40.0]
    k, v = parse_grid_item("lam=logspace(-1,1,3)")
    assert np.allclose([float(x) for x in v], [0.1, 1.0, 10.0])
    contenders, keys = grid_contenders("aekf", None, ["window_s=0.1,0.3", "gamma1=10,20,40"])
    assert len(contenders) == 6 and keys == ["window_s", "gamma1"]
    assert contenders[0].name == "aekf[window_s=0.1,gamma1=10]"
    with pytest.raises(InputError, match="--grid: gamma3: unknown tuning key"):
        grid_contenders("aekf", None, ["gamma3=1,2"])
    with pytest.raises(InputError, match="expected float"):
        grid_contenders("aekf", None, ["gamma0=abc"])


def test_pareto_mask() -> None:
    delay = np.array([1.0, 2.0, 0.5, 1.5, np.nan])
    far = np.array([0.1, 0.05, 0.3, 0.2, 0.0])
    assert pareto_mask(delay, far).tolist() == [True, True, True, False, True]


def test_threshold_calibration_meets_the_budget() -> None:
    rng = np.random.default_rng(3)
    runs = [rng.normal(0, 1, 500) for _ in range(100)]
    for far in (0.0, 0.05, 0.2):
        thr = calibrate_threshold(runs, 1, far)
        alarmed = sum(np.any(x > thr) for x in runs)
        assert alarmed <= math.floor(far * 100)
    thr5 = calibrate_threshold(runs, 5, 0.05)
    assert thr5 < calibrate_threshold(runs, 1, 0.05)
    assert persistent_max(np.array([0, 3, 3, 1, 5]), 2) == 3.0


def test_rescore_uses_the_calibrated_threshold() -> None:
    ind = np.zeros(200)
    ind[150:] = 1.0
    row = {"scenario": "s", "contender": "x", "run": 0, "fault_time_s": 1.0, "detected": False}
    out = rescore(row, ind, 0.01, 0.5, 1)
    assert out["detected"] and np.isclose(out["detection_delay_s"], 0.5) and out["false_alarm_episodes"] == 0


def test_a_failed_run_is_a_false_alarm_and_a_miss_at_every_point_of_the_tradeoff_curve() -> None:
    from fddbench.study.calibration import tradeoff_curve

    ind = np.zeros(200)
    ind[150:] = 1.0
    rows = [
        {"scenario": "s", "contender": "x", "run": i, "status": "ok", "fault_time_s": 1.0} for i in (0, 1)
    ]
    rows.append({"scenario": "s", "contender": "x", "run": 2, "status": "error", "fault_time_s": 1.0})
    indicators = {("s", "x", 0): (ind, 0.01), ("s", "x", 1): (ind / 2, 0.01)}
    curve = tradeoff_curve(rows, indicators, samples=1, levels=3)
    assert curve and all(p["false_alarm_rate"] == pytest.approx(1 / 3) for p in curve)
    # At the lowest threshold run 0 is detected, run 1 sits at it; the failed run never is.
    assert max(p["detection_rate"] for p in curve) == pytest.approx(1 / 3)
