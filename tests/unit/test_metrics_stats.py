"""Metric definitions (with property tests) and interval statistics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fddbench.score import metrics as m
from fddbench.score.stats import (
    bootstrap_interval,
    bootstrap_intervals,
    clustered_rate_interval,
    poisson_rate_interval,
    wilson_interval,
)

T = np.arange(200) * 0.1  # 20 s at 10 Hz


alarms = st.lists(st.booleans(), min_size=200, max_size=200).map(np.array)
fault_times = st.one_of(st.none(), st.floats(min_value=0.0, max_value=19.9))


@given(alarms, fault_times)
@settings(max_examples=200, deadline=None)
def test_delay_non_negative_and_none_when_fault_free(alarm, t_f) -> None:
    d = m.detection_delay(T, alarm, t_f)
    if t_f is None:
        assert d is None and m.detection_time(T, alarm, t_f) is None
    elif d is not None:
        assert d >= 0.0
        assert m.detection_time(T, alarm, t_f) >= t_f - 1e-9


@given(alarms, st.floats(min_value=0.0, max_value=19.9), st.integers(min_value=1, max_value=50))
@settings(max_examples=200, deadline=None)
def test_shifting_alarms_later_never_shortens_the_delay(alarm, t_f, shift) -> None:
    # Delay the post-fault alarms by `shift` samples; the pre-fault part is left as it was.
    # An alarm within the merge gap before t_f would join post-fault onsets to a pre-fault
    # (false-alarm) episode, which shifting can split: that case has its own test below.
    k = int(np.searchsorted(T, t_f - 1e-9))
    alarm = alarm.copy()
    alarm[(T >= t_f - m.DEFAULT_MERGE_GAP_S - 1e-9) & (T < t_f - 1e-9)] = False
    post = alarm[k:]
    later = alarm.copy()
    later[k:] = np.concatenate([np.zeros(min(shift, len(post)), bool), post[: max(0, len(post) - shift)]])
    d0, d1 = m.detection_delay(T, alarm, t_f), m.detection_delay(T, later, t_f)
    if d0 is None:
        assert d1 is None
    elif d1 is not None:
        assert d1 >= d0 - 1e-12


@given(alarms, fault_times)
@settings(max_examples=200, deadline=None)
def test_false_alarms_count_onsets_before_the_fault(alarm, t_f) -> None:
    fa = m.false_alarms(T, alarm, t_f)
    onsets = m.alarm_onsets(alarm)
    limit = np.inf if t_f is None else t_f - 1e-9
    assert fa == int(np.sum(T[onsets] < limit))
    assert 0.0 <= m.false_alarm_fraction(T, alarm, t_f) <= 1.0
    if not alarm.any():
        assert fa == 0


@given(alarms, fault_times, st.sampled_from([0.0, 0.3, 1.0]))
@settings(max_examples=200, deadline=None)
def test_the_row_columns_are_the_metric_functions(alarm, t_f, gap) -> None:
    # detection_metrics finds the episodes once per row; its columns must be the definitions.
    row = m.detection_metrics(T, alarm, t_f, gap)
    assert row["detection_time_s"] == m.detection_time(T, alarm, t_f, gap)
    assert row["detection_delay_s"] == m.detection_delay(T, alarm, t_f, gap)
    assert row["detected"] == (None if t_f is None else m.detection_delay(T, alarm, t_f, gap) is not None)
    assert row["false_alarm_episodes"] == m.false_alarm_episodes(T, alarm, t_f, gap)
    assert row["alarm_onsets_pre_fault"] == m.false_alarms(T, alarm, t_f)
    starts = T[m.alarm_episodes(T, alarm, gap)[:, 0]]
    limit = np.inf if t_f is None else t_f - 1e-9
    assert row["false_alarm_episodes"] == int(np.sum(starts < limit))


def test_metric_examples() -> None:
    alarm = np.zeros(200, bool)
    alarm[[5, 6, 7, 40, 120, 121]] = True
    assert m.alarm_onsets(alarm).tolist() == [5, 40, 120]
    assert m.false_alarms(T, alarm, 10.0) == 2
    assert m.detection_time(T, alarm, 10.0) == T[120]
    assert np.isclose(m.detection_delay(T, alarm, 10.0), 2.0)
    assert m.true_detection_fraction(T, alarm, 10.0) == 2 / 100
    est = np.where(T >= 12.0, 0.01, 1.0)
    assert np.isclose(m.convergence_time(T, est, 10.0), 2.0)
    assert m.convergence_time(T, np.ones(200), 10.0) is None
    pre, post = m.estimate_rmse(T, est, np.where(T >= 10.0, 0.0, 1.0), 10.0)
    assert pre == 0.0 and np.isclose(post, np.sqrt((20 + 80 * 0.01**2) / 100))


def test_episodes_merge_onsets_closer_than_the_gap() -> None:
    alarm = np.zeros(200, bool)
    alarm[[5, 6, 9, 20, 21, 40]] = True  # gaps after the last alarm sample: 0.3 s, 1.1 s, 1.9 s
    assert m.alarm_episodes(T, alarm, 1.0).tolist() == [[5, 9], [20, 21], [40, 40]]
    assert m.alarm_episodes(T, alarm, 0.0).tolist() == [[5, 6], [9, 9], [20, 21], [40, 40]]
    assert m.alarm_episodes(T, alarm, 2.0).tolist() == [[5, 40]]
    assert m.false_alarm_episodes(T, alarm, None, 1.0) == 3
    assert m.false_alarms(T, alarm, None) == 4  # raw onsets are kept as their own column
    row = m.detection_metrics(T, alarm, None, 1.0)
    assert row["false_alarm_episodes"] == 3 and row["alarm_onsets_pre_fault"] == 4
    assert row["detected"] is None
    assert m.alarm_episodes(T, np.zeros(200, bool)).shape == (0, 2)
    assert m.alarm_episodes(T, np.ones(200, bool)).tolist() == [[0, 199]]


def test_an_episode_that_starts_before_the_fault_is_not_a_detection() -> None:
    alarm = np.zeros(200, bool)
    alarm[95:110] = True  # 9.5 s to 10.9 s: on at t_f = 10 s, but started before it
    row = m.detection_metrics(T, alarm, 10.0)
    assert row["detected"] is False and row["detection_delay_s"] is None
    assert row["false_alarm_episodes"] == 1
    alarm[130:140] = True  # 2 s after the first episode ended: a new episode, the detection
    row = m.detection_metrics(T, alarm, 10.0)
    assert row["detected"] is True and np.isclose(row["detection_delay_s"], 3.0)
    alarm[112:114] = True  # 0.2 s after the pre-fault episode: merged into it, no detection there
    assert np.isclose(m.detection_delay(T, alarm, 10.0), 3.0)
    assert np.isclose(m.detection_delay(T, alarm, 10.0, merge_gap_s=0.0), 1.2)
    # Starting exactly at t_f is a detection with zero delay.
    exact = np.zeros(200, bool)
    exact[100:105] = True
    assert m.detection_delay(T, exact, 10.0) == 0.0


def test_consistency_before_and_after_the_fault() -> None:
    truth = np.where(T >= 10.0, 0.0, 1.0)
    est = np.where(T >= 10.0, 0.5, 1.0)  # wrong by 0.5 after the fault until 11 s, then right
    est[T >= 11.0] = 0.0
    var = np.full(200, 0.01)  # 3 sigma = 0.3
    c = m.consistency(T, est, var, truth, 10.0, post_window_s=2.0)
    assert c["within_3sigma_pre_fault"] == 1.0
    assert np.isclose(c["within_3sigma_post_fault"], 11 / 21)  # samples 10.0 .. 12.0 s, 10 outside
    assert np.isclose(c["nees_x4_post_fault"], 10 * 0.25 / 0.01 / 21)
    free = m.consistency(T, est, var, truth, None)
    assert free["within_3sigma_post_fault"] is None and free["nees_x4_post_fault"] is None


@pytest.mark.parametrize(
    ("name", "draw", "mean_per_run"),
    [
        # 8 % of runs alarm, with 1 + Poisson(1.5) episodes each (like a sensitive EKF).
        ("zero-inflated", lambda rng, n: np.where(rng.random(n) < 0.08, 1 + rng.poisson(1.5, n), 0), 0.2),
        # Negative binomial, strongly overdispersed (shape 0.05) and mildly (0.3).
        ("nb-0.05", lambda rng, n: rng.poisson(rng.gamma(0.05, 2.2 / 0.05, n)), 2.2),
        ("nb-0.3", lambda rng, n: rng.poisson(rng.gamma(0.3, 0.5 / 0.3, n)), 0.5),
    ],
)
def test_clustered_rate_interval_covers_overdispersed_counts(name, draw, mean_per_run) -> None:
    rng = np.random.default_rng(11)
    runs, hours = 100, 20.0 / 3600.0
    true_rate = mean_per_run / hours
    covered_cluster = covered_poisson = 0
    trials = 200
    for i in range(trials):
        counts = draw(rng, runs)
        exposure = np.full(runs, hours)
        lo, hi = clustered_rate_interval(counts, exposure, seed=i)
        covered_cluster += lo <= true_rate <= hi
        plo, phi = poisson_rate_interval(int(counts.sum()), exposure.sum())
        covered_poisson += plo <= true_rate <= phi
    assert covered_cluster / trials >= 0.90, name
    assert covered_poisson / trials < 0.85, name  # the independence interval is too narrow here


def test_clustered_rate_interval_zero_events_is_an_upper_bound() -> None:
    lo, hi = clustered_rate_interval(np.zeros(100), np.full(100, 20 / 3600))
    assert lo == 0.0 and np.isclose(hi, 3.688879 / (100 * 20 / 3600), rtol=1e-5)


def _scipy_ratio_bootstrap(c, e, n_boot, level, batch, seed, bca) -> tuple[float, float]:
    import warnings

    from scipy import stats

    from fddbench.score.ratio_bootstrap import ratio_of_sums

    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's warning of a degenerate (NaN) interval
        res = stats.bootstrap((c, e), ratio_of_sums, paired=True, vectorized=True, n_resamples=n_boot,
                              confidence_level=level, method="BCa" if bca else "percentile", batch=batch,
                              rng=np.random.default_rng(seed))  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def test_the_cluster_bootstrap_is_scipy_s_paired_bootstrap_bit_for_bit() -> None:
    from fddbench.score.ratio_bootstrap import ratio_interval

    rng = np.random.default_rng(5)
    for t in range(120):
        n = int(rng.integers(2, 900))
        counts = rng.poisson(rng.uniform(0.01, 2.0), n).astype(float)
        exposures = rng.uniform(1e-3, 1e-2, n) * (rng.integers(1, 4, n) if t % 2 else 1)
        if t % 10 == 0:
            counts[:] = 1.0  # every resample equal: no interval (NaN) either way
            exposures[:] = 0.005
        n_boot, level = int(rng.choice([2000, 999, 50])), float(rng.choice([0.95, 0.9, 0.99]))
        batch, bca = int(rng.choice([5_000_000 // n, 7, 1000])), bool(t % 3)
        with np.errstate(all="ignore"):
            ours = ratio_interval(counts, exposures, n_boot, level, batch, t, bca)
        theirs = _scipy_ratio_bootstrap(counts, exposures, n_boot, level, batch, t, bca)
        assert np.array_equal(ours, theirs, equal_nan=True), (t, n, bca, ours, theirs)


def test_wilson_is_scipy_s_bit_for_bit() -> None:
    from scipy import stats

    for n in [*range(1, 40), 400, 4001, 297_071]:
        for k in range(n + 1) if n < 40 else (0, 1, 7, n // 3, n - 1, n):
            for level in (0.95, 0.9):
                ci = stats.binomtest(k, n).proportion_ci(confidence_level=level, method="wilson")
                assert wilson_interval(k, n, level) == (float(ci.low), float(ci.high)), (k, n, level)
    assert all(np.isnan(wilson_interval(0, 0)))


def test_zero_in_n_is_an_upper_bound_near_3_over_n() -> None:
    for n in (20, 50, 200):
        lo, hi = wilson_interval(0, n)
        assert lo == 0.0 and 2.5 / n < hi < 4.0 / n


def test_intervals_against_known_values() -> None:
    lo, hi = wilson_interval(5, 20)
    assert np.isclose(lo, 0.111862, atol=2e-6) and np.isclose(hi, 0.468701, atol=2e-6)
    lo, hi = poisson_rate_interval(0, 2.0)
    assert lo == 0.0 and np.isclose(hi, 3.688879 / 2, atol=1e-5)


def test_bootstrap_is_seeded_and_brackets_the_statistic() -> None:
    v = np.random.default_rng(1).exponential(1.0, 60)
    a, b = bootstrap_interval(v, np.median), bootstrap_interval(v, np.median)
    assert a == b and a[0] < np.median(v) < a[1]


def test_vectorised_bootstrap_equals_the_one_resample_at_a_time_path() -> None:
    from fddbench.score.stats import p95

    v = np.random.default_rng(2).exponential(1.0, 40)
    for fn in (np.median, np.mean, p95):
        slow = bootstrap_interval(v, lambda x, fn=fn: float(fn(x)))  # not in the vectorised list
        assert bootstrap_interval(v, fn) == slow


@pytest.mark.parametrize("n", [2, 3, 40, 401])
def test_joint_bootstrap_gives_each_statistics_own_interval_bit_for_bit(n: int) -> None:
    from scipy import stats

    from fddbench.score.stats import _batch, p95

    v = np.random.default_rng(n).gamma(2.0, 0.5, n)
    fns = [np.median, np.mean, p95]
    joint = bootstrap_intervals(v, fns)
    for fn, got in zip(fns, joint, strict=True):
        alone = stats.bootstrap(
            (v,), fn, n_resamples=2000, method="percentile", vectorized=True, batch=_batch(n),
            rng=np.random.default_rng(0),
        ).confidence_interval  # fmt: skip
        assert got == (float(alone.low), float(alone.high)) == bootstrap_interval(v, fn)
    # A statistic without ``axis`` in the set: every one is then evaluated resample by resample.
    mixed = bootstrap_intervals(v, [np.median, lambda x: float(np.max(x))])
    assert mixed[0] == joint[0]
    assert mixed[1] == bootstrap_interval(v, lambda x: float(np.max(x)))


def test_joint_bootstrap_of_too_few_or_equal_values() -> None:
    from fddbench.score.stats import p95

    few = bootstrap_intervals(np.array([1.0, np.nan]), [np.median, np.mean])
    assert len(few) == 2 and np.isnan(few).all()
    assert bootstrap_intervals(np.full(5, 2.5), [np.median, p95]) == [(2.5, 2.5), (2.5, 2.5)]


@pytest.mark.parametrize("m", [*range(1, 40), 99, 400, 1001])
def test_order_statistics_of_sorted_resamples_are_numpys_bit_for_bit(m: int) -> None:
    from fddbench.score.stats import median_of_sorted, quantile_of_sorted

    rng = np.random.default_rng(m)
    x = rng.gamma(2.0, 0.5, (7, m))
    x[:, : m // 3] = np.round(x[:, : m // 3], 1)  # ties, as resamples have
    s = np.sort(x, axis=-1)
    assert np.array_equal(median_of_sorted(s), np.median(x, axis=-1))
    assert np.array_equal(median_of_sorted(s.T, axis=0), np.median(x, axis=-1))
    for q in (0.0, 0.05, 0.25, 0.5, 0.7, 0.95, 0.999, 1.0):
        assert np.array_equal(quantile_of_sorted(s, q), np.quantile(x, q, axis=-1)), q
