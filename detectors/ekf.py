"""``ekf``: the paper's extended Kalman filter on the augmented actuator model (eq. 5-7, 14)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from fddbench.detector import Detector, DetectorOutput, NominalModel, Observations
from fddbench.estimation.filters import (
    AdaptiveSettings,
    Implementation,
    QUnits,
    filter_tuning_problem,
    run_augmented_filter,
    run_augmented_filters,
)


@dataclass(frozen=True)
class EKFTuning:
    """Tuning of the EKF.

    Attributes
    ----------
    q : tuple of 4 floats
        Diagonal of Q in (state unit / s)^2 of the states named by ``q_units``; per sample
        ``Qd = Q Ts^2``. Default: the paper's printed Q_EKF read in SI units (the ``paper-si``
        tuning); calibrations we tried did not beat it (see ``detectors/README.md``).
    q_units : {'si', 'normalised'}
        ``si``: Q is for x in SI units (m, m/s, -, -). ``normalised``: Q is for
        ``(x1 / stroke, x2 / v_max, x3, x4)``, the rod's half stroke ``r sin(25 deg)`` and its
        no-load speed ``phi_n / Ap`` of the nominal model, so ``Q_si = scale^2 Q``.
    r_scale : float
        R as a multiple of the nominal sensor variance (noise^2 + LSB^2 / 12).
    p0 : tuple of 4 floats
        Diagonal of the initial covariance P(0) (m^2, (m/s)^2, -, -).
    substeps : int
        RK4 / Taylor-4 substeps per sample for the prediction (stable for >= 4 at 100 Hz).
    epsilon : float
        Fault band: alarm while |x4_hat| < epsilon.
    persistence_s : float
        Time x4_hat must stay in the band before the alarm is raised [s].
    implementation : {'compiled', 'reference'}
        ``compiled`` (numba kernel) or ``reference`` (numpy oracle, slow).
    """

    q: tuple[float, float, float, float] = (1e-5, 1e-3, 1e-3, 100.0)
    q_units: QUnits = "si"
    r_scale: float = 1.0
    p0: tuple[float, float, float, float] = (1e-9, 1e-4, 1e-3, 1e-2)
    substeps: int = 10
    epsilon: float = 0.02
    persistence_s: float = 0.0
    implementation: Implementation = "compiled"

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        return filter_tuning_problem(self)


class EKF(Detector):
    """EKF estimating x4; fault declared while x4_hat is inside [-epsilon, epsilon]."""

    id = "ekf"
    summary = "EKF on the augmented 4-state actuator model; fault when x4_hat in [-eps, eps]"
    Tuning = EKFTuning
    batches = True

    def adaptation(self, sample_period_s: float) -> AdaptiveSettings:
        """Adaptation settings for the kernel: none for the plain EKF."""
        return AdaptiveSettings(enabled=False)

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Filter the whole trial (causal: sample k uses samples 0..k only)."""
        adaptive = self.adaptation(model.sample_period_s)
        return run_augmented_filter(observations, model, adaptive=adaptive, **self._settings())

    def run_batch(
        self, observations: Sequence[Observations], models: Sequence[NominalModel]
    ) -> list[DetectorOutput]:
        """Filter several trials in lockstep; each output is :meth:`run`'s, bit for bit."""
        adaptive = [self.adaptation(m.sample_period_s) for m in models]
        return run_augmented_filters(observations, models, adaptive=adaptive, **self._settings())

    def _settings(self) -> dict[str, Any]:
        # The filter's settings from the tuning, for one trial or a batch alike.
        t = self.tuning
        return {
            "q": t.q,
            "q_units": t.q_units,
            "r_scale": t.r_scale,
            "p0": t.p0,
            "substeps": t.substeps,
            "epsilon": t.epsilon,
            "persistence_s": t.persistence_s,
            "implementation": t.implementation,
        }
