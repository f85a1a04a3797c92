"""Compiled (numba) kernel of the scorer: the counts and times behind a run's metrics.

One pass over the samples gives what :func:`fddbench.score.scoring.score_run` needs from the
alarm, the estimate and its variance, instead of ~50 numpy calls per row (each ~10-70 us in a
campaign worker whose caches the plant kernel has just evicted). The definitions are the numpy
functions of :mod:`fddbench.score.metrics`; tests hold the two equal on constructed data. Only
integer counts, comparisons and single subtractions are computed here, so the results are those
of the numpy definitions bit for bit. The means of squares (RMSE, NEES) are summed as numpy
sums a contiguous float64 array (:func:`pairwise_sum`, its pairwise summation written out; a
test holds it to ``np.add.reduce`` on arrays of every size to 300 and beyond a page).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .layout import FIELDS

#: numpy's pairwise summation: blocks of at most this many values are summed in 8 lanes.
_PW_BLOCK = 128


@njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's sum of at most 128 values: fewer than 8 in order from 0.0, else 8 interleaved
    sums combined as a tree, then the rest in order."""
    if n < 8:
        res = 0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - n % 8:
        j = lo + i
        r0 += a[j]
        r1 += a[j + 1]
        r2 += a[j + 2]
        r3 += a[j + 3]
        r4 += a[j + 4]
        r5 += a[j + 5]
        r6 += a[j + 6]
        r7 += a[j + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """``np.add.reduce(a[lo:lo + n])`` of a contiguous float64 array, bit for bit: blocks of at
    most 128 values (:func:`_block_sum`); a longer range split in two at a multiple of 8 below
    its half, the two sums added. The recursion runs on an explicit stack (the compiled copy
    cannot call itself)."""
    if n <= _PW_BLOCK:
        return _block_sum(a, lo, n)
    starts = np.empty(64, np.int64)  # a range of 2^64 values is 57 halvings deep
    sizes = np.empty(64, np.int64)
    left = np.empty(64)  # a range's left half's sum, once known
    has_left = np.zeros(64, np.bool_)
    d = 0
    starts[0], sizes[0] = lo, n
    while True:
        m = sizes[d]
        if m > _PW_BLOCK:  # descend into the left half first
            half = m // 2 - (m // 2) % 8
            starts[d + 1], sizes[d + 1], has_left[d + 1] = starts[d], half, False
            d += 1
            continue
        r = _block_sum(a, starts[d], m)
        while True:  # hand the sum up: a left half waits for its right, a right completes
            d -= 1
            if d < 0:
                return r
            if not has_left[d]:
                half = sizes[d] // 2 - (sizes[d] // 2) % 8
                left[d], has_left[d] = r, True
                starts[d + 1], sizes[d + 1], has_left[d + 1] = starts[d] + half, sizes[d] - half, False
                d += 1
                break
            r = left[d] + r


@njit(cache=True)
def _squared_error_sums(estimate, truth, variance, n_pre, start, stop, out):
    """The sums of the squared estimation errors before and from ``n_pre``, and of the NEES
    ``(x4_hat - x4)^2 / max(P44, 1e-300)`` on ``[start, stop)``, as numpy sums them."""
    n = estimate.shape[0]
    sq = np.empty(n)
    for k in range(n):
        d = estimate[k] - truth[k]
        sq[k] = d * d
    out[12] = pairwise_sum(sq, 0, n_pre)
    out[13] = pairwise_sum(sq, n_pre, n - n_pre)
    if start < 0 or variance.shape[0] == 0:
        return
    m = stop - start
    nees = np.empty(m)
    for k in range(m):
        v = variance[start + k]
        nees[k] = sq[start + k] / (v if (v > 1e-300 or v != v) else 1e-300)  # np.maximum(v, 1e-300)
    out[14] = pairwise_sum(nees, 0, m)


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
        if increasing == 1.0:  # else the caller scores the row from the definitions
            _squared_error_sums(estimate, truth, variance, n_pre, -1, -1, out)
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
    if increasing == 1.0:
        _squared_error_sums(estimate, truth, variance, n_pre, start, stop, out)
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
