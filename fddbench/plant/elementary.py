"""Elementary functions the plant's kernels compute with basic arithmetic only.

Why not libm: a compiled loop over several trials side by side (:mod:`fddbench.plant.lanes`)
runs one trial per SIMD lane only when its body has no calls, and a vector ``asin`` from a
vector library rounds differently from the scalar one. :func:`asin` is built from ``+``,
``*``, ``/``, ``sqrt`` and selects, each correctly rounded by IEEE 754 at any vector width,
so a trial's numbers are the same bit for bit alone, in a batch, and in the ahead-of-time
copies. Every kernel that needs the deflection uses it (truth and filters alike).

Accuracy, against the platform's libm (``tests/unit/test_elementary.py``, 6 million points):
at most 1 ulp for ``|x| <= 0.5``, the rod's whole stroke (``sin 25 deg = 0.423``), and at most
2 ulp on the rest of ``[-1, 1]``; the maximum absolute error is 2.3e-16 rad.
"""

from __future__ import annotations

import math

from numba import njit

_HALF_PI = 1.5707963267948966

# Rational minimax approximation of (asin(sqrt t) - sqrt t) / (sqrt t)^3 = p(t) / q(t) on
# t in [0, 1/4]: the coefficients of Sun's fdlibm (e_asin.c), freely distributable.
_P0 = 1.66666666666666657415e-01
_P1 = -3.25565818622400915405e-01
_P2 = 2.01212532134862925881e-01
_P3 = -4.00555345006794114027e-02
_P4 = 7.91534994289814532176e-04
_P5 = 3.47933107596021167570e-05
_Q1 = -2.40339491173441421878e00
_Q2 = 2.02094576023350569471e00
_Q3 = -6.88283971605453293030e-01
_Q4 = 7.70381505559019352791e-02


@njit(cache=True, inline="always", error_model="numpy")
def asin(x):
    """Arcsine of ``x`` in ``[-1, 1]``, branch-free (a NaN stays NaN).

    For ``|x| <= 1/2``, ``asin x = x + x t r(t)`` with ``t = x^2``; above, ``asin x = pi/2 -
    2 asin(sqrt((1 - |x|) / 2))`` with the same ``r``. Both halves run through one evaluation
    of ``r``, the half chosen by selects, so the function vectorises.
    """
    a = abs(x)
    small = a <= 0.5
    t = a * a if small else 0.5 * (1.0 - a)
    p = t * (_P0 + t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5)))))
    q = 1.0 + t * (_Q1 + t * (_Q2 + t * (_Q3 + t * _Q4)))
    w = a if small else math.sqrt(t)
    v = w + w * (p / q)
    return math.copysign(v if small else _HALF_PI - 2.0 * v, x)
