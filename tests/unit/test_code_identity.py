"""The code identity a sandbox reports: which installed distribution provides a detector."""

from __future__ import annotations

from importlib.metadata import packages_distributions, version

import pytest

from fddbench.detect.identity import distribution_of as _distribution_of
from fddbench.detect.sandbox import DetectorRef, describe


def _slow_answer(top: str) -> str | None:
    """What every distribution's metadata says (the lookup the fast path avoids)."""
    dists = packages_distributions().get(top, [])
    return f"{dists[0]} {version(dists[0])}" if dists else None


@pytest.mark.parametrize(
    "top",
    [
        "fddbench",  # named like its module: the fast path
        "yaml",  # PyYAML: another name, found by the full scan
        "_pytest",  # a second top-level module of pytest
        "no_such_module_anywhere",
    ],
)
def test_distribution_lookup_agrees_with_the_full_metadata_scan(top: str) -> None:
    assert _distribution_of.__wrapped__(top) == _slow_answer(top)


def test_a_built_in_detector_reports_its_distribution_and_source_hash() -> None:
    code = describe(DetectorRef("ekf"))["code"]
    assert code["class"] == "fddbench.detectors.ekf:EKF"
    assert code["distribution"] == f"fddbench {version('fddbench')}"
    assert len(code["sha256"]) == 64
