"""``cusum``: two-sided CUSUM on the residual of a rod position/velocity observer."""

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


@dataclass(frozen=True)
class CusumTuning:
    """Tuning of the rod-observer CUSUM.

    Attributes
    ----------
    observer_hz : float
        Bandwidth of the observer [Hz] (poles placed at -2 pi f, double).
    drift : float
        CUSUM allowance, in residual standard deviations.
    threshold : float
        CUSUM alarm threshold, in residual standard deviations.
    persistence_s : float
        Time above the threshold before the alarm [s].
    """

    observer_hz: float = 5.0
    drift: float = 1.5
    threshold: float = 60.0
    persistence_s: float = 0.1


class RodObserverCusum(Detector):
    """Observer of x1' = x2 with x2 -> v_max u within a sample; CUSUM on y - y_hat.

    The hydraulic lag (a few ms) is shorter than the 10 ms sample, so the model velocity is the
    valve-limited speed for the held command, corrected by the observer.
    """

    id = "cusum"
    summary = "Two-sided CUSUM on the residual of a rod position/velocity observer (external example)"
    Tuning = CusumTuning

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """Observer, residual and CUSUM over the trial (causal)."""
        t = self.tuning
        a = model.plant.actuator
        Ts = model.sample_period_s
        v_max = a.phi_n / a.Ap
        w = 2 * np.pi * t.observer_hz
        l1, l2 = 2 * w * Ts, w * w * Ts  # discrete gains of a double pole at -w (Euler form)
        sigma = np.sqrt(model.measurement_variance)
        n = observations.n_samples
        x1, x2 = float(observations.y[0]), 0.0
        g_hi = g_lo = 0.0
        stat = np.zeros(n)
        residual = np.zeros(n)
        for k in range(n):
            e = (observations.y[k] - x1) / sigma
            residual[k] = e
            g_hi = max(0.0, g_hi + e - t.drift)
            g_lo = max(0.0, g_lo - e - t.drift)
            stat[k] = max(g_hi, g_lo)
            u = observations.u[k]
            x1, x2 = x1 + Ts * x2 + l1 * e * sigma, v_max * u + l2 * e * sigma
        alarm = persistent(stat > t.threshold, persistence_samples(t.persistence_s, Ts))
        return DetectorOutput(
            alarm=alarm, indicator=stat, threshold=t.threshold, traces={"residual": residual}
        )
