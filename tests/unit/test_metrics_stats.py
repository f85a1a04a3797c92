"""Metric definitions (with property tests) and interval statistics."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fddbench.score import metrics as m
from fddbench.score.stats import (
    bootstrap_interval,
    clopper_pearson_interval,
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
    k = int(np.searchsorted(T, t_f - 1e-9))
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


def test_zero_in_n_is_an_upper_bound_near_3_over_n() -> None:
    for n in (20, 50, 200):
        lo, hi = clopper_pearson_interval(0, n)
        assert lo == 0.0 and 2.5 / n < hi < 3.8 / n
        lo, hi = wilson_interval(0, n)
        assert lo == 0.0 and 2.5 / n < hi < 4.0 / n


def test_intervals_against_known_values() -> None:
    lo, hi = clopper_pearson_interval(5, 20)  # R: binom.test(5, 20)$conf.int
    assert np.isclose(lo, 0.08657147, atol=1e-6) and np.isclose(hi, 0.49104587, atol=1e-6)
    lo, hi = wilson_interval(5, 20)
    assert np.isclose(lo, 0.111862, atol=2e-6) and np.isclose(hi, 0.468701, atol=2e-6)
    lo, hi = poisson_rate_interval(0, 2.0)
    assert lo == 0.0 and np.isclose(hi, 3.688879 / 2, atol=1e-5)


def test_bootstrap_is_seeded_and_brackets_the_statistic() -> None:
    v = np.random.default_rng(1).exponential(1.0, 60)
    a, b = bootstrap_interval(v, np.median), bootstrap_interval(v, np.median)
    assert a == b and a[0] < np.median(v) < a[1]
