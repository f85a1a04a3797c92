"""Elementary functions the plant's kernels compute with basic arithmetic only.

Why not libm: a compiled loop over several trials side by side (:mod:`fddbench.plant.lanes`)
runs one trial per SIMD lane only when its body has no calls, and a vector ``asin`` from a
vector library rounds differently from the scalar one. :func:`asin` is built from ``+``,
``*``, ``/``, ``sqrt`` and selects, each correctly rounded by IEEE 754 at any vector width,
so a trial's numbers are the same bit for bit alone, in a batch, and in the ahead-of-time
copies. Every kernel that needs the deflection uses it (truth and filters alike).

Accuracy, against the platform's libm (``tests/unit/test_lockstep.py``): :func:`asin` at
most 1 ulp for ``|x| <= 0.5``, the rod's whole stroke (``sin 25 deg = 0.423``), and at most
2 ulp on the rest of ``[-1, 1]`` (maximum absolute error 2.3e-16 rad); :func:`exp_neg` at most
1 ulp on ``[0, 40]`` and 0 beyond (where ``exp(-z) < 4.3e-18``).
"""

from __future__ import annotations

import math

import numpy as np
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


_LN2_HI = 6.93147180369123816490e-01  # ln 2 in two parts (Cody and Waite): k ln 2 is exact
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
#: Past this, exp(-z) < 4.3e-18: the result is 0.
EXP_NEG_MAX = 40.0


@njit(cache=True, inline="always", error_model="numpy")
def exp_neg(z):
    """``exp(-z)`` for ``z >= 0`` (a negative ``z`` counts as 0), branch-free.

    ``exp(-z) = 2^-k exp(r)`` with ``k = round(z / ln 2)`` and ``|r| <= ln 2 / 2``; ``exp(r)``
    by its Taylor polynomial of degree 13 (remainder below 4e-18), ``2^-k`` as a product of
    exact powers of two chosen by the bits of ``k``.
    """
    zz = 0.0 if z < 0.0 else (EXP_NEG_MAX if z > EXP_NEG_MAX else z)
    k = np.floor(zz * _INV_LN2 + 0.5)  # a float: a conversion to int would not vectorise
    r = (k * _LN2_HI - zz) + k * _LN2_LO
    p = 1.0 / 6227020800.0
    p = p * r + 1.0 / 479001600.0
    p = p * r + 1.0 / 39916800.0
    p = p * r + 1.0 / 3628800.0
    p = p * r + 1.0 / 362880.0
    p = p * r + 1.0 / 40320.0
    p = p * r + 1.0 / 5040.0
    p = p * r + 1.0 / 720.0
    p = p * r + 1.0 / 120.0
    p = p * r + 1.0 / 24.0
    p = p * r + 1.0 / 6.0
    p = p * r + 0.5
    p = p * r + 1.0
    p = p * r + 1.0
    # k <= 58: six bits, each an exact factor 2^-(2^b) or 1 (written out: no loop, no table).
    scale, k = _bit(k, 0.5, 1.0)
    scale, k = _bit(k, 0.25, scale)
    scale, k = _bit(k, 0.0625, scale)
    scale, k = _bit(k, 0.00390625, scale)
    scale, k = _bit(k, 1.52587890625e-05, scale)
    scale, k = _bit(k, 2.3283064365386963e-10, scale)
    return 0.0 if z > EXP_NEG_MAX else p * scale


@njit(cache=True, inline="always", error_model="numpy")
def _bit(k, factor, scale):
    # ``scale`` times ``factor`` if the lowest bit of the whole number ``k`` is set; ``k / 2``.
    half = np.floor(k * 0.5)
    return scale * (factor if k - 2.0 * half > 0.5 else 1.0), half
