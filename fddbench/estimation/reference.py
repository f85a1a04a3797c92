"""Readable numpy reference of the EKF / A-EKF, the test oracle of :mod:`.kernels`.

Written with whole-matrix numpy for clarity. The compiled version must agree with it to 1e-9
relative over a whole trial.
"""

from __future__ import annotations

import numpy as np

from ..plant.actuator import rhs_reference
from ..plant.params import DEFLECTION_LIMIT_RAD, P_AP, P_B, P_CHD, P_E, P_L, P_PHIN, P_PS, P_R, P_VM
from .bounds import X3_MAX, X4_MAX, X4_MIN


def jacobian_reference(
    x: np.ndarray, u: float, mass: float, gain: float, ch: float, p: np.ndarray
) -> np.ndarray:
    """Jacobian d f / d x of eq. (14) (4 x 4), nominal model with x4 as a state.

    With s = x1 / r, delta = asin s, F(x1) = gain (ch + C_Hdelta delta) / cos delta:
    dF/dx1 = gain / r (C_Hdelta / cos^2 delta + (ch + C_Hdelta delta) s / cos^3 delta).
    """
    x1, x2, x3, x4 = x
    r, chd = p[P_R], p[P_CHD]
    s = np.clip(x1 / r, -1.0, 1.0)
    delta, cosd = np.arcsin(s), np.sqrt(1.0 - s * s)
    force = gain * (ch + chd * delta) / cosd
    dforce = gain / r * (chd / cosd**2 + (ch + chd * delta) * s / cosd**3)
    ap, ps, vm = p[P_AP], p[P_PS], p[P_VM]
    den = vm**2 - (ap * x1) ** 2
    comp = 2.0 * p[P_E] * vm * ap / ps / den
    dcomp = 2.0 * p[P_E] * vm * ap / ps * 2.0 * ap**2 * x1 / den**2
    sgn = np.sign(u)
    arg = max(1.0 - sgn * x3, 1e-12)
    bracket = p[P_PHIN] / ap * np.sqrt(arg) * u - p[P_L] * x3 - x2
    dflow_dx3 = p[P_PHIN] / ap * u * (-sgn) / (2.0 * np.sqrt(arg))
    F = np.zeros((4, 4))
    F[0, 1] = 1.0
    F[1] = [x4 * dforce / mass, -p[P_B] / mass, ap * ps / mass, force / mass]
    F[2] = [dcomp * bracket, -comp, comp * (dflow_dx3 - p[P_L]), 0.0]
    return F


def taylor4(A: np.ndarray) -> np.ndarray:
    """exp(A) to fourth order: I + A + A^2/2 + A^3/6 + A^4/24."""
    I = np.eye(A.shape[0])
    A2 = A @ A
    A3 = A2 @ A
    return I + A + A2 / 2.0 + A3 / 6.0 + A3 @ A / 24.0


def smoothstep(I: float, gamma0: float, gamma1: float) -> float:
    """mu of eq. (13): 0 below gamma0, 1 above gamma1, C1-smooth cubic in between."""
    s = min(1.0, max(0.0, (I - gamma0) / (gamma1 - gamma0)))
    return s * s * (3.0 - 2.0 * s)


def theta_rate(theta: float, mu: float, rise_s: float, theta1: float, lam: float) -> float:
    """theta' of eq. (11)-(12)."""
    F = theta**2 / rise_s if theta <= theta1 else (theta - 2.0 * theta1) ** 2 / rise_s
    return mu * F + lam * (1.0 - mu) * (1.0 - theta)


