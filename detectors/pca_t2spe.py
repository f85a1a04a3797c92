"""``pca-t2spe``: a data-driven baseline, PCA on windows of the signals, Hotelling's T^2 and SPE.

The classical multivariate statistical process monitoring scheme (Jackson & Mudholkar 1979;
MacGregor & Kourti, *Control Eng. Practice* 3, 1995), which needs no model of the plant, only
fault-free data. It is the benchmark's detector that learns (``learns = True``): the harness
fits it once per campaign, in its sandbox, on fault-free training trials.

Features, at each sample ``k``, over the past ``window_s``: the mean and the standard deviation
of four signals, the tracking error ``y - x_cmd``, the valve command ``u``, the measured rod
velocity ``(y_k - y_k-1) / Ts`` and the EKF's normalised innovation (the one model-based input,
as the issue of the benchmark asks: "windows of the measured signals and the EKF residual").

Fit: the features of the training trials (past ``warmup_s``) are standardised; the principal
components keeping ``variance_kept`` of their variance span the normal subspace. Run:

- ``T^2 = sum_i t_i^2 / lambda_i`` over the kept scores ``t_i`` (variation inside the normal
  subspace larger than the training data shows);
- ``SPE = |x - P P^T x|^2``, the residual off that subspace (a new correlation);

each divided by its empirical ``limit_quantile`` on the training data. The indicator is the
larger of the two ratios; the alarm is raised while it exceeds ``threshold`` for
``persistence_s``.
"""

from __future__ import annotations

from collections.abc import Sequence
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
from fddbench.estimation.filters import QUnits

from .innovation_cusum import normalised_innovations


@dataclass(frozen=True)
class PCATuning:
    """Tuning of the PCA monitor.

    Attributes
    ----------
    q : tuple of 4 floats
        The EKF's Q diagonal (``q_units``), as ``innovation-cusum``'s.
    q_units : {'si', 'normalised'}
        Units of ``q``.
    r_scale : float
        R as a multiple of the nominal sensor variance.
    window_s : float
        Length of the feature window [s].
    variance_kept : float
        Share of the training features' variance the kept components explain.
    limit_quantile : float
        Quantile of the training T^2 and SPE each statistic is divided by.
    threshold : float
        Alarm threshold on the larger ratio.
    persistence_s : float
        Time the indicator must stay above the threshold [s].
    warmup_s : float
        Initial time with the indicator held at 0 (and left out of the fit) [s].
    """

    q: tuple[float, float, float, float] = (1e-5, 1e-3, 1e-3, 1e-2)
    q_units: QUnits = "si"
    r_scale: float = 1.0
    window_s: float = 0.2
    variance_kept: float = 0.95
    limit_quantile: float = 0.999
    threshold: float = 1.0
    persistence_s: float = 0.1
    warmup_s: float = 1.0

    def validate(self) -> tuple[str, str] | None:
        """Return (key, problem) for the first invalid value, or None."""
        if len(self.q) != 4 or any(v < 0 for v in self.q) or self.r_scale <= 0:
            return "q", "needs 4 non-negative entries (and r_scale > 0)"
        if self.window_s <= 0 or self.warmup_s < 0 or self.persistence_s < 0:
            return "window_s", "must be > 0 (warmup_s and persistence_s >= 0)"
        if not 0 < self.variance_kept < 1 or not 0 < self.limit_quantile < 1:
            return "variance_kept", "variance_kept and limit_quantile must be in (0, 1)"
        if self.threshold <= 0:
            return "threshold", "must be > 0"
        return None


def window_features(signals: np.ndarray, w: int) -> np.ndarray:
    """Mean and standard deviation of each column over the past ``w`` samples (causal).

    The first ``w - 1`` samples use the samples there are. Returns shape ``(n, 2 m)``.
    """
    n = signals.shape[0]
    c1 = np.vstack([np.zeros((1, signals.shape[1])), np.cumsum(signals, axis=0)])
    c2 = np.vstack([np.zeros((1, signals.shape[1])), np.cumsum(signals**2, axis=0)])
    hi = np.arange(1, n + 1)
    lo = np.maximum(0, hi - w)
    count = (hi - lo)[:, None]
    mean = (c1[hi] - c1[lo]) / count
    var = np.maximum((c2[hi] - c2[lo]) / count - mean**2, 0.0)
    return np.hstack([mean, np.sqrt(var)])


