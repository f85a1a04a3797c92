"""Compiled (numba) kernel of the scorer: the counts and times behind a run's metrics.

One pass over the samples gives what :func:`fddbench.score.scoring.score_run` needs from the
alarm, the estimate and its variance, instead of ~50 numpy calls per row (each ~10-70 us in a
campaign worker whose caches the plant kernel has just evicted). The definitions are the numpy
functions of :mod:`fddbench.score.metrics`; tests hold the two equal on constructed data. Only
integer counts, comparisons and single subtractions are computed here, so the results are those
of the numpy definitions bit for bit; the means of squares (RMSE, NEES) stay in numpy, whose
pairwise summation a loop would not reproduce.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .layout import FIELDS


@njit(cache=True)
def score_counts(t, alarm, estimate, variance, truth, t_f, merge_gap, tol, post_window, epsilon):
    """Counts and times of one run (see :data:`FIELDS`); ``t_f`` NaN for a fault-free run.

    ``estimate``, ``variance`` and ``truth`` may be empty (the detector gave no estimate, or no
    variance); the fields that need them are then NaN.
    """
    n = t.shape[0]
    out = np.full(len(FIELDS), np.nan)
    faulty = not np.isnan(t_f)
    edge = t_f - tol
    gap = merge_gap - tol
    n_pre = 0
    alarm_pre = 0
    alarm_post = 0
    onsets_pre = 0
    episodes_pre = 0
    detection = np.nan
    prev = False
    last_end = -1
    increasing = 1.0
    for k in range(n):
        if k > 0 and not t[k] > t[k - 1]:
            increasing = 0.0
        before = (not faulty) or t[k] < edge
        a = alarm[k]
        if before:
            n_pre += 1
            if a:
                alarm_pre += 1
        elif a:
            alarm_post += 1
        if a and not prev:  # an onset; a new episode unless within the merge gap of the last
            if before:
                onsets_pre += 1
            if last_end < 0 or t[k] - t[last_end] >= gap:
                if before:
                    episodes_pre += 1
                elif np.isnan(detection):
                    detection = t[k]
        if prev and not a:
            last_end = k - 1
        prev = a
    out[0] = n_pre
    out[1] = detection
    out[2] = episodes_pre
    out[3] = onsets_pre
    out[4] = alarm_pre
    out[5] = alarm_post
    out[11] = increasing
    if estimate.shape[0] == 0:
        return out
    if faulty and n > 0 and abs(estimate[n - 1]) <= epsilon and n - n_pre > 0:
        first = -1
        last_outside = -1
        for k in range(n):
            if t[k] >= edge:
                if first < 0:
                    first = k
                if not abs(estimate[k]) <= epsilon:
                    last_outside = k
        if last_outside >= 0:
            first = last_outside + 1
        out[6] = t[first] - t_f  # the caller takes max(0, .), as the definition does
    if variance.shape[0] == 0:
        return out
    within_pre = 0
    start = -1
    stop = -1
    within_window = 0
    top = t_f + post_window + tol
    for k in range(n):
        v = variance[k] if not variance[k] < 0.0 else 0.0  # np.maximum(v, 0): NaN stays NaN
        inside = abs(estimate[k] - truth[k]) <= 3.0 * np.sqrt(v)
        if (not faulty) or t[k] < edge:
            if inside:
                within_pre += 1
        elif t[k] <= top:
            if start < 0:
                start = k
            stop = k + 1
            if inside:
                within_window += 1
    out[7] = within_pre
    if start >= 0:  # else the window has no sample: NaN
        out[8] = start
        out[9] = stop
    out[10] = within_window
    return out


@njit(cache=True)
def all_within(a, lo, hi):
    """Whether every value of ``a`` is finite and in ``[lo, hi]`` (NaN fails every comparison).

    One pass without a branch per value, which the compiler vectorises: the output checks'
    usual case (:func:`fddbench.detect.outputs.divergence`), where numpy takes two reductions.
    """
    ok = True
    for i in range(a.shape[0]):
        v = a[i]
        ok &= (v >= lo) & (v <= hi) & (abs(v) < np.inf)
    return ok
