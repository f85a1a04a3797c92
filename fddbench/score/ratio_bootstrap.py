"""The cluster bootstrap of a rate: ``sum(counts) / sum(exposures)`` resampling whole runs.

:func:`ratio_interval` is ``scipy.stats.bootstrap((c, e), ratio, paired=True, ...)`` bit for
bit, in a third of its time: scipy draws the resampled indices, then gathers the index array,
each sample, and each jackknife sample again through its general paired-sample wrapper (~15 ms
of a 400-run summary group). Here the same indices gather the two samples once, the jackknife
rows are built directly, and the interval's last step is scipy's own quantile. A test holds the
two equal on many draws.
"""

from __future__ import annotations

import numpy as np


def ratio_of_sums(c: np.ndarray, e: np.ndarray, axis: int = -1) -> np.ndarray:
    """``sum(c) / sum(e)`` along ``axis``: the statistic of a pooled rate."""
    return np.sum(c, axis=axis) / np.sum(e, axis=axis)


def _bootstrap_distribution(
    c: np.ndarray, e: np.ndarray, n_boot: int, batch: int, rng: np.random.Generator
) -> np.ndarray:
    """The rate of each of ``n_boot`` resamples of the runs, drawn ``batch`` resamples a call
    (scipy's order of draws, hence its resamples)."""
    n = c.size
    parts = []
    for k in range(0, n_boot, batch):
        i = rng.integers(0, n, (min(batch, n_boot - k), n))
        parts.append(ratio_of_sums(np.take(c, i), np.take(e, i)))
    return np.concatenate(parts)


def _jackknife(c: np.ndarray, e: np.ndarray, batch: int) -> np.ndarray:
    """The rate with each run left out in turn (rows of ``batch`` runs at a time)."""
    n = c.size
    m = np.arange(n - 1)
    parts = []
    for k in range(0, n, batch):
        left_out = np.arange(k, min(k + batch, n))[:, None]
        i = m + (m >= left_out)  # row r: every run but run r, in order
        parts.append(ratio_of_sums(np.take(c, i), np.take(e, i)))
    return np.concatenate(parts)


def _bca_levels(
    c: np.ndarray, e: np.ndarray, dist: np.ndarray, alpha: float, batch: int
) -> tuple[np.ndarray, np.ndarray]:
    """The quantile levels of the bias-corrected and accelerated interval (Efron and Tibshirani,
    14.3 and 15.4): the bias from the share of resamples below the estimate, the acceleration
    from the jackknife's skewness. The same operations, in the same order, as scipy's."""
    from scipy.special import ndtr, ndtri

    theta = np.expand_dims(ratio_of_sums(c, e), axis=-1)
    below = np.count_nonzero(dist < theta, axis=-1) + np.count_nonzero(dist <= theta, axis=-1)
    z0 = ndtri(np.asarray(below, dtype=theta.dtype) / (2 * dist.shape[-1]))
    jack = _jackknife(c, e, batch)
    n = float(jack.shape[-1])
    u = (n - 1) * (np.mean(jack, axis=-1, keepdims=True) - jack)
    skew = np.sum(u**3, axis=-1) / n**3
    spread = np.sum(u**2, axis=-1) / n**2
    accel = 1 / 6 * (0 + skew) / (0 + spread) ** (3 / 2)
    z_alpha = float(ndtri(alpha))
    lo, hi = z0 + z_alpha, z0 - z_alpha
    return ndtr(z0 + lo / (1 - accel * lo)), ndtr(z0 + hi / (1 - accel * hi))


def ratio_interval(
    counts: np.ndarray, exposures: np.ndarray, n_boot: int, level: float, batch: int, seed: int, bca: bool
) -> tuple[float, float]:
    """Bootstrap interval of ``sum(counts) / sum(exposures)`` resampling (count, exposure) pairs.

    Parameters
    ----------
    counts, exposures : ndarray
        One value of each per run (at least two runs).
    n_boot : int
        Resamples.
    level : float
        Confidence level (two-sided).
    batch : int
        Resamples drawn at once (bounds the memory; the draws are the same for any batch as for
        scipy's ``batch``).
    seed : int
        Seed of ``numpy.random.default_rng``.
    bca : bool
        BCa interval, else the percentile one.

    Returns
    -------
    (float, float)
        NaN when the resamples cannot give an interval (e.g. every one equal).
    """
    from scipy import stats

    c = np.ascontiguousarray(counts, dtype=float)
    e = np.ascontiguousarray(exposures, dtype=float)
    dist = _bootstrap_distribution(c, e, n_boot, batch, np.random.default_rng(seed))
    alpha = (1 - level) / 2
    if bca:
        levels = np.stack(_bca_levels(c, e, dist, alpha, batch), axis=-1)
    else:
        a = np.asarray(alpha, dtype=dist.dtype)
        levels = np.stack((a, 1 - a), axis=-1)
    ci = stats.quantile(dist, levels, axis=-1)
    return float(ci[..., 0]), float(ci[..., 1])
