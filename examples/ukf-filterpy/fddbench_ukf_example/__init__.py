"""``ukf-filterpy``: an unscented Kalman filter estimating the connection parameter x4.

Built on filterpy's ``UnscentedKalmanFilter`` and the fddbench plugin kit, so it uses exactly
the built-in filters' conventions: the nominal RK4 prediction (``NominalModel.step``), the
per-sample process noise ``Qd = Q Ts^2`` (``NominalModel.process_noise``), the measurement
variance, the initial state, and the paper's band decision on x4. Written as a
``StreamingDetector``: ``step`` gets one sample and returns the estimate and its variance, so
the plugin also appears in ``fddbench plot run``'s x4 figures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from fddbench.detector import FlightSample, NominalModel, StreamingDetector, initial_state


@dataclass(frozen=True)
class UkfTuning:
    """Tuning of ``ukf-filterpy``.

    Attributes
    ----------
    q : tuple of 4 floats
        Diagonal of Q in (state unit / s)^2 (``q_units``); per sample ``Q Ts^2``, as the EKF.
    q_units : str
        ``si`` or ``normalised`` (see the ``ekf`` tuning).
    p0 : tuple of 4 floats
        Initial covariance diagonal.
    alpha, beta, kappa : float
        Merwe scaled sigma points.
    substeps : int
        RK4 substeps of the prediction.
    epsilon : float
        Fault band: alarm while ``|x4_hat| < epsilon``.
    """

    q: tuple[float, float, float, float] = (1e-5, 1e-3, 1e-3, 100.0)
    q_units: str = "si"
    p0: tuple[float, float, float, float] = (1e-9, 1e-4, 1e-3, 1e-2)
    alpha: float = 0.1
    beta: float = 2.0
    kappa: float = 0.0
    substeps: int = 10
    epsilon: float = 0.02

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        if (
            len(self.q) != 4
            or any(v < 0 for v in self.q)
            or len(self.p0) != 4
            or any(v <= 0 for v in self.p0)
        ):
            return "q", "q needs 4 non-negative entries, p0 4 positive ones"
        if self.q_units not in ("si", "normalised"):
            return "q_units", "must be si or normalised"
        if self.substeps < 1 or self.alpha <= 0 or self.epsilon < 0:
            return "substeps", "substeps >= 1, alpha > 0, epsilon >= 0"
        return None


def _rod_position(x: np.ndarray) -> np.ndarray:
    """The measurement: the rod position (a module function, so the detector pickles)."""
    return x[:1]


class UkfFilterpy(StreamingDetector):
    """UKF on the augmented 4-state model; fault while x4_hat is inside [-epsilon, epsilon]."""

    id = "ukf-filterpy"
    summary = (
        "unscented Kalman filter (filterpy) on the augmented actuator model; fault when x4_hat in [-eps, eps]"
    )
    Tuning = UkfTuning

    def reset(self, model: NominalModel) -> None:
        """A new filter per trial; it starts at the first sample."""
        t = self.tuning
        self.model_ = model
        points = MerweScaledSigmaPoints(4, alpha=t.alpha, beta=t.beta, kappa=t.kappa)
        ukf = UnscentedKalmanFilter(
            dim_x=4, dim_z=1, dt=model.sample_period_s, hx=_rod_position, fx=self._fx, points=points
        )
        ukf.Q = model.process_noise(t.q, t.q_units)
        ukf.R = np.array([[model.measurement_variance]])
        ukf.P = np.diag(np.array(t.p0, dtype=float))
        self.ukf_ = ukf
        self.last_u_: float | None = None

    def _fx(self, x: np.ndarray, dt: float, u: float = 0.0, k: int = 0) -> np.ndarray:
        return self.model_.step(x, u, k, self.tuning.substeps)

    def step(self, k: int, u: float, y: float, flight: FlightSample) -> tuple[bool, float, float, float]:
        """Predict from the previous sample's command, update with this measurement."""
        ukf = self.ukf_
        if self.last_u_ is None:
            ukf.x = initial_state(y, self.model_)  # the built-ins' start: at rest, connected
        else:
            ukf.predict(u=self.last_u_, k=k - 1)
        ukf.update(np.array([y]))
        self.last_u_ = u
        x4, p44 = float(ukf.x[3]), float(ukf.P[3, 3])
        # The band decision as the built-ins make it: indicator -|x4| above -epsilon.
        return -abs(x4) > -self.tuning.epsilon, -abs(x4), x4, p44

    def native_threshold(self) -> float:
        """The band's edge on the indicator ``-|x4_hat|``."""
        return -self.tuning.epsilon
