"""``linear-residual``: baseline residual test on the linearised actuator (python-control)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from fddbench.detector import (
    Detector,
    DetectorOutput,
    NominalModel,
    Observations,
    persistence_samples,
    persistent,
)
from fddbench.plant.actuator import rhs_reference
from fddbench.plant.aero import load_terms, rod_force
from fddbench.plant.params import FlightPoint, PlantParams


@dataclass(frozen=True)
class LinearResidualTuning:
    """Tuning of the linearised residual test.

    Attributes
    ----------
    operating_point_m : float
        Rod position of the linearisation [m] (at rest, chambers balancing the nominal load).
    q : tuple of 3 floats
        Process-noise diagonal of the predictor, (state unit / s)^2, per sample ``Q Ts^2``.
    r_scale : float
        R as a multiple of the nominal sensor variance.
    window_s : float
        Window of the normalised residual energy [s].
    threshold : float
        Alarm threshold on the mean of e^2 / S over the window (1 for a matched model).
    persistence_s : float
        Time the statistic must stay above the threshold [s].
    """

    operating_point_m: float = 0.0
    q: tuple[float, float, float] = (1e-5, 1e-3, 1e-3)
    r_scale: float = 1.0
    window_s: float = 0.5
    threshold: float = 3.0
    persistence_s: float = 0.2

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        if len(self.q) != 3 or any(v < 0 for v in self.q):
            return "q", "needs 3 non-negative entries"
        if self.r_scale <= 0 or self.window_s <= 0 or self.threshold <= 0 or self.persistence_s < 0:
            return "threshold", "r_scale, window_s, threshold must be > 0 and persistence_s >= 0"
        return None


@lru_cache(maxsize=64)
def design_predictor(plant: PlantParams, flight: FlightPoint, x1_op: float, Ts: float, q: tuple, R: float):
    """Linearise at rest at ``x1_op``, discretise (ZOH) and design the steady-state predictor.

    Returns ``(Ad, Bd, C, L, S, y0, u0)``: discrete model, predictor gain from ``control.dlqe``,
    innovation variance ``S = C P C^T + R`` and the operating point's output and command.
    Cached: the design depends on the nominal plant only, not on the run.
    """
    import control  # here, not at import: listing detectors stays fast

    a, aero = plant.actuator, plant.aero
    gain, ch = load_terms(
        np.array([flight.qbar]),
        np.array([flight.alpha]),
        np.array([flight.p]),
        np.array([flight.V]),
        aero,
        a.r,
    )
    gain, ch = float(gain[0]), float(ch[0])
    p = plant.vector()
    x3_op = -float(rod_force(x1_op, gain, ch, aero.C_Hdelta, a.r)) / a.stall_force_n
    # Valve command that holds the rod still against the leakage flow at x3_op.
    u_op = a.L * x3_op / (a.phi_n / a.Ap * np.sqrt(max(1e-9, 1.0 - np.sign(x3_op) * x3_op)))

    def updfcn(t, x, u, params):
        return rhs_reference(np.array([x[0], x[1], x[2], 1.0]), float(u[0]), a.M, gain, ch, p)[:3]

    def outfcn(t, x, u, params):
        return np.array([x[0]])

    sys = control.nlsys(updfcn, outfcn, states=3, inputs=1, outputs=1, name="actuator")
    lin = control.linearize(sys, [x1_op, 0.0, x3_op], [u_op])
    dsys = control.c2d(lin, Ts, method="zoh")
    Ad, Bd, C = np.asarray(dsys.A), np.asarray(dsys.B)[:, 0], np.asarray(dsys.C)[0]
    QN = np.diag(np.asarray(q)) * Ts**2
    L, P, _ = control.dlqe(Ad, np.eye(3), C[None, :], QN, np.array([[R]]))
    S = float(C @ P @ C + R)
    return Ad, Bd, C, np.ascontiguousarray(np.asarray(L)[:, 0]), S, x1_op, float(u_op)


class LinearResidual(Detector):
    """Linearised residual baseline: windowed normalised residual energy against a threshold."""

    id = "linear-residual"
    summary = "Linearised actuator + steady-state Kalman predictor (python-control); residual energy test"
    Tuning = LinearResidualTuning

    def design(self, model: NominalModel) -> tuple:
        """(Ad, Bd, C, L, S, y0, u0) of the predictor for ``model``."""
        t = self.tuning
        return design_predictor(
            model.plant,
            model.flight,
            t.operating_point_m,
            model.sample_period_s,
            tuple(t.q),
            t.r_scale * model.measurement_variance,
        )

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Predict, form residuals and test their windowed normalised energy (causal)."""
        from fddbench.estimation.linear import linear_predictor, windowed_mean

        t = self.tuning
        Ad, Bd, C, L, S, y0, u0 = self.design(model)
        e = linear_predictor(
            Ad, Bd, C, L, np.ascontiguousarray(observations.y), np.ascontiguousarray(observations.u), y0, u0
        )
        Ts = model.sample_period_s
        stat = windowed_mean(e * e / S, max(1, round(t.window_s / Ts)))
        alarm = persistent(stat > t.threshold, persistence_samples(t.persistence_s, Ts))
        return DetectorOutput(
            alarm=alarm, indicator=stat, threshold=t.threshold, traces={"residual": e, "statistic": stat}
        )
