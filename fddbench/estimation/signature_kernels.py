"""The compiled (numba) kernel of the fault signatures (:mod:`fddbench.estimation.signatures`):
the open-loop rod prediction of one hypothesis over a window."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..plant.kernels import rk4_steps


@njit(cache=True, error_model="numpy")
def predict_rod(x1, x2, x3, u, gain, ch_const, p, mass, x4, leak_factor, supply, n_sub, h):
    """Rod position at each sample of the window, open loop from ``(x1, x2, x3)``.

    ``u``, ``gain`` and ``ch_const`` are per sample (held over the sample period ``n_sub h``);
    ``mass``, ``x4``, ``leak_factor`` and ``supply`` are the hypothesis's plant. A prediction
    that leaves the finite numbers (a stiff hypothesis integrated too coarsely) gives inf.
    """
    n = u.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = x1
        x1, x2, x3 = rk4_steps(
            x1, x2, x3, x4, n_sub, h, u[k], mass, gain[k], ch_const[k], p, False, leak_factor, supply
        )
    return out