def _rk4_model(x, h, u, mass, gain, ch, p):
    def f(z):
        return rhs_reference(z, u, mass, gain, ch, p)

    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def _bound_covariance(P: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Each variance in ``[1e-16 range^2, range^2]`` (see ``kernels._bound_covariance``): a
    variance above its state's range squared scales its row and column down to it, one below
    the floor is reset to the floor with no correlation; a NaN stays."""
    x1_max, x2_max = p[P_R] * np.sin(DEFLECTION_LIMIT_RAD), 2.0 * p[P_PHIN] / p[P_AP]
    top = np.array([2 * x1_max, 2 * x2_max, 2 * X3_MAX, X4_MAX - X4_MIN]) ** 2
    P = P.copy()
    for i in range(4):
        if P[i, i] > top[i]:
            s = np.sqrt(top[i] / P[i, i])
            P[i, :] *= s
            P[:, i] *= s
        elif P[i, i] < 1e-16 * top[i]:
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = 1e-16 * top[i]
    return P


def filter_reference(
    y, u, gain, ch, p, mass, Ts, n_sub, q, R, x0, P0, adaptive, window_n, rise_s, theta1, lam, gamma0, gamma1,
    innovation_kind, baseline_n=0, fault_only=False, pred_sub=10, pred_restart=1,
):  # fmt: skip
    """EKF (``adaptive = False``) or A-EKF over a trial; same outputs as ``kernels.run_filter``.

    Returns ``(X, Pdiag, innovation, S, theta, I, I_compared)``: posterior states and variances
    at every sample, the a-priori residual and its variance, theta, the innovation integral of
    eq. (10) and the value compared with gamma0 / gamma1 (I itself, or I over its baseline).
    """
    n = len(y)
    h = Ts / n_sub
    X = np.zeros((n, 4))
    Pd = np.zeros((n, 4))
    innov, S_out, theta_out, I_out, I_cmp = np.zeros(n), np.zeros(n), np.ones(n), np.zeros(n), np.zeros(n)
    x, P = np.array(x0, dtype=float), np.array(P0, dtype=float)
    H = np.array([1.0, 0.0, 0.0, 0.0])
    theta = 1.0
    for k in range(n):
        if k > 0:
            j = k - 1
            Phi = np.eye(4)
            for _ in range(n_sub):
                Phi = taylor4(jacobian_reference(x, u[j], mass, gain[j], ch[j], p) * h) @ Phi
                x = _rk4_model(x, h, u[j], mass, gain[j], ch[j], p)
            Delta = np.diag([1.0, 1.0, 1.0, theta])
            Qd = theta * Delta @ np.diag(q) @ Delta * Ts**2
            if fault_only:
                # The paper's reading of eq. (16): only the fault state's covariance adapts.
                Qd[:3, :3] = np.diag(q[:3]) * Ts**2
            P = _bound_covariance(Phi @ P @ Phi.T + Qd, p)
        e = y[k] - H @ x
        S = H @ P @ H + R
        K = P @ H / S
        x = x + K * e
        # Projection on the physical domain (see kernels._project).
        x1_max, x2_max = p[P_R] * np.sin(DEFLECTION_LIMIT_RAD), 2.0 * p[P_PHIN] / p[P_AP]
        x = np.clip(x, [-x1_max, -x2_max, -X3_MAX, X4_MIN], [x1_max, x2_max, X3_MAX, X4_MAX])
        IKH = np.eye(4) - np.outer(K, H)
        P = _bound_covariance(IKH @ P @ IKH.T + np.outer(K, K) * R, p)
        X[k], Pd[k], innov[k], S_out[k] = x, np.diag(P), e, S
        if adaptive:
            if innovation_kind == 0:
                lo = max(0, k - window_n + 1)
                I = float(np.sum(innov[lo : k + 1] ** 2) * Ts)
            elif k >= window_n:
                # The open-loop prediction restarts from the estimate one window back every
                # pred_restart samples; in between, the last one runs on. I sums the squared
                # residuals of that one prediction over the window's samples.
                start = k - window_n - (k - window_n) % pred_restart
                z = X[start].copy()
                d2 = np.zeros(k + 1)
                for m in range(start, k):
                    for _ in range(pred_sub):
                        z = _rk4_model(z, Ts / pred_sub, u[m], mass, gain[m], ch[m], p)
                        zmax = [p[P_R] * np.sin(DEFLECTION_LIMIT_RAD), 2.0 * p[P_PHIN] / p[P_AP], X3_MAX]
                        z[:3] = np.clip(z[:3], [-v for v in zmax], zmax)
                    d2[m + 1] = (y[m + 1] - z[0]) ** 2 * Ts
                I = 0.0
                for m in range(k - window_n + 1, k + 1):
                    I += d2[m]
            else:
                I = 0.0
            I_out[k] = I
            if baseline_n > 0:
                # Relative to the mean innovation over the baseline ending one window earlier.
                hi = k - window_n
                lo = max(window_n, hi - baseline_n + 1)
                enough = hi - lo + 1 >= max(1, baseline_n // 4)
                mean = float(np.mean(I_out[lo : hi + 1])) if enough else 0.0
                I = I / mean if mean > 0.0 else 0.0
            I_cmp[k] = I
            mu = smoothstep(I, gamma0, gamma1)
            hs = Ts / 4.0
            for _ in range(4):
                a = theta_rate(theta, mu, rise_s, theta1, lam)
                b = theta_rate(theta + 0.5 * hs * a, mu, rise_s, theta1, lam)
                c = theta_rate(theta + 0.5 * hs * b, mu, rise_s, theta1, lam)
                d = theta_rate(theta + hs * c, mu, rise_s, theta1, lam)
                theta = min(2.0 * theta1, max(1.0, theta + hs / 6.0 * (a + 2 * b + 2 * c + d)))
        theta_out[k] = theta
    return X, Pd, innov, S_out, theta_out, I_out, I_cmp
