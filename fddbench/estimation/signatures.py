"""Fault signatures predicted through the nominal model, and their fit to a window of data.

A bank of hypotheses, one per kind of the fault catalogue, each a model of the measured rod
position over a window ``[c, k]`` that starts at an estimated change time ``c``:

=================  ==========================================================  ==========
hypothesis         predicted rod measurement over the window                    parameters
=================  ==========================================================  ==========
none               nominal model driven by the measured valve command ``u``     0
sensor-bias        nominal prediction + ``b``                                   1
sensor-drift       nominal prediction + ``r (t - t_c)``                         1
sensor-stuck       nominal prediction up to ``s``, then the reading at ``s``    1
jamming            a constant (the rod does not move)                           1
runaway            nominal model driven by ``u = +-1`` instead of ``u``         1
oscillation        nominal prediction + ``a sin(2 pi f t) + b cos(2 pi f t)``   3
leakage            nominal model with the leakage ``L`` times a factor          1
pressure-loss      nominal model with the supply pressure a fraction of Ps      1
disconnection      nominal model with ``x4 = 0`` and the rod's mass only        0
=================  ==========================================================  ==========

Every prediction starts from the state a filter estimated at ``c`` and runs open loop: the
valve command the flight computer actually sent is known, so the loop need not be simulated.
Parameters with a closed form (offsets, rates, sinusoid coefficients) are least-squares fits;
the others are searched on a grid. With unknown noise level, the generalised likelihood of
hypothesis ``h`` on ``n`` samples is ``-n/2 log(RSS_h / n)``; the bank scores each by the
Bayesian information criterion ``n log RSS_h + p_h log n`` (lower is better) so that a
hypothesis with more parameters has to explain more. :func:`bank_scores` returns them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..aot import kernel

#: The hypotheses of the bank, in the order of :func:`bank_scores`' output.
HYPOTHESES = (
    "none",
    "sensor-bias",
    "sensor-drift",
    "sensor-stuck",
    "jamming",
    "runaway",
    "oscillation",
    "leakage",
    "pressure-loss",
    "disconnection",
)


def predict_rod(
    x1: float,
    x2: float,
    x3: float,
    u: np.ndarray,
    gain: np.ndarray,
    ch_const: np.ndarray,
    p: np.ndarray,
    mass: float,
    x4: float,
    leak_factor: float,
    supply: float,
    n_sub: int,
    h: float,
) -> np.ndarray:
    """Rod position at each sample of the window, open loop from ``(x1, x2, x3)``: the kernel
    :func:`fddbench.estimation.signature_kernels.predict_rod` (which documents its arguments),
    through :mod:`fddbench.aot`, so that a sandbox child uses its compiled copy without numba."""
    return kernel("predict_rod")(x1, x2, x3, u, gain, ch_const, p, mass, x4, leak_factor, supply, n_sub, h)


@dataclass(frozen=True)
class BankGrid:
    """The grids of the parameters without a closed form.

    Attributes
    ----------
    leak_factors : tuple of float
        Multiples of the nominal leakage tried by ``leakage``.
    supply_fractions : tuple of float
        Fractions of the nominal supply pressure tried by ``pressure-loss``.
    frequencies_hz : tuple of float
        Frequencies tried by ``oscillation``.
    substeps : int
        RK4 substeps per sample of the predictions (the disconnected rod, 50 times lighter, is
        integrated with 8 times as many).
    """

    leak_factors: tuple[float, ...]
    supply_fractions: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    substeps: int = 4


def _sinusoid_rss(r: np.ndarray, t: np.ndarray, freqs: np.ndarray) -> tuple[float, float]:
    """Smallest residual of ``r`` minus one sinusoid over ``freqs``: alone, and with a constant.

    The sines and cosines of the grid are computed once for both fits.
    """
    s0 = np.sin(2.0 * np.pi * np.outer(t, freqs))
    c0 = np.cos(2.0 * np.pi * np.outer(t, freqs))

    def fit(rr: np.ndarray, s: np.ndarray, c: np.ndarray) -> float:  # a 2 x 2 solve per frequency
        ss, cc, sc = (s * s).sum(axis=0), (c * c).sum(axis=0), (s * c).sum(axis=0)
        sr, cr = s.T @ rr, c.T @ rr
        det = ss * cc - sc * sc
        ok = det > 1e-12 * np.maximum(ss * cc, 1e-300)
        explained = np.where(
            ok, (cc * sr * sr - 2.0 * sc * sr * cr + ss * cr * cr) / np.where(ok, det, 1.0), 0.0
        )
        return float(max(rr @ rr - explained.max(), 0.0))

    # With the constant: the constant projected out of the residual and of every column.
    return fit(r, s0, c0), fit(r - r.mean(), s0 - s0.mean(axis=0), c0 - c0.mean(axis=0))


def bank_rss(
    y: np.ndarray,
    t: np.ndarray,
    u: np.ndarray,
    gain: np.ndarray,
    ch_const: np.ndarray,
    x0: np.ndarray,
    plant: np.ndarray,
    mass: float,
    rod_mass: float,
    sample_period_s: float,
    grid: BankGrid,
) -> tuple[dict[str, tuple[float, int]], float]:
    """Residual sum of squares and parameter count of every hypothesis on one window.

    Parameters
    ----------
    y, t, u, gain, ch_const : ndarray, shape (n,)
        The window's measurements, times from its start [s], valve commands and load terms.
    x0 : ndarray, shape (>= 3,)
        Rod position, velocity and pressure difference at the window's start.
    plant : ndarray
        Nominal plant vector (:attr:`fddbench.detector.NominalModel.vector`).
    mass, rod_mass : float
        Nominal moving mass, and the rod's alone [kg].
    sample_period_s : float
        Sample period [s].
    grid : BankGrid
        Grids of the searched parameters.

    Returns
    -------
    rss : dict
        Hypothesis -> (residual sum of squares [m^2], number of fitted parameters).
    oscillation_with_offset : float
        The residual of a sinusoid plus a constant on the nominal prediction's residual.
    """
    n = y.size
    ns = grid.substeps
    x1, x2, x3 = float(x0[0]), float(x0[1]), float(x0[2])

    def pred(uu: np.ndarray = u, m: float = mass, x4: float = 1.0, leak: float = 1.0, sup: float = 1.0,
             sub: int = ns) -> np.ndarray:  # fmt: skip
        return predict_rod(
            x1, x2, x3, uu, gain, ch_const, plant, m, x4, leak, sup, sub, sample_period_s / sub
        )

    def off(p: np.ndarray) -> float:
        e = y - p
        return float(e @ e) if np.all(np.isfinite(e)) else math.inf

    base = pred()
    r = y - base
    oscillation, oscillation_with_offset = _sinusoid_rss(r, t, np.asarray(grid.frequencies_hz, dtype=float))
    bias = r - r.mean()  # the least-squares offset and rate (t starts at 0) in closed form
    drift = r - (r @ t) / (t @ t) * t
    out: dict[str, tuple[float, int]] = {
        "none": (off(base), 0),
        "sensor-bias": (float(bias @ bias), 1),
        "sensor-drift": (float(drift @ drift), 1),
        "sensor-stuck": (_stuck_rss(y, r), 1),
        "jamming": (float(((y - y.mean()) ** 2).sum()), 1),
        "runaway": (min(off(pred(uu=np.full(n, s))) for s in (-1.0, 1.0)), 1),
        "oscillation": (oscillation, 3),
        "leakage": (min(off(pred(leak=f)) for f in grid.leak_factors), 1),
        "pressure-loss": (min(off(pred(sup=f)) for f in grid.supply_fractions), 1),
        "disconnection": (off(pred(m=rod_mass, x4=0.0, sub=8 * ns)), 0),
    }
    return out, oscillation_with_offset


def _stuck_rss(y: np.ndarray, r: np.ndarray) -> float:
    """A sensor that repeats its reading from ``s`` on: the nominal residual before ``s``, 0 after.

    ``s`` is the start of the window's last run of identical readings (a frozen sensor repeats
    its value bit for bit); without such a run (3 samples or more) the reading is frozen at the
    window's start.
    """
    same = np.flatnonzero(np.diff(y) != 0.0)
    s = 0 if same.size == 0 else int(same[-1]) + 1
    if y.size - s < 3:
        return float(((y - y[0]) ** 2).sum())
    return float(r[:s] @ r[:s])


def bank_scores(rss: dict[str, tuple[float, int]], n: int, measurement_variance: float) -> dict[str, float]:
    """BIC of each hypothesis: ``n log(max(RSS, floor)) + p log n`` (lower is better).

    ``floor`` (a thousandth of the sensor's noise energy over the window) keeps an exact fit (a
    frozen sensor) finite; a hypothesis whose prediction blew up scores +inf.
    """
    floor = n * measurement_variance * 1e-3
    return {
        k: (math.inf if not math.isfinite(v) else n * math.log(max(v, floor)) + p * math.log(n))
        for k, (v, p) in rss.items()
    }
