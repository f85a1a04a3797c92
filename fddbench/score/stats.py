"""Intervals for campaign aggregates: binomial (Wilson), Poisson, clustered rates, bootstrap, McNemar."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .ratio_bootstrap import ratio_interval


def _scipy_stats() -> Any:
    """``scipy.stats``, imported on first use: it costs ~1 s, and a campaign needs it only once
    its runs are done (not before the first run starts)."""
    from scipy import stats

    return stats


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (Newcombe 1998, method 3).

    Zero successes in n trials gives (0, ~z^2 / (n + z^2)), an upper bound, never a point at 0;
    n in n gives (~n / (n + z^2), 1). The same operations as ``scipy.stats.binomtest(k, n)
    .proportion_ci(level, method="wilson")``, bit for bit, without the test's p-value (which
    costs ~0.8 ms a call, four calls a summary row).
    """
    if n == 0:
        return (math.nan, math.nan)
    from scipy.special import ndtri

    k, n = int(k), int(n)
    p = k / n
    z = ndtri(0.5 + 0.5 * level)
    denom = 2 * (n + z**2)
    center = (2 * n * p + z**2) / denom
    half = z / denom * math.sqrt(4 * n * p * (1 - p) + z**2)
    lo = 0.0 if k == 0 else center - half
    hi = 1.0 if k == n else center + half
    return (float(lo), float(hi))


def poisson_rate_interval(count: int, exposure: float, level: float = 0.95) -> tuple[float, float]:
    """Exact interval of a Poisson rate count / exposure (e.g. false alarms per flight hour)."""
    if exposure <= 0:
        return (math.nan, math.nan)
    a = 1.0 - level
    lo = 0.0 if count == 0 else float(_scipy_stats().chi2.ppf(a / 2, 2 * count)) / 2
    hi = float(_scipy_stats().chi2.ppf(1 - a / 2, 2 * count + 2)) / 2
    return (lo / exposure, hi / exposure)


#: Resampled values held at once by a bootstrap (scipy's ``batch``): ~40 MB, whatever the runs.
_BOOT_CELLS = 5_000_000
#: Above this many runs the cluster bootstrap is percentile, not BCa: BCa's jackknife costs
#: O(runs^2) (1e10 operations at 100 000 runs); at such sizes the two agree closely anyway.
BCA_MAX_RUNS = 5_000


