"""Compiled (numba) kernels of the actuator model.

Written as explicit scalar code: whole-array numpy inside numba allocates temporaries and is
several times slower on 4-element states. :mod:`fddbench.plant.actuator` holds the readable
reference these kernels are tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .elementary import asin
from .params import DEFLECTION_LIMIT_RAD, P_AP, P_B, P_CHD, P_E, P_L, P_PHIN, P_PS, P_R, P_VM

_SIN_LIMIT = math.sin(DEFLECTION_LIMIT_RAD)


@njit(cache=True, inline="always")
def rhs(x1, x2, x3, x4, u, mass, gain, ch_const, p, jammed):
    """Derivative of eq. (14) as a tuple (dx1, dx2, dx3); dx4 is always zero."""
    c = _constants(p, mass)
    return _rhs_c(x1, x2, x3, x4, u, gain, ch_const, jammed, c)


@njit(cache=True, inline="always")
def _constants(p, mass):
    # Hoisted out of the RK4 loop: these do not change within a sample interval.
    return _constants_l(p, mass, 1.0)


@njit(cache=True, inline="always")
def _constants_l(p, mass, leak_factor):
    # The truth's leakage may change at a fault (``leak_factor``); the filters' never does.
    ap = p[P_AP]
    return (
        ap * p[P_PS],
        1.0 / mass,
        p[P_B],
        p[P_PHIN] / ap,
        2.0 * p[P_E] * p[P_VM] * ap / p[P_PS],
        p[P_VM] * p[P_VM],
        ap * ap,
        p[P_L] * leak_factor,
        1.0 / p[P_R],
        p[P_CHD],
    )


@njit(cache=True, inline="always")
def deflection(x1, inv_r):
    """(sin, angle, cos) of the surface deflection for rod position x1, clamped to +-90 deg."""
    s = x1 * inv_r
    # Selects, not branches (here and below): the same code runs one trial per SIMD lane.
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    # cos(asin(s)) = sqrt(1 - s^2): one sqrt instead of a cos call in the innermost loop.
    return s, asin(s), math.sqrt(1.0 - s * s)


@njit(cache=True, inline="always")
def _rhs_c(x1, x2, x3, x4, u, gain, ch_const, jammed, c):
    return _rhs_s(x1, x2, x3, x4, u, gain, ch_const, jammed, c, 1.0)


@njit(cache=True, inline="always")
def _rhs_s(x1, x2, x3, x4, u, gain, ch_const, jammed, c, supply):
    # ``supply``: supply pressure as a fraction of the nominal Ps (a pressure-loss fault); the
    # valve's pressure drop is then supply - sign(u) x3 in units of the nominal Ps.
    stall, inv_m, b, v_max, comp_num, vm2, ap2, leak, inv_r, chd = c
    x2 = 0.0 if jammed else x2
    _, delta, cosd = deflection(x1, inv_r)
    force = x4 * gain * (ch_const + chd * delta) / cosd
    accel = (stall * x3 - b * x2 + force) * inv_m
    sgn = 1.0 if u > 0.0 else (-1.0 if u < 0.0 else 0.0)
    arg = supply - sgn * x3
    arg = 0.0 if arg < 0.0 else arg
    flow = v_max * math.sqrt(arg) * u
    dx3 = comp_num / (vm2 - ap2 * x1 * x1) * (flow - leak * x3 - x2)
    return (0.0 if jammed else x2), (0.0 if jammed else accel), dx3


@njit(cache=True, inline="always")
def rk4_steps(x1, x2, x3, x4, n, h, u, mass, gain, ch_const, p, jammed, leak_factor=1.0, supply=1.0):
    """``n`` RK4 steps of size ``h`` with constant inputs; returns the new (x1, x2, x3)."""
    c = _constants_l(p, mass, leak_factor)
    hh = 0.5 * h
    h6 = h / 6.0
    stop = p[P_R] * _SIN_LIMIT
    for _ in range(n):
        x1, x2, x3 = rk4_step(x1, x2, x3, x4, h, hh, h6, stop, u, gain, ch_const, jammed, c, supply)
    return x1, x2, x3


@njit(cache=True, inline="always")
def rk4_step(x1, x2, x3, x4, h, hh, h6, stop, u, gain, ch_const, jammed, c, supply):
    """One RK4 step of size ``h`` (``hh = h / 2``, ``h6 = h / 6``) and the end stops at ``stop``.

    The one definition of the truth's step: :func:`rk4_steps` calls it for one trial and
    :mod:`fddbench.plant.lanes` for each trial of a batch, so both give the same numbers.
    """
    # The four stages as one loop over one call of the right-hand side: the same arithmetic
    # in the same order as four written-out calls, a quarter of the code for numba to inline.
    k1 = k2 = k3 = 0.0
    s1 = s2 = s3 = 0.0
    for stage in range(4):
        step = 0.0 if stage == 0 else (h if stage == 3 else hh)
        y1, y2, y3 = x1 + step * k1, x2 + step * k2, x3 + step * k3
        k1, k2, k3 = _rhs_s(y1, y2, y3, x4, u, gain, ch_const, jammed, c, supply)
        s1, s2, s3 = _accumulate(stage, s1, s2, s3, k1, k2, k3)
    x1, x2 = _end_stops(x1 + h6 * s1, x2 + h6 * s2, stop, jammed)
    return x1, x2, x3 + h6 * s3


@njit(cache=True, inline="always")
def _accumulate(stage, s1, s2, s3, k1, k2, k3):
    # RK4's weighted sum k1 + 2 k2 + 2 k3 + k4, one stage at a time.
    if stage == 0:
        return k1, k2, k3
    if stage == 3:
        return s1 + k1, s2 + k2, s3 + k3
    return s1 + 2.0 * k1, s2 + 2.0 * k2, s3 + 2.0 * k3


@njit(cache=True, inline="always")
def _end_stops(x1, x2, stop, jammed):
    x2 = 0.0 if jammed else x2
    # Mechanical end stops at the deflection limit: an inelastic stop (a runaway or an open
    # loop drives the rod there; normal commands stay inside the stroke).
    above = x1 > stop
    below = x1 < -stop
    x2 = 0.0 if (above and x2 > 0.0) or (below and x2 < 0.0) else x2
    return (stop if above else (-stop if below else x1)), x2


@njit(cache=True, error_model="numpy")
def simulate_closed_loop(
    x0, n_sub, h, x_cmd, noise, quant_step, K, connection, mass, u_offset, u_override, y_bias, jammed, gain,
    ch_const, p, leak_factor, supply, y_hold,
):  # fmt: skip
    """Truth simulation with the FCC position loop closed on the measured position.

    See :func:`fddbench.plant.actuator.simulate_reference` for the definition; this is the same
    computation in compiled scalar loops. Returns ``(X, y, u, u_valve)``.
    """
    n = x_cmd.shape[0]
    X = np.empty((n, 4))
    y = np.empty(n)
    u = np.empty(n)
    ua = np.empty(n)
    x1 = x0[0]
    x2 = x0[1]
    x3 = x0[2]
    for k in range(n):
        x4 = connection[k]
        uk = _sample(k, x1, x2, x3, x4, X, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override,
                     y_bias, y_hold)  # fmt: skip
        x1, x2, x3 = rk4_steps(
            x1,
            x2,
            x3,
            x4,
            n_sub,
            h,
            uk,
            mass[k],
            gain[k],
            ch_const[k],
            p,
            jammed[k],
            leak_factor[k],
            supply[k],
        )
    return X, y, u, ua


@njit(cache=True, inline="always")
def _sample(
    k, x1, x2, x3, x4, X, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override, y_bias, y_hold
):
    """Record sample ``k``: the state, the sensor reading and the commands; return the valve's."""
    X[k, 0] = x1
    X[k, 1] = x2
    X[k, 2] = x3
    X[k, 3] = x4
    return sense_and_command(
        k, x1, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override, y_bias, y_hold
    )


