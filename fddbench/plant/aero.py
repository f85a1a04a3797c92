"""Aerodynamic hinge moment of eq. (3)-(4) and the rod force it produces."""

from __future__ import annotations

from typing import Any

import numpy as np

from .params import AeroParams


def load_terms(
    qbar: np.ndarray,
    alpha: np.ndarray,
    p: np.ndarray,
    V: np.ndarray,
    aero: AeroParams,
    r: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Split the rod force into per-sample terms that do not depend on the rod position.

    With delta = asin(x1 / r) the rod force is

    .. math:: F_{aero} = \\frac{\\bar q S_a c_a}{r \\cos\\delta}
              \\left(C_{H_0} - C_{H_\\alpha}(\\alpha - y_m p / V) + C_{H_\\delta}\\delta\\right)

    (eq. 4 with ``2 y_m / b * p b / (2 V) = y_m p / V``, left-aileron sign). This returns
    ``gain = qbar S_a c_a / r`` [N] and ``ch_const = C_H0 - C_Halpha (alpha - y_m p / V)`` [-].

    Parameters
    ----------
    qbar, alpha, p, V : ndarray
        Dynamic pressure [Pa], angle of attack [rad], roll rate [rad/s], true airspeed [m/s].
    aero : AeroParams
        Hinge-moment coefficients, ``C_H0`` resolved.
    r : float
        Lever arm rod -> hinge [m].

    Returns
    -------
    gain, ch_const : ndarray
    """
    if aero.C_H0 is None:
        raise ValueError("C_H0 must be calibrated before computing loads")
    return hinge_terms(qbar, alpha, p, V, aero.S_a, aero.c_a, aero.C_H0, aero.C_Halpha, aero.y_m, r)


def hinge_terms(
    qbar: Any, alpha: Any, p: Any, V: Any, S_a: Any, c_a: Any, C_H0: Any, C_Halpha: Any, y_m: Any, r: Any
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`load_terms` from the coefficients themselves: scalars, or columns that broadcast
    along the samples of several runs (one row each), with the same operations in the same
    order, so each run's terms are the same bit for bit either way. Both terms are returned in
    the shape of all the inputs broadcast together (new, writeable arrays)."""
    gain = np.asarray(qbar, dtype=float) * S_a * c_a / r
    ch_const = C_H0 - C_Halpha * (
        np.asarray(alpha, dtype=float) - y_m * np.asarray(p, dtype=float) / np.asarray(V)
    )
    shape = np.broadcast_shapes(np.shape(gain), np.shape(ch_const))
    return _full(gain, shape), _full(ch_const, shape)


def _full(a: Any, shape: tuple[int, ...]) -> Any:
    """``a`` (the result of arithmetic: a new array or scalar) in ``shape``, as float64."""
    if np.shape(a) == shape and np.asarray(a).dtype == np.float64:
        return a
    out = np.empty(shape)
    out[...] = a
    return out


def rod_force(
    x1: np.ndarray | float,
    gain: np.ndarray | float,
    ch_const: np.ndarray | float,
    C_Hdelta: float,
    r: float,
) -> np.ndarray:
    """Aerodynamic force on the rod [N] for rod position ``x1`` [m] (readable reference).

    Parameters
    ----------
    x1 : array_like
        Rod position [m]; the deflection is ``asin(x1 / r)``.
    gain, ch_const : array_like
        Terms from :func:`load_terms`.
    C_Hdelta : float
        Hinge-moment slope with deflection [1/rad].
    r : float
        Lever arm [m].
    """
    delta = np.arcsin(np.clip(np.asarray(x1, dtype=float) / r, -1.0, 1.0))
    return gain * (ch_const + C_Hdelta * delta) / np.cos(delta)
