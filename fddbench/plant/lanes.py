"""The truth plant of several trials in lockstep: one trial per SIMD lane.

A campaign is thousands of independent trials of the same equations. The plant's RK4 step is
bound by the latency of its square roots and divisions, so one trial at a time leaves the
processor idle; :func:`simulate_closed_loop_lanes` steps a batch of trials together, their
states held as a structure of arrays (one array per state, one element per trial). The
innermost loop runs over the trials and calls :func:`fddbench.plant.kernels.rk4_step`, whose
body is calls-free and branch-free (the arcsine of :mod:`fddbench.plant.elementary`, end stops
and fault switches as selects), so LLVM vectorises it: 4 trials per AVX2 instruction. Campaigns batch
:data:`fddbench.defaults.LOCKSTEP_LANES` trials.

Each lane computes exactly what :func:`fddbench.plant.kernels.simulate_closed_loop` computes
for its trial alone, in the same order, with operations IEEE 754 rounds the same at any width:
a trial's numbers are the same bit for bit alone or in any batch (tested for every fault kind
and scenario family, mixed lengths and mixed scenarios).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernels import _SIN_LIMIT, _constants_l, rk4_step, sense_and_command
from .params import P_R


@njit(cache=True, error_model="numpy")
def simulate_closed_loop_lanes(
    x0, n_sub, h, x_cmd, noise, quant_step, K, connection, mass, u_offset, u_override, y_bias, jammed, gain,
    ch_const, p, leak_factor, supply, y_hold,
):  # fmt: skip
    """:func:`~fddbench.plant.kernels.simulate_closed_loop` of ``L`` trials at once.

    Every argument gains a leading axis of ``L`` (``x0`` (L, 3), ``h``, ``quant_step`` and
    ``K`` (L,), ``p`` (L, n_params), each series (L, n)) except ``n_sub``, which the batch
    shares. Trials of different lengths are padded to the longest by their caller; a lane's
    first samples do not depend on what follows them. Returns ``(X, y, u, u_valve)`` with the
    same leading axis.
    """
    lanes, n = x_cmd.shape
    X = np.empty((lanes, n, 4))
    y = np.empty((lanes, n))
    u = np.empty((lanes, n))
    ua = np.empty((lanes, n))
    x1 = x0[:, 0].copy()
    x2 = x0[:, 1].copy()
    x3 = x0[:, 2].copy()
    # Per trial and per sample: the inputs the substeps read, one array each (the loop over
    # the trials then loads whole vectors of them).
    x4 = np.empty(lanes)
    uk = np.empty(lanes)
    gk = np.empty(lanes)
    chk = np.empty(lanes)
    jam = np.zeros(lanes, dtype=np.bool_)
    sup = np.empty(lanes)
    c = np.empty((10, lanes))
    hh = 0.5 * h
    h6 = h / 6.0
    stop = np.empty(lanes)
    for j in range(lanes):
        stop[j] = p[j, P_R] * _SIN_LIMIT
    for k in range(n):
        for j in range(lanes):
            x4[j] = connection[j, k]
            X[j, k, 0] = x1[j]
            X[j, k, 1] = x2[j]
            X[j, k, 2] = x3[j]
            X[j, k, 3] = x4[j]
            uk[j] = sense_and_command(k, x1[j], y[j], u[j], ua[j], x_cmd[j], noise[j], quant_step[j], K[j],
                                      u_offset[j], u_override[j], y_bias[j], y_hold[j])  # fmt: skip
            gk[j] = gain[j, k]
            chk[j] = ch_const[j, k]
            jam[j] = jammed[j, k]
            sup[j] = supply[j, k]
            cj = _constants_l(p[j], mass[j, k], leak_factor[j, k])
            for i in range(10):
                c[i, j] = cj[i]
        _substeps(n_sub, lanes, x1, x2, x3, x4, uk, gk, chk, jam, sup, c, h, hh, h6, stop)
    return X, y, u, ua


@njit(cache=True, inline="always", error_model="numpy")
def _substeps(n_sub, lanes, x1, x2, x3, x4, u, gain, ch, jam, supply, c, h, hh, h6, stop):
    """``n_sub`` RK4 steps of every lane, the loop over the lanes innermost (it vectorises)."""
    stall, inv_m, b, v_max, comp_num = c[0], c[1], c[2], c[3], c[4]
    vm2, ap2, leak, inv_r, chd = c[5], c[6], c[7], c[8], c[9]
    for _ in range(n_sub):
        for j in range(lanes):
            cj = (stall[j], inv_m[j], b[j], v_max[j], comp_num[j], vm2[j], ap2[j], leak[j], inv_r[j], chd[j])
            x1[j], x2[j], x3[j] = rk4_step(x1[j], x2[j], x3[j], x4[j], h[j], hh[j], h6[j], stop[j], u[j],
                                           gain[j], ch[j], jam[j], cj, supply[j])  # fmt: skip


@njit(cache=True, inline="always")
def work_constants(W, row, stride, j):
    """The 10 model constants of lane ``j`` (:func:`~fddbench.plant.kernels._constants_l`'s
    tuple) from rows ``row`` to ``row + 9`` of a lockstep kernel's flat work array ``W``."""
    return (
        W[row * stride + j], W[(row + 1) * stride + j], W[(row + 2) * stride + j],
        W[(row + 3) * stride + j], W[(row + 4) * stride + j], W[(row + 5) * stride + j],
        W[(row + 6) * stride + j], W[(row + 7) * stride + j], W[(row + 8) * stride + j],
        W[(row + 9) * stride + j],
    )  # fmt: skip