class PCAMonitor(Detector):
    """PCA on windowed signal features, fitted on fault-free training trials; T^2 and SPE."""

    id = "pca-t2spe"
    summary = "data-driven baseline: PCA T^2 / SPE on windows of the measured signals and the EKF residual"
    Tuning = PCATuning
    learns = True

    def _features(self, observations: Observations, model: NominalModel) -> tuple[np.ndarray, int]:
        t = self.tuning
        _, z = normalised_innovations(observations, model, t.q, t.q_units, t.r_scale)
        ts = model.sample_period_s
        y = observations.y
        velocity = np.concatenate(([0.0], np.diff(y) / ts))
        signals = np.column_stack([y - observations.x_cmd, observations.u, velocity, np.clip(z, -1e3, 1e3)])
        w = max(1, round(t.window_s / ts))
        warm = min(y.size, max(w, round(t.warmup_s / ts)))
        return window_features(signals, w), warm

    def fit(self, observations: Sequence[Observations], models: Sequence[NominalModel]) -> None:
        """Standardise the training features, keep the leading components, set the limits."""
        t = self.tuning
        feats = []
        for obs, model in zip(observations, models, strict=True):
            f, warm = self._features(obs, model)
            feats.append(f[warm:])
        x = np.vstack(feats)
        if x.shape[0] < 2 * x.shape[1]:
            raise ValueError(f"{x.shape[0]} training samples for {x.shape[1]} features: too few to fit")
        self.mean_ = x.mean(axis=0)
        spread = x.std(axis=0)
        self.scale_ = np.where(spread > 0, spread, 1.0)
        xs = (x - self.mean_) / self.scale_
        lam, vec = np.linalg.eigh(np.cov(xs, rowvar=False))
        order = np.argsort(lam)[::-1]
        lam, vec = lam[order], vec[:, order]
        keep = int(np.searchsorted(np.cumsum(lam) / lam.sum(), t.variance_kept) + 1)
        # Each eigenvector's sign fixed (largest entry positive): the same data, the same state.
        vec = vec * np.sign(vec[np.argmax(np.abs(vec), axis=0), np.arange(vec.shape[1])])
        self.components_ = np.ascontiguousarray(vec[:, :keep])
        self.eigenvalues_ = lam[:keep].copy()
        t2, spe = self._statistics(xs)
        self.limits_ = np.array([np.quantile(t2, t.limit_quantile), np.quantile(spe, t.limit_quantile)])
        self.training_samples_ = int(x.shape[0])

    def _statistics(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scores = xs @ self.components_
        t2 = np.sum(scores**2 / self.eigenvalues_, axis=1)
        resid = xs - scores @ self.components_.T
        return t2, np.sum(resid**2, axis=1)

    def run(self, observations: Observations, model: NominalModel) -> DetectorOutput:
        """T^2 and SPE against the fitted limits (causal: windows of past samples)."""
        if not hasattr(self, "limits_"):
            raise RuntimeError(
                "pca-t2spe is not fitted: it runs in campaigns, which fit it on training trials"
            )
        t = self.tuning
        f, warm = self._features(observations, model)
        t2, spe = self._statistics((f - self.mean_) / self.scale_)
        r_t2, r_spe = t2 / self.limits_[0], spe / self.limits_[1]
        indicator = np.maximum(r_t2, r_spe)
        indicator[:warm] = 0.0
        alarm = persistent(
            indicator > t.threshold, persistence_samples(t.persistence_s, model.sample_period_s)
        )
        return DetectorOutput(
            alarm=alarm,
            indicator=indicator,
            threshold=t.threshold,
            traces={"t2_ratio": r_t2, "spe_ratio": r_spe},
        )
