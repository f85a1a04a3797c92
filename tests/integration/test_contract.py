"""Every registered detector, with every shipped tuning, passes every contract check."""

from __future__ import annotations

import pytest

from fddbench.detect.checks import CHECKS, run_checks
from fddbench.detect.registry import list_tunings, make_detector, registered

CASES = [(d, t) for d in registered() for t in list_tunings(d)]


@pytest.mark.parametrize(("detector", "tuning"), CASES)
def test_detector_passes_contract(detector: str, tuning: str) -> None:
    results = run_checks(lambda: make_detector(detector, tuning))
    assert [r.name for r in results] == list(CHECKS)
    failed = {r.name: r.message for r in results if not r.passed}
    assert not failed, failed


def test_builtins_are_registered() -> None:
    assert {"ekf", "aekf", "linear-residual", "ukf"} <= set(registered())
