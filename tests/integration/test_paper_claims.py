"""The paper's qualitative results (sec. V) as acceptance tests, in both settings.

``addsafe-paper`` is the paper's own case (nominal plant, no turbulence), where the ``paper``
tunings (Q in normalised state units) must reproduce Fig. 2-5. ``addsafe-disconnection-matched``
adds parametric uncertainty and turbulence on the detectors' own model, and
``addsafe-disconnection`` (the benchmark case) the truth-only dynamics the model lacks; for both
we state what still holds. Rates are judged with
their Wilson interval over ``RUNS`` (50) runs, never as a zero on one seed. The same facts make
the table in ``detectors/README.md``; the last test keeps it current.
"""

from __future__ import annotations

import numpy as np

from fddbench.score.stats import wilson_interval

from .paper_runs import (
    DISC,
    DISC_FF,
    DISC_M,
    DISC_M_FF,
    PAPER,
    PAPER_FF,
    QUIET,
    RUNS,
    claims_table,
    delays,
    paper_runs,
    readme_table,
)


def _rate(flags) -> tuple[float, float, float]:
    k, n = int(np.sum(flags)), len(flags)
    return (k / n, *wilson_interval(k, n))


def _fa_runs(scenario: str, detector: str, tuning: str | None) -> list[bool]:
    return [r["false_alarms"] > 0 for r in paper_runs(scenario, detector, tuning)]


# --- addsafe-paper: the paper's own setting -----------------------------------------------


def test_paper_aekf_detects_fast_with_no_false_alarm_run() -> None:
    d = delays(paper_runs(PAPER, "aekf", "paper"))
    assert np.mean(~np.isnan(d)) >= 0.9 and np.nanmedian(d) < 1.5, d
    assert not any(_fa_runs(PAPER, "aekf", "paper"))
    # Over 50 fault-free runs as well: the upper bound of the false-alarm-run rate stays < 10 %.
    rate, _, hi = _rate(_fa_runs(PAPER_FF, "aekf", "paper"))
    assert rate == 0.0 and hi < 0.1, (rate, hi)


def test_paper_ekf_detects_and_both_filters_detect_every_run() -> None:
    for det in ("ekf", "aekf"):
        _, lo, _ = _rate(~np.isnan(delays(paper_runs(PAPER, det, "paper"))))
        assert lo > 0.9, (det, lo)
    _, _, hi = _rate(_fa_runs(PAPER_FF, "ekf", "paper"))
    assert hi < 0.1, hi


def test_paper_aekf_is_steadier_before_the_fault() -> None:
    s_ekf = np.median([r["pre_std"] for r in paper_runs(PAPER, "ekf", "paper")])
    s_aekf = np.median([r["pre_std"] for r in paper_runs(PAPER, "aekf", "paper")])
    assert s_aekf < s_ekf / 5, (s_aekf, s_ekf)


def test_paper_ekf_with_aekf_q_converges_late_so_fig3_does_not_hold_over_the_run() -> None:
    # The paper: with the A-EKF's Q the EKF "would not converge to zero anymore". Over the rest
    # of the run it does, late: no run within 5 s, nearly every run by the end.
    d = delays(paper_runs(PAPER, "ekf", "aekf-q"))
    assert np.mean(d <= 5.0) <= 0.1, d  # NaN (never) compares False
    assert np.mean(~np.isnan(d)) >= 0.9, d


def test_paper_theta_stays_near_1_then_rises_at_the_fault() -> None:
    rows = paper_runs(PAPER, "aekf", "paper")
    assert max(r["theta_pre_max"] for r in rows) < 1.5
    assert min(r["theta_post_max"] for r in rows) > 5.0
    assert np.median([r["theta_end"] for r in rows]) < 1.5  # back to 1 by the end of the run


def test_si_reading_of_q_is_why_the_printed_aekf_failed() -> None:
    # With Q read in SI units, Qd11 = 1e-9 m^2 is ~2 R: x1..x3 absorb the fault and theta never
    # rises. This is the reason the `paper` tunings use the normalised reading.
    d = delays(paper_runs(PAPER, "aekf", "paper-si"))
    assert np.mean(~np.isnan(d)) <= 0.1, d
    assert np.median([r["theta_post_max"] for r in paper_runs(PAPER, "aekf", "paper-si")]) < 1.5


def test_aekf_error_leaves_3_sigma_in_the_transient_and_returns_in_the_paper_setting() -> None:
    # Fig. 4's claim on both windows: in the first 0.5 s after the fault the A-EKF is
    # overconfident (NEES >> 1) in both settings; on [t_f + 0.5, t_f + 2 s] the paper setting
    # meets it. If this fails, update detectors/README.md and this test.
    for scenario, tuning in ((PAPER, "paper"), (DISC_M, None), (DISC, None)):
        rows = paper_runs(scenario, "aekf", tuning)
        assert np.mean([r["within_3sigma_pre_fault"] for r in rows]) >= 0.99
        assert np.mean([r["within_3sigma_early"] for r in rows]) < 0.9, scenario
    late = [r["within_3sigma_late"] for r in paper_runs(PAPER, "aekf", "paper")]
    assert np.mean(late) >= 0.95, late


