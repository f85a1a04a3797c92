"""Compiled pieces of the EKF / A-EKF on the augmented actuator model (numba, explicit code).

The filter itself, :func:`.lanes.run_filter` (the compiled twin of
:func:`.reference.filter_reference`, see there for the definition), runs one trial or several
in lockstep; these are its substep (:func:`_substep`, branch-free, on tuples), its per-sample
steps on 4 x 4 arrays updated in place, and the plugins' helpers.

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
def _jacobian_t(x1, x2, x3, x4, u, gain, ch, c):
    """The derivative at x (RK4's first stage) and rows 0-2 of the Jacobian, row by row (row 3
    is zero: x4 has no dynamics), as ``((d1, d2, d3), F)`` with ``F`` a 12-tuple.

    The two share the deflection, the valve's square root and the compressibility: one asin,
    two square roots and a division fewer per filter substep. The derivative is written as in
    :func:`fddbench.plant.kernels._rhs_s`, term for term, so it is that function's value.
    Branch-free (selects): the lockstep filters (:mod:`.lanes`) run it one trial per lane.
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
    sq = math.sqrt(1e-12 if arg0 < 1e-12 else arg0)
    bracket = v_max * sq * u - leak * x3 - x2
    dflow = v_max * u * (-sgn) / (2.0 * sq)
    F = (
        0.0, 1.0, 0.0, 0.0,
        x4 * dforce * inv_m, -b * inv_m, stall * inv_m, force * inv_m,
        dcomp * bracket, -comp, comp * (dflow - leak), 0.0,
    )  # fmt: skip
    # The right-hand side at x: the Jacobian's clip of the valve argument (1e-12) is the
    # right-hand side's (0) wherever the argument is at least 1e-12.
    accel = (stall * x3 - b * x2 + x4 * gain * (ch + chd * delta) / cosd) * inv_m
    flow = v_max * math.sqrt(0.0 if arg0 < 0.0 else arg0) * u
    bracket = flow - leak * x3 - x2 if arg0 < 1e-12 else bracket
    return (x2, accel, comp * bracket), F


@njit(cache=True, inline="always")
def _jacobian(x1, x2, x3, x4, u, gain, ch, c, F):
    """:func:`_jacobian_t` into the 4 x 4 array ``F``; returns the derivative at x."""
    d, f = _jacobian_t(x1, x2, x3, x4, u, gain, ch, c)
    for i in range(3):
        for j in range(4):
            F[i, j] = f[4 * i + j]
    for j in range(4):
        F[3, j] = 0.0
    return d


@njit(cache=True, inline="always")
def _row(a0, a1, a2, b):
    # Row (a0, a1, a2, .) of A times the 3 x 4 matrix b (row 3 of both zero, so m < 3).
    return (
        a0 * b[0] + a1 * b[4] + a2 * b[8],
        a0 * b[1] + a1 * b[5] + a2 * b[9],
        a0 * b[2] + a1 * b[6] + a2 * b[10],
        a0 * b[3] + a1 * b[7] + a2 * b[11],
    )


@njit(cache=True, inline="always")
def _product_t(a, b):
    """Rows 0-2 of ``A B`` for 4 x 4 matrices whose row 3 is zero, given and returned as
    12-tuples of their rows 0-2: the sums skip m = 3, whose terms vanish."""
    return _row(a[0], a[1], a[2], b) + _row(a[4], a[5], a[6], b) + _row(a[8], a[9], a[10], b)


