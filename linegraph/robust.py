"""Robust (M-estimator) kernels shared by the factor graphs and the filters.

Both kernels act on the whitened residual, ``d = sqrt(e^T R^-1 e)``, with the usual
95 %-efficiency constants (the kernel loses 5 % efficiency against least squares on Gaussian
data)::

    Huber:   w(d) = min(1, k / d),          k = 1.345
    Cauchy:  w(d) = 1 / (1 + d^2 / k^2),    k = 2.385

The factor graphs hand ``k`` to GTSAM's ``mEstimator`` (which applies the weight inside the
solver); the filters inflate the observation noise to ``R / w`` (:func:`robust_weight`).
"""

from __future__ import annotations

import numpy as np

from linegraph.errors import ConfigError

#: the 95 %-efficiency constants on whitened residuals
ROBUST_K = {"huber": 1.345, "cauchy": 2.385}


def check_kernel(kernel: str, error: type = ConfigError) -> str:
    """``kernel`` if it names a kernel of :data:`ROBUST_K`, else ``error`` (one line)."""
    if kernel not in ROBUST_K:
        raise error(f"unknown robust kernel {kernel!r} (use 'huber' or 'cauchy')")
    return kernel


def robust_weight(d2, kernel: str):
    """M-estimator weight at squared Mahalanobis distance ``d2`` (module docstring); a tiny
    weight (1e-6) for a non-finite distance. ``d2`` a float, or an array (weights elementwise)."""
    k = ROBUST_K[check_kernel(kernel)]
    if isinstance(d2, np.ndarray):
        if kernel == "huber":
            with np.errstate(divide="ignore", invalid="ignore"):  # k / 0 where d = 0, masked below
                d = np.sqrt(np.maximum(d2, 0.0))
                w = np.where(d <= k, 1.0, k / d)
        else:
            w = 1.0 / (1.0 + d2 / k ** 2)  # d2 >= 0 or NaN: no division by zero
        return np.where(np.isfinite(d2), w, 1e-6)
    if not np.isfinite(d2):
        return 1e-6
    if kernel == "huber":
        d = float(np.sqrt(max(d2, 0.0)))
        return 1.0 if d <= k else k / d
    return 1.0 / (1.0 + d2 / k ** 2)
