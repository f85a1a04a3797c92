"""``ukf``: an unscented Kalman filter on the augmented actuator model, compiled like the EKF.

The same augmented 4-state model, process noise (``Qd = diag(Q) Ts^2``), measurement noise,
initial state and band decision as ``ekf`` (alarm while ``|x4_hat| < epsilon``); the prediction
propagates Merwe scaled sigma points through the filters' RK4 step instead of linearising
(:mod:`fddbench.estimation.unscented`). Its filter is the one of the filterpy example in
``examples/ukf-filterpy``, bit for bit up to rounding (the tests compare x4 within 1e-6), at a
fraction of its cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fddbench.detector import (
    Detector,
    DetectorOutput,
    NominalModel,
    Observations,
    band_alarm,
    band_indicator,
    initial_state,
)
from fddbench.estimation.filters import QUnits, filter_tuning_problem, q_in_si, run_unscented


@dataclass(frozen=True)
class UKFTuning:
    """Tuning of the UKF.

    Attributes
    ----------
    q : tuple of 4 floats
        Diagonal of Q in (state unit / s)^2 of the states named by ``q_units``; per sample
        ``Qd = Q Ts^2``, as the EKF (default: the EKF's).
    q_units : {'si', 'normalised'}
        As the EKF's.
    r_scale : float
        R as a multiple of the nominal sensor variance.
    p0 : tuple of 4 floats
        Diagonal of the initial covariance.
    alpha, beta, kappa : float
        Merwe's scaled sigma points: spread, prior knowledge (2: Gaussian), secondary scaling.
    substeps : int
        RK4 substeps of each sigma point's prediction.
    epsilon : float
        Fault band: alarm while |x4_hat| < epsilon.
    persistence_s : float
        Time x4_hat must stay in the band before the alarm is raised [s].
    """

    q: tuple[float, float, float, float] = (1e-5, 1e-3, 1e-3, 100.0)
    q_units: QUnits = "si"
    r_scale: float = 1.0
    p0: tuple[float, float, float, float] = (1e-9, 1e-4, 1e-3, 1e-2)
    alpha: float = 0.1
    beta: float = 2.0
    kappa: float = 0.0
    substeps: int = 10
    epsilon: float = 0.02
    persistence_s: float = 0.0

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        problem = filter_tuning_problem(self)  # the EKF's noise, start and band settings
        if problem:
            return problem
        if self.alpha <= 0 or self.alpha > 1:
            return "alpha", "must be in (0, 1]"
        if 4 + self.kappa <= 0:
            return "kappa", "must be > -4 (n + kappa > 0)"
        return None


class UKF(Detector):
    """UKF estimating x4; fault declared while x4_hat is inside [-epsilon, epsilon]."""

    id = "ukf"
    summary = (
        "unscented Kalman filter on the augmented 4-state actuator model; fault when x4_hat in [-eps, eps]"
    )
    Tuning = UKFTuning

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Filter the whole trial (causal: sample k uses samples 0..k only)."""
        t = self.tuning
        Ts = model.sample_period_s
        X, Pd, innov, S = run_unscented(
            np.ascontiguousarray(observations.y, dtype=float),
            np.ascontiguousarray(observations.u, dtype=float),
            np.ascontiguousarray(model.gain, dtype=float),
            np.ascontiguousarray(model.ch_const, dtype=float),
            model.vector,
            model.plant.actuator.M,
            Ts,
            int(t.substeps),
            np.diag(q_in_si(t.q, t.q_units, model) * Ts**2),
            t.r_scale * model.measurement_variance,
            initial_state(observations, model),
            np.diag(np.array(t.p0, dtype=float)),
            float(t.alpha),
            float(t.beta),
            float(t.kappa),
        )
        x4 = X[:, 3]
        return DetectorOutput(
            alarm=band_alarm(x4, t.epsilon, t.persistence_s, Ts),
            indicator=band_indicator(x4),
            threshold=-t.epsilon,
            estimate=x4.copy(),
            variance=Pd[:, 3].copy(),
            states=X,
            state_variances=Pd,
            traces={"innovation": innov, "innovation_variance": S},
        )