@njit(cache=True, inline="always")
def _substep(x1, x2, x3, x4, phi, h, u, gain, ch, c):
    """One filter substep: the state by RK4 and ``Phi <- exp(F h) Phi`` by Taylor-4.

    ``phi`` and the result's are rows 0-2 of Phi (row 3 is e_4: x4 is constant) as 12-tuples.
    ``exp(A) ~ I + A + A^2/2 + A^3/6 + A^4/24`` with ``A = F h``. Returns ``(x1, x2, x3, phi)``.
    """
    d, f = _jacobian_t(x1, x2, x3, x4, u, gain, ch, c)
    a = (
        f[0] * h, f[1] * h, f[2] * h, f[3] * h, f[4] * h, f[5] * h,
        f[6] * h, f[7] * h, f[8] * h, f[9] * h, f[10] * h, f[11] * h,
    )  # fmt: skip
    a2 = _product_t(a, a)
    a3 = _product_t(a2, a)
    a4 = _product_t(a3, a)
    t = (
        a[0] + a2[0] / 2.0 + a3[0] / 6.0 + a4[0] / 24.0 + 1.0,
        a[1] + a2[1] / 2.0 + a3[1] / 6.0 + a4[1] / 24.0,
        a[2] + a2[2] / 2.0 + a3[2] / 6.0 + a4[2] / 24.0,
        a[3] + a2[3] / 2.0 + a3[3] / 6.0 + a4[3] / 24.0,
        a[4] + a2[4] / 2.0 + a3[4] / 6.0 + a4[4] / 24.0,
        a[5] + a2[5] / 2.0 + a3[5] / 6.0 + a4[5] / 24.0 + 1.0,
        a[6] + a2[6] / 2.0 + a3[6] / 6.0 + a4[6] / 24.0,
        a[7] + a2[7] / 2.0 + a3[7] / 6.0 + a4[7] / 24.0,
        a[8] + a2[8] / 2.0 + a3[8] / 6.0 + a4[8] / 24.0,
        a[9] + a2[9] / 2.0 + a3[9] / 6.0 + a4[9] / 24.0,
        a[10] + a2[10] / 2.0 + a3[10] / 6.0 + a4[10] / 24.0 + 1.0,
        a[11] + a2[11] / 2.0 + a3[11] / 6.0 + a4[11] / 24.0,
    )
    # Phi <- T Phi: row 3 of both is e_4, so column 3 gains T[i, 3].
    tp = _product_t(t, phi)
    phi = (
        tp[0], tp[1], tp[2], tp[3] + t[3], tp[4], tp[5], tp[6], tp[7] + t[7],
        tp[8], tp[9], tp[10], tp[11] + t[11],
    )  # fmt: skip
    x1, x2, x3 = _rk4_from(x1, x2, x3, x4, h, u, gain, ch, c, d[0], d[1], d[2])
    return x1, x2, x3, phi


@njit(cache=True, error_model="numpy")
def jacobian_at(x, u, mass, gain, ch, p):
    """Jacobian of eq. (14) at ``x`` as a new 4 x 4 array (for plugins; the filters use ``_jacobian``)."""
    F = np.zeros((4, 4))
    _jacobian(x[0], x[1], x[2], x[3], u, gain, ch, _constants_l(p, mass, 1.0), F)
    return F


@njit(cache=True, inline="always")
def _product(A, B, out):
    """``out = A @ B`` for 4 x 4 arrays (in place, no allocation)."""
    for i in range(4):
        for j in range(4):
            s = 0.0
            for m in range(4):
                s += A[i, m] * B[m, j]
            out[i, j] = s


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
def predict_covariance_step(x, P, h, u, gain, ch, p, mass, n_sub, Phi, T):
    """Propagate state ``x`` over ``n_sub`` substeps (:func:`_substep`), Phi into ``Phi``, and
    ``P <- Phi P Phi^T`` (``T`` scratch), in place.

    The filters' prediction over one sample, for plugins and the benchmarks; the filters run
    the same substeps in lockstep (:mod:`.lanes`).
    """
    c = _constants_l(p, mass, 1.0)
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    phi = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
    for _ in range(n_sub):
        x1, x2, x3, phi = _substep(x1, x2, x3, x4, phi, h, u, gain, ch, c)
    x[0], x[1], x[2] = x1, x2, x3
    for i in range(3):
        for j in range(4):
            Phi[i, j] = phi[4 * i + j]
    for j in range(4):
        Phi[3, j] = 1.0 if j == 3 else 0.0
    propagate_covariance(P, Phi, T)


@njit(cache=True, inline="always")
def propagate_covariance(P, Phi, T):
    """``P <- Phi P Phi^T`` in place (``T`` scratch)."""
    _product(Phi, P, T)
    for i in range(4):
        for j in range(4):
            s = 0.0
            for m in range(4):
                s += T[i, m] * Phi[j, m]
            P[i, j] = s


@njit(cache=True, error_model="numpy")
def transition_at(x, u, mass, gain, ch, p, Ts, n_sub):
    """One sample of the built-in filters' prediction, for plugins: ``(x_next, Phi)``.

    ``n_sub`` RK4 steps of ``Ts / n_sub`` with ``u`` held (x4 constant), and the transition
    matrix as the product of the substeps' Taylor-4 series of ``F h`` (the filters' own maths).
    """
    xn = np.asarray(x, dtype=np.float64).copy()
    P = np.zeros((4, 4))
    Phi = np.zeros((4, 4))
    T = np.zeros((4, 4))
    predict_covariance_step(xn, P, Ts / n_sub, u, gain, ch, p, mass, n_sub, Phi, T)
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
