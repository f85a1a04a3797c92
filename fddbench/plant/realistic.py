"""Compiled (numba) kernel of the realistic truth: eq. (14) plus the truth-only dynamics.

The state adds to the paper's (x1, x2, x3) the spool position and velocity of a second-order
servo-valve, the surface's position and velocity (rod coordinates) behind a compliant
attachment, and the position sensor's demodulator state; friction acts on the rod and the
sensor reading carries gain, offset and cubic errors (:class:`~fddbench.plant.params.TruthDynamics`).
An effect that is off takes no part (its terms are dropped by selects), so with everything off
the numbers are those of the matched kernel's arithmetic on the same terms.
:mod:`fddbench.plant.realistic_reference` is the readable oracle this kernel is tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .elementary import exp_neg
from .kernels import _SIN_LIMIT, _constants_l, _end_stops, deflection, sense_and_command
from .params import (
    P_R,
    T_BV,
    T_CATT,
    T_DFS,
    T_FC,
    T_GAIN,
    T_KATT,
    T_MROD,
    T_MSURF,
    T_NL,
    T_OFFSET,
    T_SPOOL,
    T_STROKE,
    T_TAU,
    T_VEPS,
    T_VST,
    T_WV,
    T_ZV,
)


@njit(cache=True, inline="always")
def truth_constants(tv):
    """Per-trial constants of the truth-only terms, from :meth:`TruthDynamics.vector`."""
    w = tv[T_WV]
    k = tv[T_KATT]
    tau = tv[T_TAU]
    stroke = tv[T_STROKE]
    vst = tv[T_VST]
    return (
        w * w,
        2.0 * tv[T_ZV] * w,
        w > 0.0,
        tv[T_SPOOL],
        tv[T_FC],
        tv[T_DFS],
        1.0 / (vst * vst) if vst > 0.0 else 0.0,
        tv[T_VEPS] * tv[T_VEPS],
        tv[T_BV],
        k,
        tv[T_CATT],
        k > 0.0,
        1.0 / tv[T_MROD],
        1.0 / tv[T_MSURF] if tv[T_MSURF] > 0.0 else 0.0,
        1.0 / tau if tau > 0.0 else 0.0,
        tau > 0.0,
        1.0 + tv[T_GAIN],
        tv[T_OFFSET],
        tv[T_NL] / (stroke * stroke),
    )


@njit(cache=True, inline="always")
def rhs_realistic(x1, x2, x3, sp, sv, q1, q2, z, x4, u, gain, ch_const, jammed, c, supply, r):
    """Derivative of the realistic truth's eight states (see the module docstring).

    Branch-free: each effect's terms are computed and kept or dropped by a select (the value
    kept is the one a branch would give), so that :mod:`.lanes` runs it one trial per lane.
    """
    stall, inv_m, b, v_max, comp_num, vm2, ap2, leak, inv_r, chd = c
    w2, two_zw, valve_on, _, fc, dfs, inv_vst2, veps2, bv, k, cd, compliant, inv_mrod, inv_msurf = r[:14]
    inv_tau, lag_on = r[14], r[15]
    x2 = 0.0 if jammed else x2
    opening = sp if valve_on else u
    dsp = sv if valve_on else 0.0
    dsv = w2 * (u - sp) - two_zw * sv if valve_on else 0.0
    viscous = bv * x2
    level = fc + dfs * exp_neg(x2 * x2 * inv_vst2) if dfs != 0.0 else fc
    coulomb = viscous + level * x2 / math.sqrt(x2 * x2 + veps2)
    fric = coulomb if fc != 0.0 or dfs != 0.0 else viscous
    # The hinge moment at the surface's deflection (compliant attachment) or at the rod's.
    link = x4 * (k * (q1 - x1) + cd * (q2 - x2))
    _, delta_s, cosd_s = deflection(q1, inv_r)
    aero = gain * (ch_const + chd * delta_s) / cosd_s
    _, delta, cosd = deflection(x1, inv_r)
    rigid = (stall * x3 - b * x2 - fric + x4 * gain * (ch_const + chd * delta) / cosd) * inv_m
    accel = (stall * x3 - b * x2 - fric + link) * inv_mrod if compliant else rigid
    dq1 = q2 if compliant else 0.0
    dq2 = (aero - link) * inv_msurf if compliant else 0.0
    sgn = 1.0 if opening > 0.0 else (-1.0 if opening < 0.0 else 0.0)
    arg = supply - sgn * x3
    arg = 0.0 if arg < 0.0 else arg
    flow = v_max * math.sqrt(arg) * opening
    dx3 = comp_num / (vm2 - ap2 * x1 * x1) * (flow - leak * x3 - x2)
    dz = (x1 - z) * inv_tau if lag_on else 0.0
    return (0.0 if jammed else x2), (0.0 if jammed else accel), dx3, dsp, dsv, dq1, dq2, dz


@njit(cache=True, inline="always")
def rk4_steps_realistic(s, x4, n, h, u, mass, gain, ch_const, p, jammed, leak_factor, supply, r):
    """``n`` RK4 steps of size ``h`` of the eight-state truth; ``s`` and the result are tuples."""
    c = _constants_l(p, mass, leak_factor)
    hh = 0.5 * h
    h6 = h / 6.0
    stop = p[P_R] * _SIN_LIMIT
    for _ in range(n):
        s = rk4_step_realistic(s, x4, h, hh, h6, stop, u, gain, ch_const, jammed, c, supply, r)
    return s


@njit(cache=True, inline="always")
def rk4_step_realistic(s, x4, h, hh, h6, stop, u, gain, ch_const, jammed, c, supply, r):
    """One RK4 step of the eight-state truth with its stops: the one definition of the step,
    for one trial (:func:`rk4_steps_realistic`) and for each trial of a batch (:mod:`.lanes`)."""
    # The four stages written out (a loop of four over this large a body stays a loop, which
    # the lane loop around it could then not vectorise); the same arithmetic as the matched
    # truth's loop over stages, stage 0 at x + 0 * 0.
    x1, x2, x3, sp, sv, q1, q2, z = s
    k = _stage(s, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, x4, u, gain, ch_const, jammed, c, supply, r)
    a1, a2, a3, a4, a5, a6, a7, a8 = k
    k = _stage(s, k, hh, x4, u, gain, ch_const, jammed, c, supply, r)
    a1, a2, a3, a4 = a1 + 2.0 * k[0], a2 + 2.0 * k[1], a3 + 2.0 * k[2], a4 + 2.0 * k[3]
    a5, a6, a7, a8 = a5 + 2.0 * k[4], a6 + 2.0 * k[5], a7 + 2.0 * k[6], a8 + 2.0 * k[7]
    k = _stage(s, k, hh, x4, u, gain, ch_const, jammed, c, supply, r)
    a1, a2, a3, a4 = a1 + 2.0 * k[0], a2 + 2.0 * k[1], a3 + 2.0 * k[2], a4 + 2.0 * k[3]
    a5, a6, a7, a8 = a5 + 2.0 * k[4], a6 + 2.0 * k[5], a7 + 2.0 * k[6], a8 + 2.0 * k[7]
    k = _stage(s, k, h, x4, u, gain, ch_const, jammed, c, supply, r)
    a1, a2, a3, a4 = a1 + k[0], a2 + k[1], a3 + k[2], a4 + k[3]
    a5, a6, a7, a8 = a5 + k[4], a6 + k[5], a7 + k[6], a8 + k[7]
    return _advance(x1, x2, x3, sp, sv, q1, q2, z, a1, a2, a3, a4, a5, a6, a7, a8, h6, stop, jammed, r)


@njit(cache=True, inline="always")
def _stage(s, k, st, x4, u, gain, ch_const, jammed, c, supply, r):
    # One RK4 stage: the derivative at s + st k.
    x1, x2, x3, sp, sv, q1, q2, z = s
    return rhs_realistic(
        x1 + st * k[0], x2 + st * k[1], x3 + st * k[2], sp + st * k[3], sv + st * k[4], q1 + st * k[5],
        q2 + st * k[6], z + st * k[7], x4, u, gain, ch_const, jammed, c, supply, r,
    )  # fmt: skip


@njit(cache=True, inline="always")
def _advance(x1, x2, x3, sp, sv, q1, q2, z, a1, a2, a3, a4, a5, a6, a7, a8, h6, stop, jammed, r):
    # The RK4 update of one step, with the rod's, the spool's and the surface's stops.
    x1, x2 = _end_stops(x1 + h6 * a1, x2 + h6 * a2, stop, jammed)
    x3 = x3 + h6 * a3
    sp_n, sv_n = _end_stops(sp + h6 * a4, sv + h6 * a5, r[3], False)
    sp, sv = (sp_n if r[2] else sp), (sv_n if r[2] else sv)
    q1_n, q2_n = _end_stops(q1 + h6 * a6, q2 + h6 * a7, stop, False)
    q1, q2 = (q1_n if r[11] else x1), (q2_n if r[11] else x2)
    z = z + h6 * a8 if r[15] else x1
    return x1, x2, x3, sp, sv, q1, q2, z


@njit(cache=True, inline="always")
def _sample_r(k, s, x4, X, H, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override, y_bias, y_hold, r):
    """Record sample ``k`` (states, the sensor's reading, the commands); return the valve's input."""
    x1, x2, x3, sp, sv, q1, q2, z = s
    X[k, 0] = x1
    X[k, 1] = x2
    X[k, 2] = x3
    X[k, 3] = x4
    H[k, 0] = sp
    H[k, 1] = sv
    H[k, 2] = q1
    H[k, 3] = q2
    H[k, 4] = z
    pos = z if r[15] else x1
    reading = r[17] + r[16] * (pos + r[18] * pos * pos * pos)  # the LVDT's errors
    return sense_and_command(
        k, reading, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override, y_bias, y_hold
    )


@njit(cache=True, error_model="numpy")
def simulate_realistic(
    x0, n_sub, h, x_cmd, noise, quant_step, K, connection, mass, u_offset, u_override, y_bias, jammed, gain,
    ch_const, p, leak_factor, supply, y_hold, tv,
):  # fmt: skip
    """Closed-loop truth with the truth-only dynamics of ``tv`` (:meth:`TruthDynamics.vector`).

    The arguments are :func:`fddbench.plant.kernels.simulate_closed_loop`'s, with ``x0`` the
    eight-state start ``(x1, x2, x3, spool, spool rate, surface position, surface velocity,
    sensor state)`` and ``tv`` the truth vector. Returns ``(X, y, u, u_valve, H)``: ``X`` (n, 4)
    as the matched kernel's, ``H`` (n, 5) the hidden states (spool, spool rate, surface
    position, surface velocity, sensor state) at the sample times.
    """
    n = x_cmd.shape[0]
    X = np.empty((n, 4))
    H = np.empty((n, 5))
    y = np.empty(n)
    u = np.empty(n)
    ua = np.empty(n)
    r = truth_constants(tv)
    s = (x0[0], x0[1], x0[2], x0[3], x0[4], x0[5], x0[6], x0[7])
    for k in range(n):
        x4 = connection[k]
        uk = _sample_r(k, s, x4, X, H, y, u, ua, x_cmd, noise, quant_step, K, u_offset, u_override, y_bias,
                       y_hold, r)  # fmt: skip
        s = rk4_steps_realistic(
            s, x4, n_sub, h, uk, mass[k], gain[k], ch_const[k], p, jammed[k], leak_factor[k], supply[k], r
        )
    return X, y, u, ua, H
