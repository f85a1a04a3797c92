"""The EKF / A-EKF of several trials in lockstep: one trial per SIMD lane.

:func:`run_filter_lanes` filters a batch of trials sample by sample. Nine tenths of a filter's
arithmetic are its prediction substeps (:func:`.kernels._substep`: the Jacobian, a Taylor-4
transition matrix, an RK4 step), which are branch-free; they run in a loop over the trials
that LLVM vectorises, 4 trials per AVX2 instruction. What happens once per sample (the
covariance, the update, the bounds, the A-EKF's statistic and theta) runs per trial, as
scalar code.

The substeps' data lives in one flat work array with a constant row stride
(:data:`~fddbench.defaults.LOCKSTEP_LANES`): with a single array and constant distances
between its rows, LLVM can prove the rows do not overlap, which it cannot for separate arrays
(it then gives up: "too many memory checks"). :func:`run_filter`, the filter of one trial, is
the same kernel with one lane: a trial's outputs are the same bit for bit alone or in any
batch (every operation is IEEE 754's, rounded the same at any vector width).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..defaults import LOCKSTEP_LANES
from ..plant.kernels import _constants_l
from ..plant.lanes import work_constants
from .bounds import X3_MAX
from .kernels import (
    _bound_covariance,
    _bounds,
    _project,
    _rk4,
    _smoothstep,
    _substep,
    _theta_rate,
    propagate_covariance,
)

#: Row stride of the work array: the most trials one call takes.
_W = LOCKSTEP_LANES
# Rows of the work array: the state (4), rows 0-2 of Phi (12), the model's constants (10), the
# substep, the sample's inputs; the A-EKF's open-loop prediction (4), its substep and bounds.
_X, _PHI, _C, _H, _U, _GAIN, _CH = 0, 4, 16, 26, 27, 28, 29
_Z, _HP, _X1MAX, _X2MAX, _ROWS = 30, 34, 35, 36, 37


@njit(cache=True, error_model="numpy")
def run_filter(
    y, u, gain, ch, p, mass, Ts, n_sub, q, R, x0, P0, adaptive, window_n, rise_s, theta1, lam, gamma0,
    gamma1, innovation_kind, baseline_n, fault_only, pred_sub, pred_restart=1,
):  # fmt: skip
    """EKF / A-EKF over a whole trial. Returns ``(X, Pdiag, innovation, S, theta, I, I_compared)``.

    :func:`run_filter_lanes` with one lane; :func:`.reference.filter_reference` is the
    definition in readable numpy.
    """
    out = run_filter_lanes(
        y.reshape(1, -1), u.reshape(1, -1), gain.reshape(1, -1), ch.reshape(1, -1), p.reshape(1, -1),
        np.array([mass]), np.array([Ts]), n_sub, q.reshape(1, -1), np.array([R]), x0.reshape(1, -1),
        P0.reshape(1, 4, 4), adaptive, window_n, rise_s, theta1, lam, gamma0, gamma1, innovation_kind,
        baseline_n, fault_only, pred_sub, pred_restart,
    )  # fmt: skip
    X, Pd, innov, S, theta, I_raw, I_cmp = out
    return X[0], Pd[0], innov[0], S[0], theta[0], I_raw[0], I_cmp[0]


@njit(cache=True, error_model="numpy")
def run_filter_lanes(
    y, u, gain, ch, p, mass, Ts, n_sub, q, R, x0, P0, adaptive, window_n, rise_s, theta1, lam, gamma0,
    gamma1, innovation_kind, baseline_n, fault_only, pred_sub, pred_restart,
):  # fmt: skip
    """:func:`run_filter` of ``L`` trials (at most :data:`~fddbench.defaults.LOCKSTEP_LANES`).

    The series (``y``, ``u``, ``gain``, ``ch``) are (L, n), trials of different lengths padded
    to the longest by their caller (a sample's outputs depend on none after it); ``p`` is
    (L, n_params), ``q`` and ``x0`` (L, 4), ``P0`` (L, 4, 4), ``mass``, ``Ts`` and ``R`` (L,).
    The tuning's settings (``n_sub``, the A-EKF's) are the batch's. Every output gains a
    leading axis of L.
    """
    lanes, n = y.shape
    X = np.zeros((lanes, n, 4))
    Pd = np.zeros((lanes, n, 4))
    innov = np.zeros((lanes, n))
    S_out = np.zeros((lanes, n))
    theta_out = np.ones((lanes, n))
    I_out = np.zeros((lanes, n))
    I_cmp = np.zeros((lanes, n))
    d2 = np.zeros((lanes, n))  # squared open-loop prediction residuals (times Ts), by sample
    x = x0.copy()
    P = P0.copy()
    Phi = np.zeros((4, 4))
    T = np.zeros((4, 4))
    Ps = np.zeros((4, 4))
    K = np.zeros(4)
    W = np.zeros(_ROWS * _W)
    bounds = np.zeros((lanes, 2))
    # Per trial, carried from sample to sample: theta, and the window's and the baseline's
    # sums (the open-loop prediction's state stays in the work array).
    theta = np.ones(lanes)
    carry = np.zeros((lanes, 2))
    for j in range(lanes):
        c = _constants_l(p[j], mass[j], 1.0)
        for i in range(10):
            W[(_C + i) * _W + j] = c[i]
        W[_H * _W + j] = Ts[j] / n_sub
        W[_HP * _W + j] = Ts[j] / pred_sub
        bounds[j, 0], bounds[j, 1] = _bounds(p[j])
        W[_X1MAX * _W + j], W[_X2MAX * _W + j] = bounds[j, 0], bounds[j, 1]
    for k in range(n):
        if k > 0:
            for j in range(lanes):
                for i in range(4):
                    W[(_X + i) * _W + j] = x[j, i]
                for e in range(12):
                    W[(_PHI + e) * _W + j] = 1.0 if e == 0 or e == 5 or e == 10 else 0.0
                W[_U * _W + j] = u[j, k - 1]
                W[_GAIN * _W + j] = gain[j, k - 1]
                W[_CH * _W + j] = ch[j, k - 1]
            _substeps(n_sub, lanes, W)
            for j in range(lanes):
                for i in range(3):
                    x[j, i] = W[(_X + i) * _W + j]
                    for m in range(4):
                        Phi[i, m] = W[(_PHI + 4 * i + m) * _W + j]
                for m in range(4):
                    Phi[3, m] = 1.0 if m == 3 else 0.0
                _process_noise(P[j], Phi, T, q[j], Ts[j], theta[j], fault_only, bounds[j])
        for j in range(lanes):
            _update(k, y[j, k], R[j], x[j], P[j], K, T, Ps, bounds[j], X[j], Pd[j], innov[j], S_out[j])
        if adaptive:
            if innovation_kind == 1 and k >= window_n:
                _predict_open_loop(k, lanes, window_n, pred_sub, pred_restart, y, u, gain, ch, Ts, X, d2, W)
            for j in range(lanes):
                theta[j] = _adapt(
                    k, Ts[j], innov[j], I_out[j], I_cmp[j], d2[j], carry[j], theta[j], window_n, rise_s,
                    theta1, lam, gamma0, gamma1, innovation_kind, baseline_n,
                )  # fmt: skip
        for j in range(lanes):
            theta_out[j, k] = theta[j]
    return X, Pd, innov, S_out, theta_out, I_out, I_cmp


@njit(cache=True, inline="always", error_model="numpy")
def _predict_open_loop(k, lanes, window_n, pred_sub, pred_restart, y, u, gain, ch, Ts, X, d2, W):
    """The A-EKF's open-loop prediction up to sample ``k``: ``d2`` of the samples it reaches.

    Every ``pred_restart`` samples it restarts from the estimate one window back; in between
    it runs on by one sample. The RK4 steps of all lanes run in a loop over the lanes.
    """
    if (k - window_n) % pred_restart == 0:
        for j in range(lanes):
            for i in range(4):
                W[(_Z + i) * _W + j] = X[j, k - window_n, i]
        first = k - window_n
    else:
        first = k - 1  # extend the running prediction by one sample
    for m in range(first, k):
        for j in range(lanes):
            W[_U * _W + j] = u[j, m]
            W[_GAIN * _W + j] = gain[j, m]
            W[_CH * _W + j] = ch[j, m]
        for _ in range(pred_sub):
            for j in range(lanes):
                c = work_constants(W, _C, _W, j)
                x1_max, x2_max = W[_X1MAX * _W + j], W[_X2MAX * _W + j]
                z1, z2, z3 = _rk4(
                    W[_Z * _W + j], W[(_Z + 1) * _W + j], W[(_Z + 2) * _W + j], W[(_Z + 3) * _W + j],
                    W[_HP * _W + j], W[_U * _W + j], W[_GAIN * _W + j], W[_CH * _W + j], c,
                )  # fmt: skip
                # The open-loop prediction stays on the physical domain too.
                W[_Z * _W + j] = min(x1_max, max(-x1_max, z1))
                W[(_Z + 1) * _W + j] = min(x2_max, max(-x2_max, z2))
                W[(_Z + 2) * _W + j] = min(X3_MAX, max(-X3_MAX, z3))
        for j in range(lanes):
            d = y[j, m + 1] - W[_Z * _W + j]
            d2[j, m + 1] = d * d * Ts[j]


@njit(cache=True, inline="always", error_model="numpy")
def _substeps(n_sub, lanes, W):
    """``n_sub`` prediction substeps of every lane, the loop over the lanes innermost."""
    for _ in range(n_sub):
        for j in range(lanes):
            c = work_constants(W, _C, _W, j)
            phi = (
                W[_PHI * _W + j], W[(_PHI + 1) * _W + j], W[(_PHI + 2) * _W + j], W[(_PHI + 3) * _W + j],
                W[(_PHI + 4) * _W + j], W[(_PHI + 5) * _W + j], W[(_PHI + 6) * _W + j],
                W[(_PHI + 7) * _W + j], W[(_PHI + 8) * _W + j], W[(_PHI + 9) * _W + j],
                W[(_PHI + 10) * _W + j], W[(_PHI + 11) * _W + j],
            )  # fmt: skip
            x1, x2, x3, phi = _substep(
                W[_X * _W + j], W[(_X + 1) * _W + j], W[(_X + 2) * _W + j], W[(_X + 3) * _W + j], phi,
                W[_H * _W + j], W[_U * _W + j], W[_GAIN * _W + j], W[_CH * _W + j], c,
            )  # fmt: skip
            W[_X * _W + j] = x1
            W[(_X + 1) * _W + j] = x2
            W[(_X + 2) * _W + j] = x3
            W[_PHI * _W + j] = phi[0]
            W[(_PHI + 1) * _W + j] = phi[1]
            W[(_PHI + 2) * _W + j] = phi[2]
            W[(_PHI + 3) * _W + j] = phi[3]
            W[(_PHI + 4) * _W + j] = phi[4]
            W[(_PHI + 5) * _W + j] = phi[5]
            W[(_PHI + 6) * _W + j] = phi[6]
            W[(_PHI + 7) * _W + j] = phi[7]
            W[(_PHI + 8) * _W + j] = phi[8]
            W[(_PHI + 9) * _W + j] = phi[9]
            W[(_PHI + 10) * _W + j] = phi[10]
            W[(_PHI + 11) * _W + j] = phi[11]


@njit(cache=True, inline="always", error_model="numpy")
def _process_noise(P, Phi, T, q, Ts, theta, fault_only, bounds):
    """``P <- Phi P Phi^T + Qd`` with the A-EKF's scaling of Q, then its bounds."""
    propagate_covariance(P, Phi, T)
    ts2 = Ts * Ts
    s1 = 1.0 if fault_only else theta
    P[0, 0] += s1 * q[0] * ts2
    P[1, 1] += s1 * q[1] * ts2
    P[2, 2] += s1 * q[2] * ts2
    P[3, 3] += theta * theta * theta * q[3] * ts2
    _bound_covariance(P, bounds[0], bounds[1])


