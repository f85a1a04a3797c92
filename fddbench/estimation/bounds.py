"""The built-in filters' projection bounds, shared by the compiled kernels and the reference."""

from __future__ import annotations

#: |x3| bound of the projection: below 1, so the valve-flow derivative 1 / sqrt(1 - |x3|) of the
#: Jacobian stays finite (a chamber at full supply pressure makes the covariance blow up).
X3_MAX = 0.95
#: x4 bounds: wide enough that no healthy estimate reaches them (the paper EKF wanders to ~2.5).
X4_MIN, X4_MAX = -2.0, 4.0
