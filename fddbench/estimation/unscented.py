"""The unscented Kalman filter's kernel: Merwe scaled sigma points on the augmented 4-state model.

The same model, noise and start as the built-in EKF (:mod:`.kernels`): each sigma point is
propagated by the filters' RK4 prediction (``n_sub`` steps of ``Ts / n_sub``, x4 constant, the
command of the previous sample held), the process noise enters as ``Qd = diag(Q) Ts^2`` and the
measurement is the rod position. The order of the operations is filterpy's
``UnscentedKalmanFilter`` (v1.4.5), which ``examples/ukf-filterpy`` wraps and which the tests
compare this kernel with:

- sigma points ``x``, ``x + L[:, k]``, ``x - L[:, k]`` with ``L`` the lower Cholesky factor of
  ``(n + lambda) P`` (the rows of filterpy's upper factor), ``lambda = alpha^2 (n + kappa) - n``;
- predict: propagate the points, take their weighted mean and covariance, add ``Qd``, and draw
  the points again from the prior (filterpy's "update sigma points to reflect the new
  variance");
- update with those prior points; at sample 0 there are none yet (filterpy's are zeros), so
  the first update changes nothing and the filter starts from ``x0``, ``P0``.

A covariance that is not positive definite (its Cholesky factor does not exist) makes the
filter diverge: every output from that sample on is NaN, as the EKF's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernels import _constants_l, _rk4


@njit(cache=True, inline="always")
def _cholesky4(A, L):
    """Lower Cholesky factor of the 4 x 4 ``A`` into ``L``; False when ``A`` is not PD."""
    for j in range(4):
        s = A[j, j]
        for m in range(j):
            s -= L[j, m] * L[j, m]
        if not s > 0.0:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, 4):
            t = A[i, j]
            for m in range(j):
                t -= L[i, m] * L[j, m]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True, inline="always")
def _points(x, P, scale, A, L, sig):
    """Sigma points of (x, P) into ``sig`` (9 x 4); False when ``scale P`` has no factor."""
    for i in range(4):
        for j in range(4):
            A[i, j] = P[i, j] * scale
    if not _cholesky4(A, L):
        return False
    for j in range(4):
        sig[0, j] = x[j]
    for k in range(4):
        for j in range(4):
            sig[k + 1, j] = x[j] + L[j, k]
            sig[k + 5, j] = x[j] - L[j, k]
    return True


@njit(cache=True, error_model="numpy")
def run_ukf(y, u, gain, ch, p, mass, Ts, n_sub, Qd, R, x0, P0, alpha, beta, kappa):
    """Filter a whole trial; returns ``(X, Pd, innov, S)``: the posterior states (n x 4), the
    diagonals of their covariances (n x 4), the innovations and their variances (n)."""
    n = y.shape[0]
    nx = 4
    lam = alpha * alpha * (nx + kappa) - nx
    scale = nx + lam
    wm = np.full(2 * nx + 1, 0.5 / (nx + lam))
    wc = wm.copy()
    wm[0] = lam / (nx + lam)
    wc[0] = lam / (nx + lam) + (1.0 - alpha * alpha + beta)
    c = _constants_l(p, mass, 1.0)
    h = Ts / n_sub
    X = np.full((n, nx), np.nan)
    Pd = np.full((n, nx), np.nan)
    innov = np.full(n, np.nan)
    S_out = np.full(n, np.nan)
    x = x0.copy()
    P = P0.copy()
    L = np.zeros((nx, nx))
    A = np.zeros((nx, nx))
    K = np.zeros(nx)
    sig = np.zeros((2 * nx + 1, nx))
    sf = np.zeros((2 * nx + 1, nx))
    z1, z2, z3, z4 = np.zeros(9), np.zeros(9), np.zeros(9), np.zeros(9)
    for k in range(n):
        if k > 0:
            if not _points(x, P, scale, A, L, sig):
                break
            uk, g, chk = u[k - 1], gain[k - 1], ch[k - 1]
            # Substeps outside, points inside: nine independent chains side by side, so the
            # processor overlaps their square roots and divisions (one point's RK4 is a chain
            # of dependent ones, bound by their latency).
            for i in range(2 * nx + 1):
                z1[i], z2[i], z3[i], z4[i] = sig[i, 0], sig[i, 1], sig[i, 2], sig[i, 3]
            for _ in range(n_sub):
                for i in range(2 * nx + 1):
                    z1[i], z2[i], z3[i] = _rk4(z1[i], z2[i], z3[i], z4[i], h, uk, g, chk, c)
            for i in range(2 * nx + 1):
                sf[i, 0], sf[i, 1], sf[i, 2], sf[i, 3] = z1[i], z2[i], z3[i], z4[i]
            for j in range(nx):
                acc = 0.0
                for i in range(2 * nx + 1):
                    acc += wm[i] * sf[i, j]
                x[j] = acc
            for a in range(nx):
                for b in range(nx):
                    acc = 0.0
                    for i in range(2 * nx + 1):
                        acc += wc[i] * (sf[i, a] - x[a]) * (sf[i, b] - x[b])
                    P[a, b] = acc + Qd[a, b]
            if not _points(x, P, scale, A, L, sig):
                break
            # Update with the prior's points through h(x) = x1.
            zp = 0.0
            for i in range(2 * nx + 1):
                zp += wm[i] * sig[i, 0]
            S = R
            for i in range(2 * nx + 1):
                S += wc[i] * (sig[i, 0] - zp) * (sig[i, 0] - zp)
            r = y[k] - zp
            for j in range(nx):
                acc = 0.0
                for i in range(2 * nx + 1):
                    acc += wc[i] * (sig[i, j] - x[j]) * (sig[i, 0] - zp)
                K[j] = acc / S
            for j in range(nx):
                x[j] += K[j] * r
            for a in range(nx):
                for b in range(nx):
                    P[a, b] -= K[a] * S * K[b]
            innov[k] = r
            S_out[k] = S
        else:
            innov[k] = 0.0
            S_out[k] = R
        finite = True
        for j in range(nx):
            if not (np.isfinite(x[j]) and np.isfinite(P[j, j])):
                finite = False
        if not finite:
            break
        for j in range(nx):
            X[k, j] = x[j]
            Pd[k, j] = P[j, j]
    return X, Pd, innov, S_out
