"""Isolation metrics on constructed outputs: the named kind, its correctness, summary and confusion."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from fddbench.detect.outputs import VARIANCE_BOUND, divergence, output_problem
from fddbench.detector import DetectorOutput
from fddbench.score.metrics import isolation
from fddbench.score.results import RUN_COLUMNS
from fddbench.score.summary import confusion_matrix, summarise_group


@pytest.mark.parametrize(
    ("detected", "named", "kind", "expected"),
    [
        (True, "runaway", "runaway", ("runaway", True)),
        (True, "jamming", "runaway", ("jamming", False)),
        (False, "runaway", "runaway", (None, None)),  # no detection: nothing isolated
        (True, None, "runaway", (None, None)),  # detects only
        (True, "runaway", "none", (None, None)),  # fault-free: nothing to isolate
    ],
)
def test_isolation_of_one_run(detected, named, kind, expected) -> None:
    row = isolation(detected, named, kind)
    assert (row["isolated_kind"], row["isolated_correctly"]) == expected


def test_fault_class_must_be_a_short_string() -> None:
    out = DetectorOutput(alarm=np.zeros(3, bool), indicator=np.zeros(3), fault_class=7)  # type: ignore[arg-type]
    assert "fault_class" in output_problem(out, 3)
    assert (
        output_problem(
            DetectorOutput(alarm=np.zeros(3, bool), indicator=np.zeros(3), fault_class="leakage"), 3
        )
        is None
    )


def _rows(named: list[str | None], true_kind: str = "runaway") -> pd.DataFrame:
    rows = []
    for i, n in enumerate(named):
        iso = isolation(True, n, true_kind)
        rows.append({"scenario": "s", "contender": "c", "detector": "d", "tuning": "default", "run": i,
                     "status": "ok", "fault_kind": true_kind, "fault_time_s": 10.0, "detected": "true",
                     "detection_delay_s": 0.5, "false_alarm_episodes": 0, "alarm_onsets_pre_fault": 0,
                     "pre_fault_s": 10.0, "isolated_kind": iso["isolated_kind"],
                     "isolated_correctly": iso["isolated_correctly"]})  # fmt: skip
    return pd.DataFrame(rows).reindex(columns=list(RUN_COLUMNS))


def test_summary_isolation_rate_with_interval_and_confusion_counts() -> None:
    frame = _rows(["runaway", "runaway", "runaway", "jamming", None])
    row = summarise_group(frame)
    # Right among the detected runs (3 of 5), named or not: naming rarely does not look precise.
    assert row["isolated_runs"] == 4 and row["isolation_rate"] == pytest.approx(0.6)
    assert row["isolation_rate_lo"] < 0.6 < row["isolation_rate_hi"]
    conf = confusion_matrix(frame)
    assert conf.to_dict("records") == [
        {"contender": "c", "true_kind": "runaway", "isolated_kind": "runaway", "runs": 3},
        {"contender": "c", "true_kind": "runaway", "isolated_kind": "jamming", "runs": 1},
    ]
    assert confusion_matrix(_rows([None, None])).empty
    assert "isolation_rate" not in summarise_group(_rows([None]))
    # An empty cell (a typed frame's, or a CSV's) names no kind either.
    blank = _rows([None, None]).assign(isolated_kind="")
    assert "isolated_runs" not in summarise_group(blank) and confusion_matrix(blank).empty


@pytest.mark.parametrize("bad", [None, np.nan, np.inf, -np.inf])
def test_non_finite_values_are_a_divergence_wherever_they_are(bad) -> None:
    est = np.array([1.0, 2.0, 3.0, 4.0])
    states = np.ones((4, 3))
    if bad is not None:
        states[2, 1] = bad
    out = DetectorOutput(alarm=np.zeros(4, bool), indicator=np.zeros(4), estimate=est, states=states)
    assert output_problem(out, 4) is None  # the shapes are right: a divergence, not an error
    assert divergence(out, 4) == (None if bad is None else (2, "states non-finite"))


def test_variances_out_of_their_bounds_are_a_divergence_at_their_first_sample() -> None:
    var = np.array([1.0, 2.0, 3.0, 4.0])
    sv = np.ones((4, 4))
    sv[3, 2] = 2 * VARIANCE_BOUND
    out = DetectorOutput(alarm=np.zeros(4, bool), indicator=np.zeros(4), estimate=var, variance=var,
                         state_variances=sv)  # fmt: skip
    assert divergence(out, 4) == (3, "state_variances left [0, 1e10]")
    var[1] = -1e-3
    assert divergence(out, 4) == (1, "variance left [0, 1e10]")


def test_finite_values_whose_sum_overflows_are_accepted() -> None:
    big = np.full(4, 1e308)  # the sum is inf; every value is finite
    out = DetectorOutput(alarm=np.zeros(4, bool), indicator=big, estimate=np.float32([3e38] * 4))
    assert output_problem(out, 4) is None and divergence(out, 4) is None


T = np.arange(0, 20, 0.01)


def _labels(spans: list[tuple[float, str]]) -> np.ndarray:
    """Labels that take kind ``k`` from time ``t0`` on, for each (t0, k) in order."""
    out = np.array([""] * T.size, dtype=object)
    for t0, k in spans:
        out[T >= t0 - 1e-9] = k
    return out


@pytest.mark.parametrize(
    ("spans", "kind", "time", "correct"),
    [
        ([(10.8, "disconnection")], "disconnection", 10.8, True),  # after the detection at 10.5
        ([(9.0, "runaway")], "runaway", 10.5, False),  # named before the onset: taken at the detection
        ([(10.6, "jamming"), (11.5, "disconnection")], "jamming", 10.6, False),  # the first counts
        ([], None, None, None),  # never names a kind
    ],
    ids=["after-detection", "before-onset", "changing", "empty"],
)
def test_isolation_over_time_from_per_sample_labels(spans, kind, time, correct) -> None:
    row = isolation(True, None, "disconnection", T, _labels(spans), 10.5, 10.0)
    assert row["isolated_kind"] == kind and row["isolated_correctly"] == correct
    if time is None:
        assert row["isolation_time_s"] is None and row["isolation_delay_s"] is None
    else:
        assert row["isolation_time_s"] == pytest.approx(time)
        assert row["isolation_delay_s"] == pytest.approx(time - 10.0)


def test_the_one_string_form_means_from_the_detection_on() -> None:
    row = isolation(True, "leakage", "leakage", T, None, 12.25, 10.0)
    assert row == {"isolated_kind": "leakage", "isolated_correctly": True, "isolation_time_s": 12.25,
                   "isolation_delay_s": pytest.approx(2.25)}  # fmt: skip
    assert (
        isolation(False, "leakage", "leakage", T, _labels([(1.0, "leakage")]), None, 10.0)["isolated_kind"]
        is None
    )
    assert isolation(True, "leakage", "none", T, None, 3.0, None)["isolated_kind"] is None  # fault-free


def test_labels_are_checked_strictly() -> None:
    ok = DetectorOutput(alarm=np.zeros(3, bool), indicator=np.zeros(3), fault_labels=np.array(["", "a", "a"]))
    assert output_problem(ok, 3) is None
    wrong = DetectorOutput(alarm=np.zeros(3, bool), indicator=np.zeros(3), fault_labels=np.array([1, 2, 3]))
    assert "fault_labels holds 1" in output_problem(wrong, 3)
    short = DetectorOutput(alarm=np.zeros(3, bool), indicator=np.zeros(3), fault_labels=np.array(["a"]))
    assert "shape (1,)" in output_problem(short, 3)


def test_labels_travel_through_the_wire() -> None:
    from fddbench.detect.sandbox import wire

    labels = np.array(["", "", "runaway", "runaway", "jamming"], dtype=object)
    out = DetectorOutput(alarm=np.zeros(5, bool), indicator=np.zeros(5), fault_labels=labels)
    back = wire.output_from_arrays(wire.output_arrays(out, True, 5), 5)
    assert back.fault_labels.tolist() == labels.tolist()
    assert (
        wire.output_from_arrays(
            wire.output_arrays(DetectorOutput(np.zeros(5, bool), np.zeros(5)), True, 5), 5
        ).fault_labels
        is None
    )


def test_summary_gives_the_isolation_delay_with_its_interval() -> None:
    frame = _rows(["runaway", "runaway", "runaway", "jamming", None])
    frame["isolation_delay_s"] = [0.5, 0.7, 0.9, 1.0, None]
    row = summarise_group(frame)
    assert row["isolation_delay_median_s"] == pytest.approx(0.8)
    assert row["isolation_delay_median_s_lo"] <= 0.8 <= row["isolation_delay_median_s_hi"]


@pytest.mark.parametrize("compiled", [True, False])
def test_the_compiled_range_check_and_the_reductions_find_the_same_divergences(compiled, monkeypatch) -> None:
    from fddbench.detect import outputs

    if not compiled:
        monkeypatch.setattr(outputs, "compiled_unchecked", lambda name: None)
    cases = [  # (variance value at sample 2, expected)
        (VARIANCE_BOUND, None),
        (-0.0, None),
        (np.nextafter(VARIANCE_BOUND, np.inf), (2, "variance left [0, 1e10]")),
        (-1e-300, (2, "variance left [0, 1e10]")),
        (np.nan, (2, "variance non-finite")),
        (np.inf, (2, "variance non-finite")),
    ]
    for value, expected in cases:
        var = np.ones(4)
        var[2] = value
        plain = dict(alarm=np.zeros(4, bool), indicator=np.zeros(4), estimate=np.ones(4))
        assert divergence(DetectorOutput(**plain, variance=var), 4) == expected, value
        frozen = var.copy()
        frozen.flags.writeable = False  # not the compiled kernel's argument type: the reductions
        assert divergence(DetectorOutput(**plain, variance=frozen), 4) == expected, value
