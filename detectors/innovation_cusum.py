"""``innovation-cusum``: a two-sided CUSUM (Page) on the EKF's normalised innovations.

The standard model-based change detector (Basseville & Nikiforov, *Detection of Abrupt
Changes*, 1993, sec. 2.2): a Kalman filter on the nominal model whitens the measurements, and
any fault that makes the measurements disagree with the model (a runaway, a sensor offset, an
oscillation, a disconnection) moves the normalised innovation ``z_k = e_k / sqrt(S_k)`` away
from zero mean and unit variance. Two cumulative sums catch a shift either way::

    g+_k = max(0, g+_k-1 + z_k - drift)        g-_k = max(0, g-_k-1 - z_k - drift)

and the alarm is raised while ``max(g+, g-) > threshold``. ``drift`` is half the smallest
shift (in units of sigma) worth detecting; ``threshold`` sets the false-alarm rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fddbench.detector import (
    Detector,
    DetectorOutput,
    NominalModel,
    Observations,
    persistence_samples,
    persistent,
)
from fddbench.estimation.filters import AdaptiveSettings, QUnits, run_augmented_filter

from .ekf import EKFTuning

#: Normalised innovation assigned to samples after the filter diverged.
DIVERGED_Z = 1e3


def page_cusum(z: np.ndarray, drift: float) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower CUSUM statistics of ``z`` (both >= 0), as in the module docstring."""
    up, down = np.empty(z.size), np.empty(z.size)
    gu = gd = 0.0
    for k, zk in enumerate(z):
        gu = max(0.0, gu + zk - drift)
        gd = max(0.0, gd - zk - drift)
        up[k], down[k] = gu, gd
    return up, down


@dataclass(frozen=True)
class InnovationCusumTuning:
    """Tuning of the innovation CUSUM.

    Attributes
    ----------
    q : tuple of 4 floats
        The EKF's Q diagonal (``q_units``), as for ``ekf``; default the EKF with the A-EKF's base
        Q in SI units, whose rigid x4 leaves the fault in the innovations instead of absorbing it.
    q_units : {'si', 'normalised'}
        ``si`` or ``normalised`` (see ``ekf``).
    r_scale : float
        R as a multiple of the nominal sensor variance.
    drift : float
        CUSUM drift in units of the innovation's sigma (half the smallest shift to detect).
    threshold : float
        Alarm threshold on ``max(g+, g-)``. Default 15: on 20 runs of ``addsafe-nominal``
        (seed 11) the fault-free maximum of the statistic was 7.3 (median 2.1).
    persistence_s : float
        Time the statistic must stay above the threshold [s].
    warmup_s : float
        Initial time with the statistic held at 0 while the filter converges [s].
    """

    q: tuple[float, float, float, float] = (1e-5, 1e-3, 1e-3, 1e-2)
    q_units: QUnits = "si"
    r_scale: float = 1.0
    drift: float = 0.5
    threshold: float = 15.0
    persistence_s: float = 0.0
    warmup_s: float = 1.0

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        if len(self.q) != 4 or any(v < 0 for v in self.q):
            return "q", "needs 4 non-negative entries"
        if self.r_scale <= 0 or self.threshold <= 0 or self.drift < 0:
            return "threshold", "r_scale and threshold must be > 0, drift >= 0"
        if self.persistence_s < 0 or self.warmup_s < 0:
            return "persistence_s", "persistence_s and warmup_s must be >= 0"
        return None


class InnovationCusum(Detector):
    """EKF innovations, normalised, into a two-sided CUSUM; alarm above the threshold."""

    id = "innovation-cusum"
    summary = "two-sided CUSUM (Page) on the EKF's normalised innovations: reacts to any model mismatch"
    Tuning = InnovationCusumTuning

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Filter, normalise the innovations, accumulate (causal: sample k uses 0..k)."""
        c = cusum_on_innovations(observations, model, self.tuning)
        return DetectorOutput(
            alarm=c.alarm, indicator=c.statistic, threshold=self.tuning.threshold, traces=c.traces
        )


@dataclass(frozen=True)
class CusumRun:
    """The EKF and the CUSUM of one trial (:func:`cusum_on_innovations`)."""

    ekf: DetectorOutput
    z: np.ndarray
    up: np.ndarray
    down: np.ndarray
    statistic: np.ndarray
    alarm: np.ndarray

    @property
    def traces(self) -> dict[str, np.ndarray]:
        """The detector's traces: the normalised innovation, both sums and their maximum."""
        return {"normalised_innovation": self.z, "cusum_up": self.up, "cusum_down": self.down,
                "statistic": self.statistic}  # fmt: skip


def normalised_innovations(
    observations: Observations,
    model: NominalModel,
    q: tuple[float, float, float, float],
    q_units: QUnits,
    r_scale: float,
) -> tuple[DetectorOutput, np.ndarray]:
    """The EKF (rigid x4, the ``ekf`` defaults' P0 and substeps) and its normalised innovations.

    Parameters
    ----------
    observations : Observations
        The trial's measurements.
    model : NominalModel
        The nominal model.
    q, q_units, r_scale
        The filter's Q diagonal, its units and R as a multiple of the nominal sensor variance.

    Returns
    -------
    (DetectorOutput, ndarray)
        The filter's output, and ``z_k = e_k / sqrt(S_k)`` (``DIVERGED_Z`` from a divergence on).
    """
    base = EKFTuning()  # the EKF's initial covariance and substeps
    ekf = run_augmented_filter(
        observations, model, q=q, q_units=q_units, r_scale=r_scale,
        p0=base.p0, substeps=base.substeps, epsilon=0.0, persistence_s=0.0,
        adaptive=AdaptiveSettings(enabled=False), allow_divergence=True,
    )  # fmt: skip
    z = ekf.traces["innovation"] / np.sqrt(np.maximum(ekf.traces["innovation_variance"], 1e-300))
    # A filter that blows up has met a plant its model cannot explain (e.g. a rod at its end
    # stop): from there on the innovation counts as a large shift.
    return ekf, np.where(ekf.traces["diverged"] > 0, DIVERGED_Z, z)


def cusum_on_innovations(
    observations: Observations, model: NominalModel, t: InnovationCusumTuning
) -> CusumRun:
    """Run the EKF of tuning ``t``, normalise its innovations and accumulate the two CUSUMs.

    Parameters
    ----------
    observations : Observations
        The trial's measurements.
    model : NominalModel
        The nominal model.
    t : InnovationCusumTuning
        The filter and CUSUM settings.

    Returns
    -------
    CusumRun
        The filter's output, the normalised innovations, both sums, their maximum and the alarm.
    """
    ekf, z = normalised_innovations(observations, model, t.q, t.q_units, t.r_scale)
    z[: min(z.size, round(t.warmup_s / model.sample_period_s))] = 0.0
    up, down = page_cusum(z, t.drift)
    stat = np.maximum(up, down)
    alarm = persistent(stat > t.threshold, persistence_samples(t.persistence_s, model.sample_period_s))
    return CusumRun(ekf=ekf, z=z, up=up, down=down, statistic=stat, alarm=alarm)
