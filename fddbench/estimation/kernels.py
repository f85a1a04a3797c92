"""Compiled EKF / A-EKF loop on the augmented actuator model (numba, explicit small loops).

:func:`run_filter` is the compiled twin of :func:`.reference.filter_reference`; see there for
the definition. Matrices are 4 x 4 arrays allocated once per trial and updated in place.

The kernels use numba's ``error_model="numpy"``: a division by zero gives inf or nan instead
of raising, which spares a test and branch per division (6-7 % of the EKF's time). The filters
check their outputs for non-finite values (:func:`.filters.run_augmented_filter`), so a
diverging filter is still reported as diverged; the values of a finite run are unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..plant.kernels import _SIN_LIMIT, _constants_l, _rhs_s, deflection
from ..plant.params import P_AP, P_PHIN, P_R
from .bounds import X3_MAX, X4_MAX, X4_MIN


@njit(cache=True, inline="always")
def _jacobian(x1, x2, x3, x4, u, gain, ch, c, F):
    """Fill ``F`` with the Jacobian at x and return the derivative there (RK4's first stage).

    The two share the deflection, the valve's square root and the compressibility: one asin,
    two square roots and a division fewer per filter substep. The derivative is written as in
    :func:`fddbench.plant.kernels._rhs_s`, term for term, so it is that function's value.
    """
    stall, inv_m, b, v_max, comp_num, vm2, ap2, leak, inv_r, chd = c
    s, delta, cosd = deflection(x1, inv_r)
    force = gain * (ch + chd * delta) / cosd
    dforce = gain * inv_r * (chd / (cosd * cosd) + (ch + chd * delta) * s / (cosd * cosd * cosd))
    den = vm2 - ap2 * x1 * x1
    comp = comp_num / den
    dcomp = comp_num * 2.0 * ap2 * x1 / (den * den)
    sgn = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
    arg0 = 1.0 - sgn * x3
    arg = arg0
    if arg < 1e-12:
        arg = 1e-12
    sq = math.sqrt(arg)
    bracket = v_max * sq * u - leak * x3 - x2
    dflow = v_max * u * (-sgn) / (2.0 * sq)
    for i in range(4):
        for j in range(4):
            F[i, j] = 0.0
    F[0, 1] = 1.0
    F[1, 0] = x4 * dforce * inv_m
    F[1, 1] = -b * inv_m
    F[1, 2] = stall * inv_m
    F[1, 3] = force * inv_m
    F[2, 0] = dcomp * bracket
    F[2, 1] = -comp
    F[2, 2] = comp * (dflow - leak)
    # The right-hand side at x: the Jacobian's clip of the valve argument (1e-12) is the
    # right-hand side's (0) wherever the argument is at least 1e-12.
    accel = (stall * x3 - b * x2 + x4 * gain * (ch + chd * delta) / cosd) * inv_m
    if arg0 < 1e-12:
        flow = v_max * math.sqrt(max(arg0, 0.0)) * u
        bracket = flow - leak * x3 - x2
    return x2, accel, comp * bracket


@njit(cache=True, error_model="numpy")
def jacobian_at(x, u, mass, gain, ch, p):
    """Jacobian of eq. (14) at ``x`` as a new 4 x 4 array (for plugins; the filters use ``_jacobian``)."""
    F = np.zeros((4, 4))
    _jacobian(x[0], x[1], x[2], x[3], u, gain, ch, _constants_l(p, mass, 1.0), F)
    return F


@njit(cache=True, inline="always")
def _product(A, B, out, rows, inner):
    """``out[:rows] = A[:rows, :inner] @ B[:inner]`` over B's 4 columns (in place, no allocation).

    ``rows = inner = 3`` for matrices whose last row is zero (x4 has no dynamics): the term
    m = 3 vanishes and row 3 of the product is zero.
    """
    for i in range(rows):
        for j in range(4):
            s = 0.0
            for m in range(inner):
                s += A[i, m] * B[m, j]
            out[i, j] = s


@njit(cache=True, inline="always")
def _taylor4(A, A2, A3, out):
    """out = I + A + A^2/2 + A^3/6 + A^4/24 for an A whose last row is zero (A2, A3 scratch).

    The augmented model's x4 has no dynamics, so row 3 of every power of A is zero and the
    inner sums skip m = 3: the same sums as the full 4 x 4 products, 44 % fewer terms.
    """
    _product(A, A, A2, 3, 3)
    _product(A2, A, A3, 3, 3)
    for i in range(3):
        for j in range(4):
            a4 = 0.0
            for m in range(3):
                a4 += A3[i, m] * A[m, j]
            out[i, j] = A[i, j] + A2[i, j] / 2.0 + A3[i, j] / 6.0 + a4 / 24.0
        out[i, i] += 1.0
    for j in range(4):
        out[3, j] = 1.0 if j == 3 else 0.0


@njit(cache=True, inline="always")
def _rk4(x1, x2, x3, x4, h, u, gain, ch, c):
    """One RK4 step of eq. (14) with x4 held (the filters' model: not jammed, full supply)."""
    d1, d2, d3 = _rhs_s(x1, x2, x3, x4, u, gain, ch, False, c, 1.0)
    return _rk4_from(x1, x2, x3, x4, h, u, gain, ch, c, d1, d2, d3)


@njit(cache=True, inline="always")
def _rk4_from(x1, x2, x3, x4, h, u, gain, ch, c, d1, d2, d3):
    """:func:`_rk4` given the derivative at x, ``(d1, d2, d3)``: its first stage."""
    # Stages 2-4 as one loop over one call of the right-hand side: the same arithmetic in the
    # same order as written-out calls, a third of the code for numba to inline.
    s1, s2, s3 = d1, d2, d3
    k1, k2, k3 = d1, d2, d3
    for stage in range(1, 4):
        step = h if stage == 3 else 0.5 * h
        k1, k2, k3 = _rhs_s(x1 + step * k1, x2 + step * k2, x3 + step * k3, x4, u, gain, ch, False, c, 1.0)
        w = 1.0 if stage == 3 else 2.0
        s1, s2, s3 = s1 + w * k1, s2 + w * k2, s3 + w * k3
    h6 = h / 6.0
    return x1 + h6 * s1, x2 + h6 * s2, x3 + h6 * s3


@njit(cache=True, inline="always")
def _bounds(p):
    # The physical domain: the stroke (end stops), twice the no-load speed.
    return p[P_R] * _SIN_LIMIT, 2.0 * p[P_PHIN] / p[P_AP]


@njit(cache=True, inline="always")
def _project(x, x1_max, x2_max):
    """Clip the estimate to the physical domain: |x1| <= stroke, |x2| <= 2 v_max, |x3| <= 0.95.

    Inactive in a healthy run; after a fault the model cannot explain (a jammed rod, a runaway,
    a frozen sensor) it keeps the filter finite instead of letting x3 run to 1e8.
    """
    # Written as comparisons, like np.clip: a NaN stays NaN (a diverged filter must show).
    _clip_to(x, 0, -x1_max, x1_max)
    _clip_to(x, 1, -x2_max, x2_max)
    _clip_to(x, 2, -X3_MAX, X3_MAX)
    _clip_to(x, 3, X4_MIN, X4_MAX)


@njit(cache=True, inline="always")
def _clip_to(x, i, lo, hi):
    if x[i] > hi:
        x[i] = hi
    elif x[i] < lo:
        x[i] = lo


@njit(cache=True, inline="always")
def _bound_covariance(P, x1_max, x2_max):
    """Keep P a covariance of the bounded domain: each variance in ``[floor, range^2]``.

    A variance above its state's range squared (the whole domain of :func:`_project`, e.g.
    ``(X4_MAX - X4_MIN)^2`` for x4) says nothing more than "anywhere", and past it rounding
    destroys the matrix (a runaway drives P22, P33 to 1e149 and S negative). Row and column
    i are scaled by ``sqrt(range^2 / P_ii)``: ``D P D`` with D diagonal and positive stays
    symmetric positive semi-definite, with the same correlations. A variance below
    ``1e-16 range^2`` (rounding's, or negative) is reset to that floor, uncorrelated. A NaN
    is left as it is: a diverged filter must show. Inactive in a healthy run: its values are
    then unchanged, bit for bit.
    """
    for i in range(4):
        if i == 0:
            top = 4.0 * x1_max * x1_max
        elif i == 1:
            top = 4.0 * x2_max * x2_max
        elif i == 2:
            top = 4.0 * X3_MAX * X3_MAX
        else:
            top = (X4_MAX - X4_MIN) * (X4_MAX - X4_MIN)
        v = P[i, i]
        floor = 1e-16 * top
        if v > top:
            s = math.sqrt(top / v)
            for m in range(4):
                P[i, m] *= s
                P[m, i] *= s
        elif v < floor:
            for m in range(4):
                P[i, m] = 0.0
                P[m, i] = 0.0
            P[i, i] = floor


@njit(cache=True, inline="always")
def _smoothstep(I, g0, g1):
    s = (I - g0) / (g1 - g0)
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True, inline="always")
def _theta_rate(theta, mu, rise_s, theta1, lam):
    if theta <= theta1:
        F = theta * theta / rise_s
    else:
        d = theta - 2.0 * theta1
        F = d * d / rise_s
    return mu * F + lam * (1.0 - mu) * (1.0 - theta)


@njit(cache=True, error_model="numpy")
def predict_covariance_step(x, P, h, u, gain, ch, p, mass, n_sub, Phi, F, A2, A3, Ps, T):
    """Propagate state ``x`` (in place) over ``n_sub`` RK4 steps and return Phi in ``Phi``.

    Used by :func:`run_filter` and by the benchmarks (one call = ``n_sub`` filter substeps).
    """
    c = _constants_l(p, mass, 1.0)
    for i in range(4):
        for j in range(4):
            Phi[i, j] = 1.0 if i == j else 0.0
    for _ in range(n_sub):
        d1, d2, d3 = _jacobian(x[0], x[1], x[2], x[3], u, gain, ch, c, F)
        for i in range(3):
            for j in range(4):
                F[i, j] *= h
        _taylor4(F, A2, A3, Ps)
        # Phi <- Ps Phi. Row 3 of both is e_4 (x4 is constant), so it stays as it is and the
        # sum over m = 3 reduces to Ps[i, 3] in column 3.
        for i in range(3):
            for j in range(4):
                s = 0.0
                for m in range(3):
                    s += Ps[i, m] * Phi[m, j]
                if j == 3:
                    s += Ps[i, 3]
                T[i, j] = s
        for i in range(3):
            for j in range(4):
                Phi[i, j] = T[i, j]
        x[0], x[1], x[2] = _rk4_from(x[0], x[1], x[2], x[3], h, u, gain, ch, c, d1, d2, d3)
    # P <- Phi P Phi^T
    _product(Phi, P, T, 4, 4)
    for i in range(4):
        for j in range(4):
            s = 0.0
            for m in range(4):
                s += T[i, m] * Phi[j, m]
            P[i, j] = s


@njit(cache=True, error_model="numpy")
def run_filter(
    y, u, gain, ch, p, mass, Ts, n_sub, q, R, x0, P0, adaptive, window_n, rise_s, theta1, lam, gamma0,
    gamma1, innovation_kind, baseline_n, fault_only, pred_sub, pred_restart=1,
):  # fmt: skip
    """EKF / A-EKF over a whole trial. Returns ``(X, Pdiag, innovation, S, theta, I, I_compared)``."""
    n = y.shape[0]
    h = Ts / n_sub
    X = np.zeros((n, 4))
    Pd = np.zeros((n, 4))
    innov = np.zeros(n)
    S_out = np.zeros(n)
    theta_out = np.ones(n)
    I_out = np.zeros(n)
    I_cmp = np.zeros(n)
    x = x0.copy()
    P = P0.copy()
    Phi = np.zeros((4, 4))
    F = np.zeros((4, 4))
    A2 = np.zeros((4, 4))
    A3 = np.zeros((4, 4))
    Ps = np.zeros((4, 4))
    T = np.zeros((4, 4))
    K = np.zeros(4)
    c = _constants_l(p, mass, 1.0)
    x1_max, x2_max = _bounds(p)
    theta = 1.0
    ts2 = Ts * Ts
    e2_sum = 0.0
    d2 = np.zeros(n)  # squared open-loop prediction residuals (times Ts), by sample
    z1 = z2 = z3 = z4 = 0.0
    base_sum = 0.0
    for k in range(n):
        if k > 0:
            j = k - 1
            predict_covariance_step(x, P, h, u[j], gain[j], ch[j], p, mass, n_sub, Phi, F, A2, A3, Ps, T)
            s1 = 1.0 if fault_only else theta
            P[0, 0] += s1 * q[0] * ts2
            P[1, 1] += s1 * q[1] * ts2
            P[2, 2] += s1 * q[2] * ts2
            P[3, 3] += theta * theta * theta * q[3] * ts2
            _bound_covariance(P, x1_max, x2_max)
        e = y[k] - x[0]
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
        if adaptive:
            if innovation_kind == 0:
                # Running window sum, recomputed exactly every window to stop rounding drift.
                e2_sum += e * e
                if k >= window_n:
                    e2_sum -= innov[k - window_n] * innov[k - window_n]
                if k % window_n == 0:
                    e2_sum = 0.0
                    for m in range(max(0, k - window_n + 1), k + 1):
                        e2_sum += innov[m] * innov[m]
                I = e2_sum * Ts
            elif k >= window_n:
                if (k - window_n) % pred_restart == 0:
                    # Restart the open-loop prediction from the estimate one window back.
                    z1 = X[k - window_n, 0]
                    z2 = X[k - window_n, 1]
                    z3 = X[k - window_n, 2]
                    z4 = X[k - window_n, 3]
                    first = k - window_n
                else:
                    first = k - 1  # extend the running prediction by one sample
                hp = Ts / pred_sub
                for m in range(first, k):
                    for _ in range(pred_sub):
                        z1, z2, z3 = _rk4(z1, z2, z3, z4, hp, u[m], gain[m], ch[m], c)
                        # The open-loop prediction stays on the physical domain too.
                        z1 = min(x1_max, max(-x1_max, z1))
                        z2 = min(x2_max, max(-x2_max, z2))
                        z3 = min(X3_MAX, max(-X3_MAX, z3))
                    d = y[m + 1] - z1
                    d2[m + 1] = d * d * Ts
                I = 0.0
                for m in range(k - window_n + 1, k + 1):
                    I += d2[m]
            else:
                I = 0.0
            I_out[k] = I
            if baseline_n > 0:
                # I_k over the mean of I on the baseline_n samples that end one window before
                # k (none until a quarter of them exist). The sum runs on, and is recomputed
                # exactly every baseline_n samples so that rounding cannot accumulate.
                hi = k - window_n
                lo = max(window_n, hi - baseline_n + 1)
                if hi >= lo:
                    if hi == lo or hi % baseline_n == 0:
                        base_sum = 0.0
                        for m in range(lo, hi + 1):
                            base_sum += I_out[m]
                    else:
                        base_sum += I_out[hi]
                        if lo > window_n:
                            base_sum -= I_out[lo - 1]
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
        theta_out[k] = theta
    return X, Pd, innov, S_out, theta_out, I_out, I_cmp


@njit(cache=True, error_model="numpy")
def transition_at(x, u, mass, gain, ch, p, Ts, n_sub):
    """One sample of the built-in filters' prediction, for plugins: ``(x_next, Phi)``.

    ``n_sub`` RK4 steps of ``Ts / n_sub`` with ``u`` held (x4 constant), and the transition
    matrix as the product of the substeps' Taylor-4 series of ``F h`` (the filters' own maths).
    """
    xn = np.asarray(x, dtype=np.float64).copy()
    P = np.zeros((4, 4))
    Phi = np.zeros((4, 4))
    F = np.zeros((4, 4))
    A2 = np.zeros((4, 4))
    A3 = np.zeros((4, 4))
    Ps = np.zeros((4, 4))
    T = np.zeros((4, 4))
    predict_covariance_step(xn, P, Ts / n_sub, u, gain, ch, p, mass, n_sub, Phi, F, A2, A3, Ps, T)
    return xn, Phi


@njit(cache=True, error_model="numpy")
def step_at(x, u, mass, gain, ch, p, Ts, n_sub):
    """The state one sample later under ``u`` held: the filters' RK4 prediction, for plugins."""
    c = _constants_l(p, mass, 1.0)
    h = Ts / n_sub
    x1, x2, x3 = x[0], x[1], x[2]
    for _ in range(n_sub):
        x1, x2, x3 = _rk4(x1, x2, x3, x[3], h, u, gain, ch, c)
    return np.array([x1, x2, x3, x[3]])