@njit(cache=True, inline="always", error_model="numpy")
def _update(k, yk, R, x, P, K, T, Ps, bounds, X, Pd, innov, S_out):
    """Sample ``k`` of one trial after its prediction: the update and the outputs."""
    x1_max, x2_max = bounds[0], bounds[1]
    e = yk - x[0]
    S = P[0, 0] + R
    for i in range(4):
        K[i] = P[i, 0] / S
    for i in range(4):
        x[i] += K[i] * e
    _project(x, x1_max, x2_max)
    # Joseph form: P <- (I - K H) P (I - K H)^T + K R K^T, with H = e_1^T.
    for i in range(4):
        for m in range(4):
            T[i, m] = P[i, m] - K[i] * P[0, m]
    for i in range(4):
        for m in range(4):
            Ps[i, m] = T[i, m] - T[i, 0] * K[m] + K[i] * K[m] * R
    for i in range(4):
        for m in range(4):
            P[i, m] = 0.5 * (Ps[i, m] + Ps[m, i])
    _bound_covariance(P, x1_max, x2_max)
    for i in range(4):
        X[k, i] = x[i]
        Pd[k, i] = P[i, i]
    innov[k] = e
    S_out[k] = S


@njit(cache=True, error_model="numpy")
def _adapt(
    k, Ts, innov, I_out, I_cmp, d2, carry, theta, window_n, rise_s, theta1, lam, gamma0, gamma1,
    innovation_kind, baseline_n,
):  # fmt: skip
    """The A-EKF's statistic at sample ``k`` of one trial and its theta (eq. 12), returned.

    ``carry`` holds what goes on to the next sample: the window sum and the baseline's sum.
    """
    if innovation_kind == 0:
        # Running window sum, recomputed exactly every window to stop rounding drift.
        e = innov[k]
        e2_sum = carry[0] + e * e
        if k >= window_n:
            e2_sum -= innov[k - window_n] * innov[k - window_n]
        if k % window_n == 0:
            e2_sum = 0.0
            for m in range(max(0, k - window_n + 1), k + 1):
                e2_sum += innov[m] * innov[m]
        carry[0] = e2_sum
        I = e2_sum * Ts
    elif k >= window_n:
        I = 0.0
        for m in range(k - window_n + 1, k + 1):
            I += d2[m]
    else:
        I = 0.0
    I_out[k] = I
    if baseline_n > 0:
        # I_k over the mean of I on the baseline_n samples that end one window before k (none
        # until a quarter of them exist). The sum runs on, and is recomputed exactly every
        # baseline_n samples so that rounding cannot accumulate.
        hi = k - window_n
        lo = max(window_n, hi - baseline_n + 1)
        base_sum = carry[1]
        if hi >= lo:
            if hi == lo or hi % baseline_n == 0:
                base_sum = 0.0
                for m in range(lo, hi + 1):
                    base_sum += I_out[m]
            else:
                base_sum += I_out[hi]
                if lo > window_n:
                    base_sum -= I_out[lo - 1]
        carry[1] = base_sum
        count = hi - lo + 1
        if count < max(1, baseline_n // 4):
            I = 0.0
        else:
            mean = base_sum / count
            I = I_out[k] / mean if mean > 0.0 else 0.0
    mu = _smoothstep(I, gamma0, gamma1)
    hs = Ts / 4.0
    for _ in range(4):
        # RK4 of theta's eq. (12), its stages as one loop (see _rk4_from).
        rate = acc = 0.0
        for stage in range(4):
            step = 0.0 if stage == 0 else (hs if stage == 3 else 0.5 * hs)
            rate = _theta_rate(theta + step * rate, mu, rise_s, theta1, lam)
            if stage == 0:
                acc = rate
            elif stage == 3:
                acc = acc + rate
            else:
                acc = acc + 2.0 * rate
        theta = theta + hs / 6.0 * acc
        if theta < 1.0:
            theta = 1.0
        elif theta > 2.0 * theta1:
            theta = 2.0 * theta1
    I_cmp[k] = I
    return theta