def _batch(n: int) -> int:
    return max(1, _BOOT_CELLS // max(1, n))


def bootstrap_interval(
    values: np.ndarray,
    statistic: Callable[..., Any],
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic(values)`` (``scipy.stats.bootstrap``, seeded).

    The seed makes summaries reproducible; NaNs are dropped; fewer than 2 values give NaNs.
    A ``statistic`` that takes ``axis`` (``np.median``, ``np.mean``, :func:`p95`) is evaluated
    on all resamples at once; the resamples, hence the interval, are the same either way.
    """
    return bootstrap_intervals(values, (statistic,), n_boot, level, seed)[0]


def bootstrap_intervals(
    values: np.ndarray,
    statistics: Sequence[Callable[..., Any]],
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> list[tuple[float, float]]:
    """:func:`bootstrap_interval` of each of ``statistics``, from one set of resamples.

    With one seed, every statistic's bootstrap draws the same resamples; drawing and indexing
    them once for all (a statistic with several outputs, which ``scipy.stats.bootstrap`` takes)
    gives each interval bit for bit, at the cost of about one bootstrap instead of one per
    statistic.
    """
    v = np.asarray(values, dtype=float)
    v = v[~np.isnan(v)]
    if v.size < 2:
        return [(math.nan, math.nan)] * len(statistics)
    if np.all(v == v[0]):  # a degenerate sample: every resample gives the same statistic
        return [(float(f(v)),) * 2 for f in statistics]
    vectorized = all(f in _AXIS_STATISTICS for f in statistics)
    ordered = vectorized and any(f in _ON_SORTED for f in statistics)

    def joint(x: np.ndarray, axis: int = -1) -> Any:
        if not vectorized:
            return np.array([f(x) for f in statistics])
        # One sort of the resamples gives every order statistic: numpy's sort is vectorised,
        # its selection is not (four times the time of the sort for a median and a p95).
        s = np.sort(x, axis=axis) if ordered else x
        return np.stack([_ON_SORTED[f](s, axis) if f in _ON_SORTED else f(x, axis=axis) for f in statistics])

    res = _scipy_stats().bootstrap(
        (v,),
        joint,
        n_resamples=n_boot,
        confidence_level=level,
        method="percentile",
        vectorized=vectorized,
        batch=_batch(v.size),
        rng=np.random.default_rng(seed),
    )
    ci = res.confidence_interval
    return [(float(a), float(b)) for a, b in zip(np.ravel(ci.low), np.ravel(ci.high), strict=True)]


def clustered_rate_interval(
    counts: np.ndarray, exposures: np.ndarray, level: float = 0.95, n_boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Interval of ``sum(counts) / sum(exposures)`` for events that cluster within runs.

    False-alarm episodes are not independent events: a run that alarms tends to alarm again, so
    the exact Poisson interval on the pooled count is too narrow. This is the union of two
    intervals that respect the clustering:

    - quasi-Poisson: the exact Poisson interval of the count deflated by the Pearson dispersion
      ``phi = sum((c_i - mu_i)^2 / mu_i) / (N - 1)`` (floored at 1), i.e. of ``C / phi`` events
      over ``E / phi`` exposure;
    - a seeded cluster bootstrap (BCa) resampling whole runs (percentile above
      :data:`BCA_MAX_RUNS` runs): :func:`~fddbench.score.ratio_bootstrap.ratio_interval`,
      ``scipy.stats.bootstrap`` with ``paired=True`` bit for bit.

    Zero events give the exact Poisson upper bound (~3.7 / exposure at 95 %): a bound on
    independent events; clustered episodes can only be bounded through the false-alarm-run rate.
    """
    c = np.asarray(counts, dtype=float)
    e = np.asarray(exposures, dtype=float)
    total_c, total_e = float(c.sum()), float(e.sum())
    if c.size == 0 or total_e <= 0:
        return (math.nan, math.nan)
    phi = 1.0
    if c.size >= 2 and total_c > 0:
        mu = total_c / total_e * e
        pos = mu > 0
        phi = max(1.0, float(np.sum((c[pos] - mu[pos]) ** 2 / mu[pos])) / (c.size - 1))
    a = 1.0 - level
    lo = 0.0 if total_c == 0 else float(_scipy_stats().chi2.ppf(a / 2, 2 * total_c / phi)) / 2
    hi = float(_scipy_stats().chi2.ppf(1 - a / 2, 2 * total_c / phi + 2)) / 2
    lo, hi = lo * phi / total_e, hi * phi / total_e
    if c.size >= 2 and np.count_nonzero(c) >= 2:
        # Every run with the same count and exposure (e.g. all failed) has no spread to
        # resample: the interval is NaN, and the Poisson interval stands alone.
        with np.errstate(all="ignore"):
            b_lo, b_hi = ratio_interval(c, e, n_boot, level, _batch(c.size), seed, bca=c.size <= BCA_MAX_RUNS)
        if math.isfinite(b_lo) and math.isfinite(b_hi):
            lo, hi = min(lo, b_lo), max(hi, b_hi)
    return (lo, hi)


#: The quantile of :func:`p95`.
_P95 = 0.95


def p95(values: np.ndarray, axis: int | None = None) -> Any:
    """95th percentile (linear interpolation); along ``axis`` when given."""
    if axis is None:
        return float(np.quantile(values, _P95))
    return np.quantile(values, _P95, axis=axis)


def median_of_sorted(s: np.ndarray, axis: int = -1) -> np.ndarray:
    """``np.median(s, axis)`` of ``s`` sorted along ``axis``, bit for bit (no NaNs).

    numpy's median is the middle value, or the mean of the two middle values, ``(a + b) / 2``.
    """
    s = np.moveaxis(s, axis, -1)
    m = s.shape[-1]
    k = m // 2
    if m % 2:
        return s[..., k].copy()
    return (s[..., k - 1] + s[..., k]) / 2.0


def quantile_of_sorted(s: np.ndarray, q: float, axis: int = -1) -> np.ndarray:
    """``np.quantile(s, q, axis)`` (method "linear") of ``s`` sorted along ``axis``, bit for
    bit (no NaNs): numpy's interpolation between the neighbours of the virtual index
    ``(m - 1) q``, from the nearer side (``b - (b - a)(1 - g)`` when ``g >= 0.5``).
    """
    s = np.moveaxis(s, axis, -1)
    m = s.shape[-1]
    virtual = (m - 1) * q
    lo = math.floor(virtual)
    gamma = virtual - lo
    if virtual >= m - 1:  # numpy takes the last value for both neighbours
        lo, hi = m - 1, m - 1
    else:
        hi = lo + 1
    a, b = s[..., lo], s[..., hi]
    diff = b - a
    return b - diff * (1.0 - gamma) if gamma >= 0.5 else a + diff * gamma


def _p95_of_sorted(s: np.ndarray, axis: int = -1) -> np.ndarray:
    return quantile_of_sorted(s, _P95, axis)


#: Statistics that accept ``axis`` (evaluated vectorised by :func:`bootstrap_interval`).
_AXIS_STATISTICS = (np.median, np.mean, p95)
#: Those of them that are order statistics, and their value on values sorted along ``axis``.
_ON_SORTED: dict[Callable[..., Any], Callable[[np.ndarray, int], np.ndarray]] = {
    np.median: median_of_sorted,
    p95: _p95_of_sorted,
}


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value for discordant pair counts b and c.

    Under H0 each discordant pair is equally likely either way: ``min(1, 2 P(X <= min(b, c)))``
    with ``X ~ Binomial(b + c, 1/2)``; 1 when there are no discordant pairs.
    """
    n = b + c
    if n == 0:
        return 1.0
    return float(_scipy_stats().binomtest(min(b, c), n, 0.5).pvalue)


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
