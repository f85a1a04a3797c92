"""Readable numpy reference of the actuator model, eq. (14) of the paper.

These functions are the test oracle of the compiled kernels in :mod:`fddbench.plant.kernels`;
they are written for clarity, not speed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .aero import rod_force
from .params import DEFLECTION_LIMIT_RAD, P_AP, P_B, P_CHD, P_E, P_L, P_PHIN, P_PS, P_R, P_VM


def rhs_reference(
    x: np.ndarray,
    u: float,
    mass: float,
    gain: float,
    ch_const: float,
    p: np.ndarray,
    jammed: bool = False,
    leak_factor: float = 1.0,
    supply: float = 1.0,
) -> np.ndarray:
    """Right-hand side of eq. (14): derivative of ``x = (x1, x2, x3, x4)``.

    .. math::
        \\dot x_1 &= x_2 \\\\
        \\dot x_2 &= (A_p P_s x_3 - B x_2 + x_4 F_{aero}(x_1)) / M \\\\
        \\dot x_3 &= \\frac{2 E V_m}{V_m^2 - A_p^2 x_1^2} \\frac{A_p}{P_s}
            \\left(\\frac{\\phi_n}{A_p}\\sqrt{1 - \\mathrm{sign}(u) x_3}\\, u - L x_3 - x_2\\right) \\\\
        \\dot x_4 &= 0

    Parameters
    ----------
    x : ndarray, shape (4,)
        State: rod position [m], rod velocity [m/s], pressure difference / Ps [-], connection [-].
    u : float
        Normalised valve command in [-1, 1].
    mass : float
        Moving mass [kg] (the truth drops it to the rod mass after a disconnection).
    gain, ch_const : float
        Aerodynamic load terms of :func:`fddbench.plant.aero.load_terms`.
    p : ndarray
        Plant vector from :meth:`PlantParams.vector`.
    jammed : bool
        Rod mechanically locked: no motion, the pressure still responds to the valve.
    leak_factor : float
        Multiplies the leakage L (an internal-leakage fault).
    supply : float
        Supply pressure as a fraction of Ps (a pressure-loss fault): the valve's pressure drop
        becomes ``supply - sign(u) x3``.
    """
    x1, x2, x3, x4 = x
    if jammed:
        x2 = 0.0
    force = x4 * rod_force(x1, gain, ch_const, p[P_CHD], p[P_R])
    accel = (p[P_AP] * p[P_PS] * x3 - p[P_B] * x2 + force) / mass
    # Clipped at zero: |x3| > 1 is unphysical but an integrator overshoot must not produce NaN.
    valve_flow = p[P_PHIN] / p[P_AP] * np.sqrt(max(0.0, supply - np.sign(u) * x3)) * u
    compressibility = 2.0 * p[P_E] * p[P_VM] / (p[P_VM] ** 2 - (p[P_AP] * x1) ** 2) * p[P_AP] / p[P_PS]
    dx3 = compressibility * (valve_flow - leak_factor * p[P_L] * x3 - x2)
    if jammed:
        return np.array([0.0, 0.0, dx3, 0.0])
    return np.array([x2, accel, dx3, 0.0])


def rk4_reference(x: np.ndarray, h: float, *args: Any) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of :func:`rhs_reference`."""
    k1 = rhs_reference(x, *args)
    k2 = rhs_reference(x + 0.5 * h * k1, *args)
    k3 = rhs_reference(x + 0.5 * h * k2, *args)
    k4 = rhs_reference(x + h * k3, *args)
    return x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def quantise(v: float, step: float) -> float:
    """Round to the nearest multiple of ``step`` (halves up); ``step <= 0`` means no quantisation."""
    if step <= 0.0:
        return v
    return step * np.floor(v / step + 0.5)


def simulate_reference(
    x0: np.ndarray,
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
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop truth simulation, the readable oracle of ``kernels.simulate_closed_loop``.

    At sample k the computer reads ``y_k = quantise(x1(t_k) + noise_k + y_bias_k)`` and sends
    ``u_k = sat(K (x_cmd_k - y_k))``; the valve receives ``u_k`` as modified downstream by the
    fault effects (offset or override, saturated) and holds it for
    ``n_sub`` RK4 steps of size ``h``; the rod stops at ``+-r sin(25 deg)``. Where ``y_hold_k``
    is set the sensor is stuck and repeats ``y_k-1``; ``leak_factor`` and ``supply`` scale the
    leakage and the supply pressure.

    Returns
    -------
    X : ndarray, shape (n, 4)
        States at the sample times (x4 is the connection in force over the following interval).
    y : ndarray, shape (n,)
        Measured rod position [m].
    u : ndarray, shape (n,)
        The computer's valve command [-] (what a detector sees).
    u_valve : ndarray, shape (n,)
        What the valve received after fault effects [-] (truth).
    """
    n = len(x_cmd)
    X = np.empty((n, 4))
    y = np.empty(n)
    u = np.empty(n)
    ua = np.empty(n)
    x = np.array([x0[0], x0[1], x0[2], 1.0])
    for k in range(n):
        x[3] = effects["connection"][k]
        X[k] = x
        uk = sense_and_command(k, x[0], y, u, ua, x_cmd, noise, quant_step, K, effects)
        args = (
            uk,
            effects["mass"][k],
            gain[k],
            ch_const[k],
            p,
            bool(effects["jammed"][k]),
            effects["leak_factor"][k],
            effects["supply"][k],
        )
        stop = p[P_R] * np.sin(DEFLECTION_LIMIT_RAD)
        for _ in range(n_sub):
            x = rk4_reference(x, h, *args)
            if effects["jammed"][k]:
                x[1] = 0.0
            x[0], x[1] = end_stop(x[0], x[1], stop)
    return X, y, u, ua


def sense_and_command(
    k: int,
    position: float,
    y: np.ndarray,
    u: np.ndarray,
    ua: np.ndarray,
    x_cmd: np.ndarray,
    noise: np.ndarray,
    quant_step: float,
    K: float,
    effects: dict[str, np.ndarray],
) -> float:
    """Sample ``k`` of the sensor and the computer for the sensor's noise-free ``position``:
    fills ``y[k]``, ``u[k]`` and ``ua[k]`` and returns what the valve receives."""
    if effects["y_hold"][k] and k > 0:
        y[k] = y[k - 1]
    else:
        y[k] = quantise(position + noise[k] + effects["y_bias"][k], quant_step)
    u_fcc = K * (x_cmd[k] - y[k])
    u[k] = min(1.0, max(-1.0, u_fcc))
    if np.isnan(effects["u_override"][k]):
        uk = u_fcc + effects["u_offset"][k]
    else:
        uk = effects["u_override"][k]
    ua[k] = uk = min(1.0, max(-1.0, uk))
    return uk


def end_stop(x: float, v: float, limit: float) -> tuple[float, float]:
    """An inelastic stop at ``+-limit``: the position held there, no velocity into it."""
    if abs(x) > limit:
        x = float(np.sign(x)) * limit
        if v * x > 0.0:
            v = 0.0
    return x, v
