"""``aekf``: the adaptive EKF of the paper (after Boizot et al.), eq. (8)-(13) and (16)."""

from __future__ import annotations

from dataclasses import dataclass

from fddbench.estimation.filters import AdaptiveSettings, Innovation, Normalisation, QScaling

from .ekf import EKF, EKFTuning


@dataclass(frozen=True)
class AEKFTuning(EKFTuning):
    """Tuning of the A-EKF: the EKF's fields plus the adaptation of eq. (8)-(13).

    Attributes
    ----------
    window_s : float
        Innovation window T of eq. (10) [s].
    rise_s : float
        Time constant T of F in eq. (12) [s] (the paper uses one T for both).
    theta1 : float
        theta_1 of eq. (12); theta rises towards 2 theta_1.
    lam : float
        lambda of eq. (11): rate of return of theta to 1 [1/s].
    gamma0, gamma1 : float
        Thresholds of mu (eq. 13) on the innovation statistic; in m^2 s when
        ``normalisation = "none"``, dimensionless (a ratio) when ``"baseline"``.
    innovation : {'prediction', 'residual'}
        ``residual``: squared filter residuals over the window (the paper's text);
        ``prediction``: Boizot's open-loop prediction from the estimate at t - T.
    normalisation : {'baseline', 'none'}
        ``none``: compare I itself with gamma (the paper);
        ``baseline``: compare I with its own mean over ``baseline_s`` ending one window earlier,
        which makes gamma independent of the run's noise level and model mismatch.
    baseline_s : float
        Length of that baseline [s].
    prediction_substeps : int
        RK4 steps per sample of the open-loop prediction (``innovation = "prediction"``).
    prediction_restart : int
        Restart the open-loop prediction from the estimate one window back every this many
        samples, and run the last one on by one sample in between (``innovation =
        "prediction"``). I always sums the squared residuals of the last ``window_s``; their
        prediction started between ``window_s`` and ``window_s + restart - 1`` samples before
        the newest one. 1 = a fresh prediction at every sample (Boizot's statistic exactly,
        ``window_s / Ts`` samples of prediction per sample); R costs ``window_s / Ts / R + 1``.
        The default, 10, runs at 0.5x the EKF's samples/s instead of 0.12x, with the same
        detection, delay and false alarms on 500 paired runs (``detectors/README.md``, "Cost of
        the prediction innovation").
    q_scaling : {'fault-only', 'boizot'}
        ``boizot``: Q_theta = theta Delta Q Delta, Delta = diag(1, 1, 1, theta), as eq. (8)/(16);
        ``fault-only``: only the x4 entry adapts (theta^3 Q44), as the paper's text on eq. (16)
        says ("only the covariance of the augmented state related to the fault").
    """

    q: tuple[float, float, float, float] = (1e-5, 1e-3, 1e-3, 1e-2)
    persistence_s: float = 0.0
    window_s: float = 0.3
    rise_s: float = 0.2
    theta1: float = 30.0
    lam: float = 0.5
    gamma0: float = 5.0
    gamma1: float = 8.0
    innovation: Innovation = "prediction"
    normalisation: Normalisation = "baseline"
    baseline_s: float = 5.0
    q_scaling: QScaling = "fault-only"
    prediction_substeps: int = 5
    prediction_restart: int = 10

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        problem = super().validate()
        if problem:
            return problem
        if self.window_s <= 0 or self.rise_s <= 0 or self.baseline_s <= 0:
            return "window_s", "window_s, rise_s and baseline_s must be > 0"
        if self.prediction_substeps < 1:
            return "prediction_substeps", "must be >= 1"
        if self.prediction_restart < 1:
            return "prediction_restart", "must be >= 1"
        if self.theta1 <= 1:
            return "theta1", "must be > 1"
        if self.lam < 0:
            return "lam", "must be >= 0"
        if not self.gamma1 > self.gamma0:
            return "gamma1", f"must be greater than gamma0 ({self.gamma0:g})"
        return None


class AEKF(EKF):
    """Adaptive EKF: x4's process noise grows with theta when the innovation rises.

    The filter and decision are the EKF's; only :meth:`adaptation` differs.
    """

    id = "aekf"
    summary = "Adaptive EKF (Boizot et al.): Q adapted by the innovation; fault when x4_hat in [-eps, eps]"
    Tuning = AEKFTuning

    def adaptation(self, sample_period_s: float) -> AdaptiveSettings:
        """Eq. (8)-(13) settings in kernel units (window and baseline in samples)."""
        t = self.tuning
        return AdaptiveSettings(
            enabled=True,
            window_n=max(1, round(t.window_s / sample_period_s)),
            rise_s=t.rise_s,
            theta1=t.theta1,
            lam=t.lam,
            gamma0=t.gamma0,
            gamma1=t.gamma1,
            innovation=t.innovation,
            baseline_n=round(t.baseline_s / sample_period_s) if t.normalisation == "baseline" else 0,
            fault_only=t.q_scaling == "fault-only",
            prediction_substeps=t.prediction_substeps,
            prediction_restart=t.prediction_restart,
        )
