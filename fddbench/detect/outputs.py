"""Checks of a detector's output: one rule for the contract checks and the campaign's scorer.

Both reject the same outputs with the same words, so a plugin that passes ``check-detector``
does not fail later as an ``error`` row for a reason the check did not name.
"""

from __future__ import annotations

import math

import numpy as np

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
    with np.errstate(over="ignore"):  # a sum of finite values may overflow (_all_finite)
        for name, arr in out.arrays().items():
            a = np.asarray(arr)
            if a.ndim == 0 or a.shape[0] != n:
                return f"{name} has shape {a.shape}, expected ({n}, ...)"
            if a.dtype != bool and not _all_finite(a):
                first = int(np.argmax(~np.isfinite(a).reshape(n, -1).all(axis=1)))
                return f"{name} contains NaN or inf (first at sample {first})"
    return None


def _all_finite(a: np.ndarray) -> bool:
    """``np.all(np.isfinite(a))``; for floats, first from their sum (nan and inf propagate into
    it, so a finite sum means finite values), which allocates nothing: only a sum that is not
    finite (a bad value, or an overflow) needs the element-wise check."""
    if a.dtype.kind == "f" and math.isfinite(np.add.reduce(a, axis=None)):
        return True
    return bool(np.isfinite(a).all())
