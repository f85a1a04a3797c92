"""Compiled (numba) kernels of the flight environment: first-order recursions (turbulence, lags),
the multisine command, and the seeds of a run's random streams."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def first_order_rows(a, b, x, y0, delay):
    """``y_k = a y_(k-1) + b x_(k - delay)`` for k >= 1, from ``y_0 = y0``, for each row ``i`` of
    ``x`` with ``a[i]``, ``b[i]`` and ``y0[i]`` (a Python loop: ~1 ms a row); a batch's runs in
    one call, each row the same whatever the batch.

    The rows advance together, sample by sample: each row's recursion is a chain of dependent
    multiply-adds, and the rows' chains overlap in the processor instead of waiting one for
    another (the same operations per row).
    """
    rows, n = x.shape
    y = np.empty((rows, n))
    for i in range(rows):
        y[i, 0] = y0[i]
    for k in range(1, n):
        for i in range(rows):
            y[i, k] = a[i] * y[i, k - 1] + b[i] * x[i, k - delay]
    return y


@njit(cache=True)
def multisine_rows(offset, fade, sine_weights, cosine_weights, sines, cosines):
    """``offset + fade (sum_j s_ij sin_j + c_ij cos_j)`` of each run ``i``: the multisine
    command (:meth:`fddbench.sim.profiles.Multisine.generate_rows`), its sum taken term by term
    from 0 in the order of the frequencies, as numpy's accumulation of whole rows does."""
    rows, m = sine_weights.shape
    n = fade.shape[0]
    x = np.empty((rows, n))
    for i in range(rows):
        for k in range(n):
            acc = 0.0
            for j in range(m):
                acc = acc + sine_weights[i, j] * sines[j, k]
                acc = acc + cosine_weights[i, j] * cosines[j, k]
            x[i, k] = offset + fade[k] * acc
    return x


# numpy's SeedSequence (NEP 19: its algorithm is kept stable across numpy releases), in 64-bit
# integer arithmetic masked to the 32-bit words it works in.
_MASK = 0xFFFFFFFF
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_POOL = 4


@njit(cache=True)
def spawned_seed_words(entropy, out):
    """The PCG64 seeds of the first ``out.shape[0]`` children of a seed sequence, in place.

    ``entropy`` is the parent's assembled entropy as 32-bit words (its entropy padded to the
    pool size, then its spawn key); child ``i`` appends the word ``i``. Row ``i`` of ``out``
    receives what ``child.generate_state(4, np.uint64)`` returns, as int64 bit patterns.
    Returns the number of children.
    """
    n_ent = entropy.shape[0] + 1
    for child in range(out.shape[0]):
        words = np.empty(n_ent, np.int64)
        words[: n_ent - 1] = entropy
        words[n_ent - 1] = child
        h = np.int64(_INIT_A)
        mixer = np.zeros(_POOL, np.int64)
        for i in range(_POOL):
            v = words[i] if i < n_ent else 0
            v = (v ^ h) & _MASK
            h = (h * _MULT_A) & _MASK
            v = (v * h) & _MASK
            mixer[i] = v ^ (v >> 16)
        for src in range(_POOL + max(0, n_ent - _POOL)):
            for dst in range(_POOL):
                if src < _POOL and src == dst:
                    continue
                v = mixer[src] if src < _POOL else words[src]
                v = (v ^ h) & _MASK
                h = (h * _MULT_A) & _MASK
                v = (v * h) & _MASK
                v ^= v >> 16
                r = (_MIX_L * mixer[dst] - _MIX_R * v) & _MASK
                mixer[dst] = r ^ (r >> 16)
        h = np.int64(_INIT_B)
        for j in range(8):
            v = (mixer[j % _POOL] ^ h) & _MASK
            h = (h * _MULT_B) & _MASK
            v = (v * h) & _MASK
            v ^= v >> 16
            if j % 2 == 0:
                out[child, j // 2] = v
            else:
                out[child, j // 2] |= v << 32
    return out.shape[0]
