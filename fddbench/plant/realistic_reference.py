"""Readable numpy reference of the realistic truth (eq. 14 plus the truth-only dynamics).

The oracle of :mod:`fddbench.plant.realistic`; written for clarity, not speed. State vector
``s = (x1, x2, x3, spool, spool rate, surface position, surface velocity, sensor state)``.
"""

from __future__ import annotations

import numpy as np

from .actuator import end_stop, sense_and_command
from .aero import rod_force
from .params import DEFLECTION_LIMIT_RAD, P_AP, P_B, P_CHD, P_E, P_L, P_PHIN, P_PS, P_R, P_VM, TruthDynamics


def rhs_realistic_reference(
    s: np.ndarray,
    connection: float,
    u: float,
    mass: float,
    gain: float,
    ch_const: float,
    p: np.ndarray,
    truth: TruthDynamics,
    m_rod: float,
    m_surface: float,
    jammed: bool = False,
    leak_factor: float = 1.0,
    supply: float = 1.0,
) -> np.ndarray:
    """Derivative of the eight-state realistic truth.

    .. math::
        \\ddot s_v &= \\omega_v^2 (u - s_v) - 2 \\zeta_v \\omega_v \\dot s_v
            \\quad\\text{(spool; the valve opening is } s_v\\text{)} \\\\
        m_{rod} \\ddot x_1 &= A_p P_s x_3 - B \\dot x_1 - F_f(\\dot x_1)
            + x_4 [k (q - x_1) + c (\\dot q - \\dot x_1)] \\\\
        m_s \\ddot q &= F_{aero}(q) - x_4 [k (q - x_1) + c (\\dot q - \\dot x_1)] \\\\
        \\tau \\dot z &= x_1 - z \\quad\\text{(sensor demodulator)}

    with a rigid attachment (off) ``M(t) x1'' = A_p P_s x3 - B x1' - F_f + x4 F_aero(x1)`` as in
    eq. (14), and ``x3`` as in eq. (14) with the valve opening in place of ``u``.

    Parameters
    ----------
    s : ndarray, shape (8,)
        State (see the module docstring).
    connection : float
        x4: 1 connected, 0 disconnected.
    u : float
        Valve command [-] after the fault's effects.
    mass : float
        Moving mass with a rigid attachment [kg] (the fault's effects; unused when compliant).
    gain, ch_const : float
        Aerodynamic load terms of :func:`fddbench.plant.aero.load_terms`.
    p : ndarray
        Plant vector (:meth:`PlantParams.vector`).
    truth : TruthDynamics
        Which effects are on, and their values.
    m_rod, m_surface : float
        Rod mass and the surface's mass reflected to the rod [kg] (compliant attachment).
    jammed, leak_factor, supply
        As in :func:`fddbench.plant.actuator.rhs_reference`.
    """
    x1, x2, x3, sp, sv, q1, q2, z = s
    if jammed:
        x2 = 0.0
    valve, fr, at, lv = truth.servo_valve, truth.friction, truth.attachment, truth.lvdt
    d = np.zeros(8)
    if valve.enabled:
        w = 2.0 * np.pi * valve.bandwidth_hz
        opening = sp
        d[3] = sv
        d[4] = w**2 * (u - sp) - 2.0 * valve.damping * w * sv
    else:
        opening = u
    friction = 0.0
    if fr.enabled:
        stribeck = np.exp(-((x2 / fr.stribeck_velocity_m_s) ** 2)) if fr.stribeck_velocity_m_s > 0 else 0.0
        level = fr.coulomb_n + (fr.stiction_n - fr.coulomb_n) * stribeck
        friction = level * x2 / np.sqrt(x2**2 + fr.smoothing_velocity_m_s**2) + fr.viscous_n_s_m * x2
    hydraulic = p[P_AP] * p[P_PS] * x3 - p[P_B] * x2 - friction
    if at.enabled:
        link = connection * (at.stiffness_n_m * (q1 - x1) + at.damping_n_s_m * (q2 - x2))
        accel = (hydraulic + link) / m_rod
        d[5] = q2
        d[6] = (rod_force(q1, gain, ch_const, p[P_CHD], p[P_R]) - link) / m_surface
    else:
        accel = (hydraulic + connection * rod_force(x1, gain, ch_const, p[P_CHD], p[P_R])) / mass
    flow = p[P_PHIN] / p[P_AP] * np.sqrt(max(0.0, supply - np.sign(opening) * x3)) * opening
    compressibility = 2.0 * p[P_E] * p[P_VM] / (p[P_VM] ** 2 - (p[P_AP] * x1) ** 2) * p[P_AP] / p[P_PS]
    d[2] = compressibility * (flow - leak_factor * p[P_L] * x3 - x2)
    if lv.enabled and lv.lag_s > 0.0:
        d[7] = (x1 - z) / lv.lag_s
    if not jammed:
        d[0] = x2
        d[1] = accel
    return d


