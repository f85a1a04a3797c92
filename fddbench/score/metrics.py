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


#: Default merge gap [s]: alarm onsets less than this after the previous alarm sample are one episode.
DEFAULT_MERGE_GAP_S = 1.0
#: Default length [s] of the post-fault window for the consistency metrics.
DEFAULT_POST_WINDOW_S = 2.0
_TOL = 1e-9


def alarm_episodes(t: np.ndarray, alarm: np.ndarray, merge_gap_s: float = DEFAULT_MERGE_GAP_S) -> np.ndarray:
    """Alarm episodes as ``(start_index, end_index)`` rows (end inclusive).

    An episode starts at an alarm onset and takes in every later onset that comes less than
    ``merge_gap_s`` after the episode's last alarm sample, so a flickering alarm is one event,
    not one per flicker. ``merge_gap_s = 0`` makes every onset its own episode.
    """
    a = np.asarray(alarm, dtype=bool)
    t = np.asarray(t, dtype=float)
    on = alarm_onsets(a)
    if on.size == 0:
        return np.zeros((0, 2), dtype=int)
    falling = np.flatnonzero(a[:-1] & ~a[1:])  # last alarm sample of each raw interval
    ends = np.concatenate([falling, [a.size - 1]]) if a[-1] else falling
    keep = np.ones(on.size, dtype=bool)
    keep[1:] = t[on[1:]] - t[ends[:-1]] >= merge_gap_s - _TOL
    starts = on[keep]
    last = np.concatenate([np.flatnonzero(keep)[1:] - 1, [on.size - 1]])
    return np.column_stack([starts, ends[last]])


def _episode_starts(t: np.ndarray, alarm: np.ndarray, merge_gap_s: float) -> np.ndarray:
    """Start times [s] of the alarm episodes (see :func:`alarm_episodes`)."""
    return t[alarm_episodes(t, alarm, merge_gap_s)[:, 0]]


def _first_at_or_after(starts: np.ndarray, t_f: float | None) -> float | None:
    if t_f is None:
        return None
    after = starts[starts >= t_f - _TOL]
    return float(after[0]) if after.size else None


def _count_before(times: np.ndarray, t_f: float | None) -> int:
    return int(times.size if t_f is None else np.count_nonzero(times < t_f - _TOL))


def _delay(td: float | None, t_f: float | None) -> float | None:
    return None if td is None or t_f is None else max(0.0, td - t_f)


def detection_time(
    t: np.ndarray, alarm: np.ndarray, t_f: float | None, merge_gap_s: float = DEFAULT_MERGE_GAP_S
) -> float | None:
    """Start of the first alarm episode that starts at or after the fault; None if none.

    An episode that started before ``t_f`` is a false alarm even while it lasts past ``t_f``: it
    never counts as a (zero-delay) detection.
    """
    if t_f is None:
        return None
    return _first_at_or_after(_episode_starts(np.asarray(t, dtype=float), alarm, merge_gap_s), t_f)


def detection_delay(
    t: np.ndarray, alarm: np.ndarray, t_f: float | None, merge_gap_s: float = DEFAULT_MERGE_GAP_S
) -> float | None:
    """Detection time minus fault time (>= 0), or None when not detected or fault-free."""
    return _delay(detection_time(t, alarm, t_f, merge_gap_s), t_f)


def false_alarms(t: np.ndarray, alarm: np.ndarray, t_f: float | None) -> int:
    """Raw alarm onsets before the fault (anywhere in a fault-free run), without merging."""
    return _count_before(np.asarray(t, dtype=float)[alarm_onsets(alarm)], t_f)


def false_alarm_episodes(
    t: np.ndarray, alarm: np.ndarray, t_f: float | None, merge_gap_s: float = DEFAULT_MERGE_GAP_S
) -> int:
    """Alarm episodes that start before the fault (every episode of a fault-free run)."""
    return _count_before(_episode_starts(np.asarray(t, dtype=float), alarm, merge_gap_s), t_f)


