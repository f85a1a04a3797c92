"""Per-run metric functions (pure): detection, false alarms, estimation error.

Conventions: ``t`` are the detector's sample times [s], ``alarm`` a boolean array on that grid,
``t_f`` the fault onset (None for a fault-free run). "Before the fault" means ``t < t_f``.
"""

from __future__ import annotations

import numpy as np


def alarm_onsets(alarm: np.ndarray) -> np.ndarray:
    """Indices where the alarm switches on (an alarm already on at sample 0 counts as an onset)."""
    a = np.asarray(alarm, dtype=bool)
    if a.size == 0:
        return np.zeros(0, dtype=int)
    rising = np.flatnonzero(a[1:] & ~a[:-1]) + 1
    return np.concatenate([[0], rising]) if a[0] else rising


def detection_time(t: np.ndarray, alarm: np.ndarray, t_f: float | None) -> float | None:
    """First alarm time at or after the fault, ``min {t_k : alarm_k, t_k >= t_f}``; None if none."""
    if t_f is None:
        return None
    idx = np.flatnonzero(np.asarray(alarm, dtype=bool) & (np.asarray(t) >= t_f - 1e-9))
    return float(t[idx[0]]) if idx.size else None


def detection_delay(t: np.ndarray, alarm: np.ndarray, t_f: float | None) -> float | None:
    """Detection time minus fault time (>= 0), or None when not detected or fault-free."""
    td = detection_time(t, alarm, t_f)
    return None if td is None else max(0.0, td - t_f)


def false_alarms(t: np.ndarray, alarm: np.ndarray, t_f: float | None) -> int:
    """Alarm onsets before the fault (anywhere in a fault-free run)."""
    on = alarm_onsets(alarm)
    if t_f is None:
        return int(on.size)
    return int(np.sum(np.asarray(t)[on] < t_f - 1e-9))


def false_alarm_fraction(t: np.ndarray, alarm: np.ndarray, t_f: float | None) -> float:
    """Share of pre-fault samples in alarm (all samples of a fault-free run)."""
    pre = np.asarray(t) < (np.inf if t_f is None else t_f - 1e-9)
    return float(np.mean(np.asarray(alarm)[pre])) if pre.any() else 0.0


def true_detection_fraction(t: np.ndarray, alarm: np.ndarray, t_f: float | None) -> float | None:
    """Share of post-fault samples in alarm; None for a fault-free run."""
    if t_f is None:
        return None
    post = np.asarray(t) >= t_f - 1e-9
    return float(np.mean(np.asarray(alarm)[post])) if post.any() else None


def estimate_rmse(
    t: np.ndarray, estimate: np.ndarray, truth: np.ndarray, t_f: float | None
) -> tuple[float | None, float | None]:
    """RMSE of the fault-parameter estimate before and after the fault.

    ``sqrt(mean((x4_hat - x4)^2))`` over ``t < t_f`` and over ``t >= t_f`` (None where empty).
    """
    t = np.asarray(t)
    err = np.asarray(estimate) - np.asarray(truth)
    post = np.zeros(len(t), dtype=bool) if t_f is None else t >= t_f - 1e-9
    out = []
    for mask in (~post, post):
        out.append(float(np.sqrt(np.mean(err[mask] ** 2))) if mask.any() else None)
    return out[0], out[1]


def convergence_time(
    t: np.ndarray, estimate: np.ndarray, t_f: float | None, epsilon: float = 0.02, target: float = 0.0
) -> float | None:
    """Time after the fault from which the estimate stays inside ``target +- epsilon`` to the end.

    ``t_c - t_f`` with ``t_c = min {t_k >= t_f : |x4_hat_j - target| <= epsilon for all j >= k}``;
    None when the estimate is outside the band at the last sample (or fault-free).
    """
    if t_f is None:
        return None
    t = np.asarray(t)
    inside = np.abs(np.asarray(estimate) - target) <= epsilon
    post = t >= t_f - 1e-9
    if not post.any() or not inside[-1]:
        return None
    outside_idx = np.flatnonzero(post & ~inside)
    first = np.flatnonzero(post)[0] if outside_idx.size == 0 else outside_idx[-1] + 1
    return max(0.0, float(t[first]) - t_f)


def within_3_sigma(estimate: np.ndarray, variance: np.ndarray, truth: np.ndarray) -> float:
    """Share of samples with ``|x4_hat - x4| <= 3 sqrt(P44)``."""
    err = np.abs(np.asarray(estimate) - np.asarray(truth))
    return float(np.mean(err <= 3.0 * np.sqrt(np.maximum(np.asarray(variance), 0.0))))
