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
    assert row["isolated_runs"] == 4 and row["isolation_rate"] == pytest.approx(0.75)
    assert row["isolation_rate_lo"] < 0.75 < row["isolation_rate_hi"]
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
