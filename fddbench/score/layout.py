"""Layout of the compiled scorer's result (:func:`fddbench.score.kernels.score_counts`).

Apart from the kernel so that the scorer reads it without importing numba.
"""

from __future__ import annotations

#: Layout of the vector returned by :func:`score_counts` (NaN where a value does not exist).
FIELDS = (
    "n_pre",  # samples with t < t_f - tol (all of a fault-free run)
    "detection_time",  # start of the first alarm episode at or after t_f - tol
    "episodes_pre",  # alarm episodes starting before t_f - tol (every one of a fault-free run)
    "onsets_pre",  # raw alarm onsets before t_f - tol (every one of a fault-free run)
    "alarm_pre",  # alarm samples among the n_pre
    "alarm_post",  # alarm samples from t_f - tol on (the n - n_pre others)
    "convergence",  # t_c - t_f of the convergence time (before max(0, .)) [s]
    "within_pre",  # pre-fault samples with |x4_hat - x4| <= 3 sqrt(max(P44, 0))
    "window_start",  # first index of the post-fault consistency window
    "window_stop",  # one past its last index
    "within_window",  # window samples inside 3 sigma
    "increasing",  # 1.0 when t is strictly increasing (the windows are then index ranges)
    "sq_error_pre",  # sum of (x4_hat - x4)^2 over the n_pre first samples, as numpy sums it
    "sq_error_post",  # ... over the others
    "nees_window",  # sum of (x4_hat - x4)^2 / max(P44, 1e-300) over the consistency window
)
