"""Steady-state Kalman predictor on a linearised model: compiled loop and numpy reference."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def linear_predictor(Ad, Bd, C, L, y, u, y0, u0):
    """Residuals of ``x[k+1] = Ad x[k] + Bd (u[k] - u0) + L e[k]``, ``e[k] = y[k] - y0 - C x[k]``.

    ``x`` is the deviation from the operating point; returns ``e`` (n,).
    """
    n = y.shape[0]
    m = Ad.shape[0]
    x = np.zeros(m)
    xn = np.zeros(m)
    e = np.empty(n)
    for k in range(n):
        yhat = 0.0
        for i in range(m):
            yhat += C[i] * x[i]
        ek = y[k] - y0 - yhat
        e[k] = ek
        du = u[k] - u0
        for i in range(m):
            s = Bd[i] * du + L[i] * ek
            for j in range(m):
                s += Ad[i, j] * x[j]
            xn[i] = s
        for i in range(m):
            x[i] = xn[i]
    return e


def linear_predictor_reference(Ad, Bd, C, L, y, u, y0, u0) -> np.ndarray:
    """Readable oracle of :func:`linear_predictor`."""
    x = np.zeros(Ad.shape[0])
    e = np.empty(len(y))
    for k in range(len(y)):
        e[k] = y[k] - y0 - C @ x
        x = Ad @ x + Bd * (u[k] - u0) + L * e[k]
    return e


def windowed_mean(values: np.ndarray, n: int) -> np.ndarray:
    """Causal moving mean over the last ``n`` samples (fewer at the start)."""
    c = np.cumsum(np.concatenate([[0.0], values]))
    k = np.arange(1, len(values) + 1)
    lo = np.maximum(0, k - n)
    return (c[k] - c[lo]) / (k - lo)
