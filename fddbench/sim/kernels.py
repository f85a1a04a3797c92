"""Compiled (numba) kernels of the flight environment: first-order recursions (turbulence, lags)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def first_order_recursion(a, b, x, y0, delay):
    """``y_k = a y_(k-1) + b x_(k - delay)`` for k >= 1, from ``y_0 = y0`` (a Python loop: ~1 ms)."""
    y = np.empty(x.shape[0])
    y[0] = y0
    for k in range(1, x.shape[0]):
        y[k] = a * y[k - 1] + b * x[k - delay]
    return y
