"""Shared numerical kernels of the filters: Jacobian, transition matrices, (A-)EKF loops."""
