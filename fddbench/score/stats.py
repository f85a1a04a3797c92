"""Intervals for campaign aggregates: binomial (Wilson, Clopper-Pearson), Poisson, bootstrap."""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (95 % by default).

    Zero successes in n trials gives (0, ~z^2 / (n + z^2)), an upper bound, never a point at 0.
    """
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def clopper_pearson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of k / n; zero in n gives an upper bound ~3 / n at 95 %."""
    if n == 0:
        return (math.nan, math.nan)
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return (lo, hi)


def poisson_rate_interval(count: int, exposure: float, level: float = 0.95) -> tuple[float, float]:
    """Exact interval of a Poisson rate count / exposure (e.g. false alarms per flight hour)."""
    if exposure <= 0:
        return (math.nan, math.nan)
    a = 1.0 - level
    lo = 0.0 if count == 0 else float(stats.chi2.ppf(a / 2, 2 * count)) / 2
    hi = float(stats.chi2.ppf(1 - a / 2, 2 * count + 2)) / 2
    return (lo / exposure, hi / exposure)


def bootstrap_interval(
    values: np.ndarray, statistic, n_boot: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic(values)``; seeded so summaries are reproducible."""
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if v.size < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.size, size=(n_boot, v.size))
    boots = np.apply_along_axis(statistic, 1, v[idx])
    a = (1.0 - level) / 2
    return (float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a)))


def p95(values: np.ndarray) -> float:
    """95th percentile (linear interpolation)."""
    return float(np.quantile(values, 0.95))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for discordant pair counts b and c.

    Under H0 each discordant pair is equally likely either way: ``min(1, 2 P(X <= min(b, c)))``
    with ``X ~ Binomial(b + c, 1/2)``; 1 when there are no discordant pairs.
    """
    n = b + c
    if n == 0:
        return 1.0
    return float(min(1.0, 2.0 * stats.binom.cdf(min(b, c), n, 0.5)))


def paired_bootstrap(
    differences: np.ndarray, statistic=np.mean, n_boot: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Statistic of paired differences and its seeded percentile-bootstrap interval."""
    d = np.asarray(differences, dtype=float)
    d = d[~np.isnan(d)]
    if d.size == 0:
        return (math.nan, math.nan, math.nan)
    lo, hi = bootstrap_interval(d, statistic, n_boot, level, seed) if d.size > 1 else (math.nan, math.nan)
    return (float(statistic(d)), lo, hi)