def lvdt_reading(position: float, truth: TruthDynamics, stroke_m: float) -> float:
    """The sensor's reading of ``position`` (before noise, fault bias and quantisation)."""
    lv = truth.lvdt
    if not lv.enabled:
        return position
    return lv.offset_m + (1.0 + lv.gain_error) * (position + lv.nonlinearity * position**3 / stroke_m**2)


def simulate_realistic_reference(
    s0: np.ndarray,
    n_sub: int,
    h: float,
    x_cmd: np.ndarray,
    noise: np.ndarray,
    quant_step: float,
    K: float,
    effects: dict[str, np.ndarray],
    gain: np.ndarray,
    ch_const: np.ndarray,
    p: np.ndarray,
    truth: TruthDynamics,
    m_rod: float,
    m_surface: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop realistic truth, the oracle of ``realistic.simulate_realistic``.

    As :func:`fddbench.plant.actuator.simulate_reference`, with the sensor reading
    :func:`lvdt_reading` of the demodulated position (``z``, or ``x1`` without a lag), the spool
    at its travel limit held there, and the surface at the deflection limit stopped like the rod.
    Returns ``(X, y, u, u_valve, H)`` with ``H`` the five hidden states per sample.
    """
    n = len(x_cmd)
    X, H = np.empty((n, 4)), np.empty((n, 5))
    y, u, ua = np.empty(n), np.empty(n), np.empty(n)
    s = np.array(s0, dtype=float)
    stop = p[P_R] * np.sin(DEFLECTION_LIMIT_RAD)
    stroke = stop
    lag = truth.lvdt.enabled and truth.lvdt.lag_s > 0.0
    for k in range(n):
        conn = effects["connection"][k]
        X[k] = (s[0], s[1], s[2], conn)
        H[k] = s[3:]
        reading = lvdt_reading(s[7] if lag else s[0], truth, stroke)
        uk = sense_and_command(k, reading, y, u, ua, x_cmd, noise, quant_step, K, effects)
        jammed = bool(effects["jammed"][k])
        args = (conn, uk, effects["mass"][k], gain[k], ch_const[k], p, truth, m_rod, m_surface, jammed,
                effects["leak_factor"][k], effects["supply"][k])  # fmt: skip
        for _ in range(n_sub):
            k1 = rhs_realistic_reference(s, *args)
            k2 = rhs_realistic_reference(s + 0.5 * h * k1, *args)
            k3 = rhs_realistic_reference(s + 0.5 * h * k2, *args)
            k4 = rhs_realistic_reference(s + h * k3, *args)
            s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if jammed:
                s[1] = 0.0
            s[0], s[1] = end_stop(s[0], s[1], stop)
            if truth.servo_valve.enabled:
                s[3], s[4] = end_stop(s[3], s[4], truth.servo_valve.spool_limit)
            if truth.attachment.enabled:
                s[5], s[6] = end_stop(s[5], s[6], stop)
            else:
                s[5], s[6] = s[0], s[1]
            if not lag:
                s[7] = s[0]
    return X, y, u, ua, H


def realistic_start(
    x1: float, force: float, stall_force: float, truth: TruthDynamics, connected: bool = True
) -> np.ndarray:
    """At rest at ``x1`` with the chambers balancing the aero ``force`` [N] on the rod.

    With a compliant attachment the spring carries the load: the surface sits ``force / k``
    beyond the rod. Spool closed, sensor state at the rod position.
    """
    at = truth.attachment
    q1 = x1 + force / at.stiffness_n_m if at.enabled and connected else x1
    return np.array([x1, 0.0, -force / stall_force, 0.0, 0.0, q1, 0.0, x1])