@njit(cache=True, inline="always")
def sense_and_command(
    k, position, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override, y_bias, y_hold
):  # fmt: skip
    """Sample ``k`` of the sensor and the computer, for the sensor's noise-free ``position``.

    Records the reading ``y[k]`` (plus noise and a fault's bias, quantised; or held when the
    sensor is stuck), the computer's command ``u[k]`` and what the valve gets ``ua[k]``, which
    it returns. One rule for the matched and the realistic truth.
    """
    if y_hold[k] and k > 0:
        v = y[k - 1]  # the sensor is stuck: it repeats its last reading
    else:
        v = position + noise[k] + y_bias[k]
        if quant_step > 0.0:
            v = quant_step * math.floor(v / quant_step + 0.5)
    y[k] = v
    uc = K * (x_cmd[k] - v)
    # The computer's command (what it records, and a detector sees) ...
    u[k] = min(1.0, max(-1.0, uc))
    # ... and what the valve does: a fault may add to it or override it downstream.
    if math.isnan(u_override[k]):
        uk = uc + u_offset[k]
    else:
        uk = u_override[k]
    if uk > 1.0:
        uk = 1.0
    elif uk < -1.0:
        uk = -1.0
    ua[k] = uk
    return uk


@njit(cache=True)
def open_loop(x0, n_sub, h, u, mass, gain, ch_const, p):
    """Integrate eq. (14) under a given zero-order-hold command sequence (no feedback).

    Used by the benchmarks and by detectors that predict over a window. Returns states at the
    sample times, shape (n, 4), with x4 held at ``x0[3]``.
    """
    n = u.shape[0]
    X = np.empty((n, 4))
    x1 = x0[0]
    x2 = x0[1]
    x3 = x0[2]
    x4 = x0[3]
    for k in range(n):
        X[k, 0] = x1
        X[k, 1] = x2
        X[k, 2] = x3
        X[k, 3] = x4
        x1, x2, x3 = rk4_steps(x1, x2, x3, x4, n_sub, h, u[k], mass, gain[k], ch_const[k], p, False)
    return X
