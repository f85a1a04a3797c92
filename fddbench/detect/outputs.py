"""Checks of a detector's output: one rule for the contract checks and the campaign's scorer.

Both reject the same outputs with the same words, so a plugin that passes ``check-detector``
does not fail later as an ``error`` row for a reason the check did not name. An output of the
right shapes whose values turn non-finite, or whose variances turn negative or pass
:data:`VARIANCE_BOUND`, has *diverged* from that sample on (:func:`divergence`): a campaign
scores the samples before it, so an alarm raised before the blow-up still counts.
"""

from __future__ import annotations

import math

import numpy as np

from ..aot import all_within, compiled_unchecked
from ..detector import DetectorOutput


def output_problem(out: object, n: int) -> str | None:
    """What makes ``out`` unusable for a trial of ``n`` samples.

    Parameters
    ----------
    out : object
        What a detector's ``run`` returned.
    n : int
        The trial's number of samples.

    Returns
    -------
    str or None
        One line naming the first problem (every per-sample array needs ``n`` rows and finite
        values), or None for a usable output.
    """
    if not isinstance(out, DetectorOutput):
        return f"run() returned {type(out).__name__}, expected DetectorOutput"
    if out.fault_class is not None and not (
        isinstance(out.fault_class, str) and 0 < len(out.fault_class) <= 64
    ):
        return f"fault_class must be a short string naming a fault kind, got {out.fault_class!r}"
    t = out.threshold
    if t is not None and (isinstance(t, bool) or not isinstance(t, int | float) or math.isnan(t)):
        return f"threshold must be a number (the native threshold on indicator), got {t!r}"
    for name, arr in out.arrays().items():
        problem = array_problem(name, arr, n)
        if problem is not None:
            return problem
    if out.fault_labels is not None:
        return labels_problem(out.fault_labels, n)
    return None


def labels_problem(labels: object, n: int) -> str | None:
    """What is wrong with a ``fault_labels`` array: 1-D, ``n`` short strings (None: nothing)."""
    if not isinstance(labels, np.ndarray | list | tuple):
        return f"fault_labels is a {type(labels).__name__}, expected an array of {n} strings"
    a = np.asarray(labels, dtype=object)
    if a.ndim != 1 or a.shape[0] != n:
        return f"fault_labels has shape {a.shape}, expected ({n},)"
    kinds = set(a.tolist())
    bad = next((k for k in kinds if not (isinstance(k, str) and len(k) <= 64)), None)
    if bad is not None or len(kinds) > 64:
        return f"fault_labels holds {bad!r}: expected short strings (a fault kind, or '' for none)"
    return None


#: The arrays with one column per state; every other per-sample array has one value per sample.
_TWO_D = ("states", "state_variances")


def array_problem(name: str, arr: object, n: int) -> str | None:
    """What is wrong with one per-sample array of an output, strictly (None: nothing).

    ``alarm`` must be a 1-D bool array of ``n`` values (a float alarm's NaN would read as True);
    ``states`` and ``state_variances`` 2-D real arrays of ``n`` rows; every other array 1-D real
    (integer or float, not complex, bool, object or text) of ``n`` values. Non-finite values
    of a real array are not a problem here: they mark a divergence (:func:`divergence`).
    """
    if not isinstance(arr, np.ndarray | list | tuple):
        return f"{name} is a {type(arr).__name__}, expected a numpy array of {n} samples"
    try:
        a = np.asarray(arr)
    except (ValueError, TypeError) as exc:  # ragged lists
        return f"{name} is not an array ({str(exc)[:100]})"
    want = 2 if name in _TWO_D else 1
    if a.ndim != want or a.shape[0] != n:
        expected = f"({n}, k)" if want == 2 else f"({n},)"
        return f"{name} has shape {a.shape}, expected {expected}"
    if name == "alarm":
        if a.dtype != np.bool_:
            return f"alarm has dtype {a.dtype}, expected bool (one True/False per sample)"
    elif a.dtype.kind not in "fiu":
        return f"{name} has dtype {a.dtype}, expected real numbers (float)"
    return None


#: Largest variance (of ``variance`` or any ``state_variances`` column, in its state's units
#: squared) a filter that has not diverged reports: 1e10 is ~1e10 times the built-ins' initial
#: x4 variance and far beyond any physical state's range; a covariance past it is a blow-up.
VARIANCE_BOUND = 1e10


def divergence(out: DetectorOutput, n: int) -> tuple[int, str] | None:
    """The first sample from which ``out`` has diverged, and what went wrong there.

    Parameters
    ----------
    out : DetectorOutput
        An output that passed :func:`output_problem`.
    n : int
        The trial's number of samples.

    Returns
    -------
    (int, str) or None
        ``(k, what)``: every float array is finite, and every variance in ``[0, VARIANCE_BOUND]``,
        on samples ``0 .. k-1`` but not at ``k``; None when that holds on all ``n`` samples.
    """
    first, what = n, ""
    within = compiled_unchecked("all_within")
    for name, arr in out.arrays().items():
        a = np.asarray(arr)
        if a.dtype == bool or a.dtype.kind not in "fiu" or a.size == 0:
            continue
        ranged = name in ("variance", "state_variances")
        # The usual case without a temporary array (nor warning): every value finite (and in range).
        if all_within(a, 0.0 if ranged else -math.inf, VARIANCE_BOUND if ranged else math.inf, within):
            continue
        with np.errstate(over="ignore", invalid="ignore"):
            rows = a.reshape(n, -1)
            bad = ~np.isfinite(rows).all(axis=1)
            if ranged:
                bad |= ((rows < 0) | (rows > VARIANCE_BOUND)).any(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            if k < first:
                finite = bool(np.isfinite(rows[k]).all())
                first = k
                what = f"{name} {'left [0, 1e10]' if finite else 'non-finite'}"
    return None if first == n else (first, what)


def head_of(out: DetectorOutput, k: int) -> DetectorOutput:
    """``out`` restricted to its first ``k`` samples (what a diverged run is scored on)."""
    import dataclasses

    def cut(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.asarray(a)[:k]

    return dataclasses.replace(
        out,
        alarm=np.asarray(out.alarm)[:k],
        indicator=np.asarray(out.indicator)[:k],
        estimate=cut(out.estimate),
        variance=cut(out.variance),
        states=cut(out.states),
        state_variances=cut(out.state_variances),
        traces={name: np.asarray(v)[:k] for name, v in out.traces.items()},
    )