def detection_metrics(
    t: np.ndarray, alarm: np.ndarray, t_f: float | None, merge_gap_s: float = DEFAULT_MERGE_GAP_S
) -> dict[str, object]:
    """Every alarm-based column of a ``runs.csv`` row (see README, "Results").

    The same definitions as the functions above, with the episodes found once per run (the
    scorer runs for every row of a campaign).
    """
    t = np.asarray(t, dtype=float)
    alarm = np.asarray(alarm, dtype=bool)
    starts = _episode_starts(t, alarm, merge_gap_s)
    td = _first_at_or_after(starts, t_f)
    delay = _delay(td, t_f)
    return {
        "detected": None if t_f is None else delay is not None,
        "detection_time_s": td,
        "detection_delay_s": delay,
        "false_alarm_episodes": _count_before(starts, t_f),
        "alarm_onsets_pre_fault": false_alarms(t, alarm, t_f),
        "false_alarm_fraction": false_alarm_fraction(t, alarm, t_f),
        "true_detection_fraction": true_detection_fraction(t, alarm, t_f),
    }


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
    """Share of samples with ``|x4_hat - x4| <= 3 sqrt(P44)`` (pooled over the given samples)."""
    err = np.abs(np.asarray(estimate) - np.asarray(truth))
    return float(np.mean(err <= 3.0 * np.sqrt(np.maximum(np.asarray(variance), 0.0))))


def consistency(
    t: np.ndarray,
    estimate: np.ndarray,
    variance: np.ndarray,
    truth: np.ndarray,
    t_f: float | None,
    post_window_s: float = DEFAULT_POST_WINDOW_S,
) -> dict[str, float | None]:
    """3-sigma coverage before the fault and in ``[t_f, t_f + post_window_s]``, and the NEES there.

    Pooling the whole run hides a filter that is overconfident just after the fault (where it
    matters): the pre-fault part is near 1 by construction. The NEES of the scalar x4 is
    ``mean((x4_hat - x4)^2 / P44)`` over the window; a consistent filter gives ~1.
    """
    t = np.asarray(t, dtype=float)
    est, var, tru = (np.asarray(a, dtype=float) for a in (estimate, variance, truth))
    pre = t < (np.inf if t_f is None else t_f - _TOL)
    out: dict[str, float | None] = {
        "within_3sigma_pre_fault": within_3_sigma(est[pre], var[pre], tru[pre]) if pre.any() else None,
        "within_3sigma_post_fault": None,
        "nees_x4_post_fault": None,
    }
    if t_f is not None:
        post = (t >= t_f - _TOL) & (t <= t_f + post_window_s + _TOL)
        if post.any():
            out["within_3sigma_post_fault"] = within_3_sigma(est[post], var[post], tru[post])
            with np.errstate(divide="ignore", invalid="ignore"):
                nees = (est[post] - tru[post]) ** 2 / np.maximum(var[post], 1e-300)
            out["nees_x4_post_fault"] = float(np.mean(nees))
    return out


def isolation(
    detected: bool,
    fault_class: str | None,
    fault_kind: str,
    t: np.ndarray | None = None,
    labels: np.ndarray | None = None,
    detection_time: float | None = None,
    fault_time: float | None = None,
) -> dict[str, object]:
    """The kind a detector named, when, and whether it is the true one.

    With per-sample ``labels`` (a causal decision, like the alarm) the isolation is the first
    non-empty label at or after the detection time, and ``isolation_time_s`` that sample's time;
    with a one-string ``fault_class`` it is that kind from the detection on (its time is the
    detection's). ``isolated_kind`` is empty when the fault was not detected, nothing was named,
    or the run is fault-free; ``isolated_correctly`` is True when the kind equals the scenario's,
    False when it names another; ``isolation_delay_s`` counts from the onset.
    """
    empty: dict[str, object] = {"isolated_kind": None, "isolated_correctly": None, "isolation_time_s": None,
                                "isolation_delay_s": None}  # fmt: skip
    if not detected or fault_kind == "none":
        return empty
    if labels is not None and t is not None:
        if detection_time is None:
            return empty
        named = np.asarray([bool(x) for x in np.asarray(labels, dtype=object).tolist()])
        at = np.flatnonzero(named & (np.asarray(t) >= float(detection_time) - _TOL))
        if at.size == 0:
            return empty
        when: float | None = float(t[at[0]])
        kind = str(labels[at[0]])
    elif fault_class is not None:
        kind, when = fault_class, (None if detection_time is None else float(detection_time))
    else:
        return empty
    delay = None if when is None or fault_time is None else max(0.0, when - fault_time)
    return {"isolated_kind": kind, "isolated_correctly": kind == fault_kind, "isolation_time_s": when,
            "isolation_delay_s": delay}  # fmt: skip
