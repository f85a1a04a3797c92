"""The realistic truth of several trials in lockstep: one trial per SIMD lane.

:func:`simulate_realistic_lanes` is :func:`fddbench.plant.realistic.simulate_realistic` of a
batch, as :mod:`fddbench.plant.lanes` is the matched truth's. Its step,
:func:`~fddbench.plant.realistic.rk4_step_realistic`, is branch-free (every effect's terms
computed and kept or dropped by selects; the Stribeck friction's exponential from
:mod:`fddbench.plant.elementary`), and the loop over the trials is innermost. The eight states,
the constants and the sample's inputs of every trial live in one flat work array with a
constant row stride (:data:`~fddbench.defaults.LOCKSTEP_LANES`): with eight states written
per step, separate arrays would need more overlap checks than LLVM makes, and it would not
vectorise the loop. A trial's numbers are the same bit for bit alone or in any batch.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..defaults import LOCKSTEP_LANES
from .kernels import _SIN_LIMIT, _constants_l
from .lanes import work_constants
from .params import P_R
from .realistic import _sample_r, rk4_step_realistic, truth_constants

_W = LOCKSTEP_LANES
# Rows of the work array: the eight states, the model's constants (10), the truth's (19), and
# the sample's inputs and step sizes.
_S, _C, _R = 0, 8, 18
_X4, _U, _GAIN, _CH, _JAM, _SUP, _H, _HH, _H6, _STOP, _ROWS = 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47


@njit(cache=True, error_model="numpy")
def simulate_realistic_lanes(
    x0, n_sub, h, x_cmd, noise, quant_step, K, connection, mass, u_offset, u_override, y_bias, jammed, gain,
    ch_const, p, leak_factor, supply, y_hold, tv,
):  # fmt: skip
    """:func:`~fddbench.plant.realistic.simulate_realistic` of ``L`` trials at once
    (``L <= LOCKSTEP_LANES``).

    Every argument gains a leading axis of ``L`` (``x0`` (L, 8), ``h``, ``quant_step`` and
    ``K`` (L,), ``p`` and ``tv`` (L, n_params), each series (L, n)) except ``n_sub``, which the
    batch shares; shorter trials are padded by their caller. Returns ``(X, y, u, u_valve, H)``
    with the same leading axis.
    """
    lanes, n = x_cmd.shape
    X = np.empty((lanes, n, 4))
    H = np.empty((lanes, n, 5))
    y = np.empty((lanes, n))
    u = np.empty((lanes, n))
    ua = np.empty((lanes, n))
    W = np.zeros(_ROWS * _W)
    for j in range(lanes):
        for i in range(8):
            W[(_S + i) * _W + j] = x0[j, i]
        r = _as_floats(truth_constants(tv[j]))
        for i in range(19):
            W[(_R + i) * _W + j] = r[i]
        W[_H * _W + j] = h[j]
        W[_HH * _W + j] = 0.5 * h[j]
        W[_H6 * _W + j] = h[j] / 6.0
        W[_STOP * _W + j] = p[j, P_R] * _SIN_LIMIT
    for k in range(n):
        for j in range(lanes):
            x4 = connection[j, k]
            W[_X4 * _W + j] = x4
            W[_U * _W + j] = _sample_r(k, _state(W, j), x4, X[j], H[j], y[j], u[j], ua[j], x_cmd[j], noise[j],
                                       quant_step[j], K[j], u_offset[j], u_override[j], y_bias[j], y_hold[j],
                                       _truth(W, j))  # fmt: skip
            W[_GAIN * _W + j] = gain[j, k]
            W[_CH * _W + j] = ch_const[j, k]
            W[_JAM * _W + j] = 1.0 if jammed[j, k] else 0.0
            W[_SUP * _W + j] = supply[j, k]
            c = _constants_l(p[j], mass[j, k], leak_factor[j, k])
            for i in range(10):
                W[(_C + i) * _W + j] = c[i]
        _substeps(n_sub, lanes, W)
    return X, y, u, ua, H


@njit(cache=True, inline="always", error_model="numpy")
def _substeps(n_sub, lanes, W):
    """``n_sub`` RK4 steps of every lane, the loop over the lanes innermost (it vectorises)."""
    for _ in range(n_sub):
        for j in range(lanes):
            c = work_constants(W, _C, _W, j)
            s = rk4_step_realistic(
                _state(W, j), W[_X4 * _W + j], W[_H * _W + j], W[_HH * _W + j], W[_H6 * _W + j],
                W[_STOP * _W + j], W[_U * _W + j], W[_GAIN * _W + j], W[_CH * _W + j],
                W[_JAM * _W + j] != 0.0, c, W[_SUP * _W + j], _truth(W, j),
            )  # fmt: skip
            W[_S * _W + j] = s[0]
            W[(_S + 1) * _W + j] = s[1]
            W[(_S + 2) * _W + j] = s[2]
            W[(_S + 3) * _W + j] = s[3]
            W[(_S + 4) * _W + j] = s[4]
            W[(_S + 5) * _W + j] = s[5]
            W[(_S + 6) * _W + j] = s[6]
            W[(_S + 7) * _W + j] = s[7]


@njit(cache=True, inline="always")
def _state(W, j):
    # Lane j's eight states.
    return (
        W[_S * _W + j], W[(_S + 1) * _W + j], W[(_S + 2) * _W + j], W[(_S + 3) * _W + j],
        W[(_S + 4) * _W + j], W[(_S + 5) * _W + j], W[(_S + 6) * _W + j], W[(_S + 7) * _W + j],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _truth(W, j):
    # Lane j's truth constants (truth_constants' tuple, its three switches back to booleans).
    return (
        W[_R * _W + j], W[(_R + 1) * _W + j], W[(_R + 2) * _W + j] != 0.0, W[(_R + 3) * _W + j],
        W[(_R + 4) * _W + j], W[(_R + 5) * _W + j], W[(_R + 6) * _W + j], W[(_R + 7) * _W + j],
        W[(_R + 8) * _W + j], W[(_R + 9) * _W + j], W[(_R + 10) * _W + j],
        W[(_R + 11) * _W + j] != 0.0, W[(_R + 12) * _W + j], W[(_R + 13) * _W + j],
        W[(_R + 14) * _W + j], W[(_R + 15) * _W + j] != 0.0, W[(_R + 16) * _W + j],
        W[(_R + 17) * _W + j], W[(_R + 18) * _W + j],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _as_floats(r):
    # The truth's constants with its three switches (spool, attachment, sensor lag) as 0 / 1.
    return (
        r[0], r[1], 1.0 if r[2] else 0.0, r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10],
        1.0 if r[11] else 0.0, r[12], r[13], r[14], 1.0 if r[15] else 0.0, r[16], r[17], r[18],
    )  # fmt: skip
