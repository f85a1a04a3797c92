"""The paper's qualitative results (sec. V) as acceptance tests on addsafe-disconnection.

The EKF runs with the paper's tuning (its printed Q), the A-EKF with our calibrated default.
Each claim is checked over the same 20 Monte Carlo runs (parametric uncertainty, turbulence,
sensor noise), so these are statements about the population, not one lucky trace.
"""

from __future__ import annotations

import numpy as np

from .paper_runs import RUNS, paper_runs

DISC, QUIET = "addsafe-disconnection", "addsafe-quiet"


def _delays(rows: list[dict]) -> np.ndarray:
    return np.array([np.nan if r["detection"] is None else r["detection"] - r["t_f"] for r in rows])


def test_claim1_both_filters_detect_and_aekf_never_alarms_early() -> None:
    ekf, aekf = paper_runs(DISC, "ekf", "paper"), paper_runs(DISC, "aekf")
    d_ekf, d_aekf = _delays(ekf), _delays(aekf)
    assert np.mean(~np.isnan(d_ekf)) >= 0.9
    assert np.mean(~np.isnan(d_aekf)) >= 0.9
    assert sum(r["false_alarms"] for r in aekf) == 0
    # The paper's EKF (Q44 = 100) wanders into the band on a few uncertain runs; see README.
    assert sum(r["false_alarms"] > 0 for r in ekf) <= 0.15 * RUNS
    both = ~np.isnan(d_ekf) & ~np.isnan(d_aekf)
    gap = np.median(d_aekf[both] - d_ekf[both])
    assert gap < 0.5, f"median A-EKF - EKF detection gap {gap:.2f} s"


def test_claim2_aekf_steadier_before_the_fault() -> None:
    s_ekf = np.median([r["pre_std"] for r in paper_runs(DISC, "ekf", "paper")])
    s_aekf = np.median([r["pre_std"] for r in paper_runs(DISC, "aekf")])
    assert s_aekf < 0.5 * s_ekf, (s_aekf, s_ekf)


def test_claim3_ekf_with_aekf_q_does_not_reach_the_band_within_5s() -> None:
    d = _delays(paper_runs(DISC, "ekf", "aekf-q"))
    assert np.all(np.isnan(d) | (d > 5.0)), d


def test_claim4_aekf_error_inside_3_sigma_is_judged_after_the_fault() -> None:
    # Fig. 4: the error stays inside +-3 sigma. Pooled over the run this reads ~0.95, but the
    # pre-fault half is ~1 by construction; the claim is about the transient after the fault.
    rows = paper_runs(DISC, "aekf")
    pre = np.mean([r["within_3sigma_pre_fault"] for r in rows])
    post = np.mean([r["within_3sigma_post_fault"] for r in rows])
    assert pre >= 0.99, pre
    # Measured: ~0.61 in [t_f, t_f + 2 s] (NEES ~40): the A-EKF is overconfident during the
    # transient, so the paper's claim does not hold on this plant (detectors/README.md). If this
    # assertion fails, the filter now meets the claim: update the README and this test.
    assert post < 0.9, post


def test_claim5_theta_near_1_before_rises_after_and_returns() -> None:
    rows = paper_runs(DISC, "aekf")
    pre = np.array([r["theta_pre_max"] for r in rows])
    peak = np.array([r["theta_post_max"] for r in rows])
    end = np.array([r["theta_end"] for r in rows])
    assert np.median(pre) < 1.5 and np.mean(pre < 2.0) >= 0.8, pre
    assert np.mean(peak > 10.0) >= 0.9, peak
    assert np.median(end) < 0.25 * np.median(peak) and np.mean(end < 0.5 * peak) >= 0.8, (end, peak)


def test_claim6_quiet_rod_is_slower_or_missed() -> None:
    for det, tuning in (("ekf", "paper"), ("aekf", None)):
        moving, quiet = _delays(paper_runs(DISC, det, tuning)), _delays(paper_runs(QUIET, det, tuning))
        rate_m, rate_q = np.mean(~np.isnan(moving)), np.mean(~np.isnan(quiet))
        slower = np.nanmedian(quiet) > np.nanmedian(moving) if rate_q > 0 else True
        assert rate_q < rate_m or slower, (det, rate_m, rate_q, np.nanmedian(moving), np.nanmedian(quiet))