# --- addsafe-disconnection-matched: uncertainty and turbulence on the detectors' own model ---


def test_uncertainty_makes_the_paper_tunings_raise_false_alarms() -> None:
    # theta saturates before the fault when I's level moves with the sampled parameters.
    for det in ("ekf", "aekf"):
        _, lo, _ = _rate(_fa_runs(DISC_M_FF, det, "paper"))
        assert lo > 0.05, (det, lo)
    assert np.median([r["theta_pre_max"] for r in paper_runs(DISC_M, "aekf", "paper")]) > 5.0


def test_defaults_detect_every_run_with_few_false_alarms() -> None:
    d_ekf, d_aekf = delays(paper_runs(DISC_M, "ekf")), delays(paper_runs(DISC_M, "aekf"))
    for d in (d_ekf, d_aekf):
        rate, lo, _ = _rate(~np.isnan(d))
        assert rate >= 0.95 and lo > 0.85, (rate, lo)
    both = ~np.isnan(d_ekf) & ~np.isnan(d_aekf)
    assert np.median(d_aekf[both] - d_ekf[both]) < 0.5
    # Rates with their interval: the calibrated A-EKF's upper bound is below the EKF's rate.
    fa_aekf, fa_ekf = _rate(_fa_runs(DISC_M_FF, "aekf", None)), _rate(_fa_runs(DISC_M_FF, "ekf", None))
    assert fa_aekf[2] <= 0.15 and fa_aekf[0] < fa_ekf[0], (fa_aekf, fa_ekf)


def test_defaults_aekf_steadier_and_ekf_with_its_q_too_rigid() -> None:
    s_ekf = np.median([r["pre_std"] for r in paper_runs(DISC_M, "ekf")])
    s_aekf = np.median([r["pre_std"] for r in paper_runs(DISC_M, "aekf")])
    assert s_aekf < 0.5 * s_ekf, (s_aekf, s_ekf)
    d = delays(paper_runs(DISC_M, "ekf", "aekf-q-si"))
    assert np.mean(d <= 5.0) <= 0.1, d


def test_defaults_theta_near_1_before_rises_after_and_returns() -> None:
    rows = paper_runs(DISC_M, "aekf")
    pre = np.array([r["theta_pre_max"] for r in rows])
    peak = np.array([r["theta_post_max"] for r in rows])
    end = np.array([r["theta_end"] for r in rows])
    # Restarting the open-loop prediction every 10 samples (the default) makes pre-fault
    # excursions a little more common: share below 2 is 0.78 on these 50 runs, 0.86 with a
    # fresh prediction every sample (detectors/README.md, "Cost of the prediction innovation").
    assert np.median(pre) < 1.5 and np.mean(pre < 2.0) >= 0.75, pre
    assert np.mean(peak > 10.0) >= 0.9, peak
    assert np.median(end) < 0.25 * np.median(peak) and np.mean(end < 0.5 * peak) >= 0.8, (end, peak)


# --- addsafe-disconnection: the realistic truth ------------------------------------------


def test_realistic_truth_both_filters_still_detect_and_the_aekf_alarms_less() -> None:
    for det in ("ekf", "aekf"):
        rate, lo, _ = _rate(~np.isnan(delays(paper_runs(DISC, det))))
        assert rate >= 0.9 and lo > 0.8, (det, rate, lo)
    fa_aekf, fa_ekf = _rate(_fa_runs(DISC_FF, "aekf", None)), _rate(_fa_runs(DISC_FF, "ekf", None))
    assert fa_aekf[2] <= 0.15 and fa_aekf[0] < fa_ekf[0], (fa_aekf, fa_ekf)


def test_model_mismatch_costs_the_aekf_time_and_consistency() -> None:
    # The same runs (seeds, draws) on the matched and the realistic truth: the A-EKF's model
    # no longer holds the plant, so it detects later and its error leaves the 3-sigma band more.
    matched, realistic = paper_runs(DISC_M, "aekf"), paper_runs(DISC, "aekf")
    assert np.nanmedian(delays(realistic)) > np.nanmedian(delays(matched)) + 0.2
    late_m = np.mean([r["within_3sigma_late"] for r in matched])
    late_r = np.mean([r["within_3sigma_late"] for r in realistic])
    assert late_r < late_m - 0.1, (late_m, late_r)


def test_quiet_rod_is_slower_or_missed() -> None:
    for det, tuning in (("ekf", None), ("aekf", None)):
        moving = delays(paper_runs(DISC, det, tuning)[:20])
        quiet = delays(paper_runs(QUIET, det, tuning, 20))
        rate_m, rate_q = np.mean(~np.isnan(moving)), np.mean(~np.isnan(quiet))
        slower = np.nanmedian(quiet) > np.nanmedian(moving) if rate_q > 0 else True
        assert rate_q < rate_m or slower, (det, rate_m, rate_q)


def test_readme_table_is_current() -> None:
    assert RUNS >= 50
    assert readme_table() == claims_table().strip(), (
        "detectors/README.md's paper-claims table is stale: "
        "run `python tests/integration/paper_runs.py --write`"
    )
