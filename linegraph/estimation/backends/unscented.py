"""The scaled unscented transform: sigma-point weights and the moments of the images, with
angles averaged on the circle (docs/METHOD.md §3).
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from linegraph.errors import ConfigError
from linegraph.geometry import wrap_angle


def ut_weights(n: int, alpha: Optional[float], beta: float = 2.0, kappa: float = 0.0):
    """Scaled unscented transform weights for an ``n``-dimensional (augmented) state.

    ``lambda = alpha^2 (n + kappa) - n``, ``c = n + lambda``, ``W0m = lambda / c``,
    ``W0c = W0m + 1 - alpha^2 + beta``, ``Wi = 1 / (2c)`` for the ``2n`` outer points
    (docs/METHOD.md §3). ``alpha=None`` picks ``alpha^2 = 3 / (n + kappa)`` so that ``c = 3``:
    the sigma points then sit ``sqrt(3)`` standard deviations out whatever the number of
    landmarks (a fixed alpha would push the pose points ever further out as the map grows,
    ``alpha sqrt(n)`` sigmas, far into the non-linearity of ``psi``).

    Returns ``(c, W0m, W0c, Wi, alpha2)``; ``W0m + 2 n Wi == 1``.
    """
    if n < 1:
        raise ConfigError(f"unscented transform needs n >= 1, got {n}")
    alpha2 = 3.0 / (n + kappa) if alpha is None else float(alpha) ** 2
    if alpha2 <= 0:
        raise ConfigError(f"alpha must be > 0, got {alpha}")
    lam = alpha2 * (n + kappa) - n
    c = n + lam
    if c <= 0:
        raise ConfigError(f"n + lambda must be > 0 (n={n}, alpha={alpha}, kappa={kappa})")
    W0m = lam / c
    W0c = W0m + 1.0 - alpha2 + beta
    Wi = 1.0 / (2.0 * c)
    return c, W0m, W0c, Wi, alpha2


def ut_moments(Y0: np.ndarray, Yplus: np.ndarray, Yminus: np.ndarray, angles: Sequence[int],
               W0m: float, W0c: float, Wi: float):
    """Mean and covariance of the unscented transform from the images of the sigma points.

    ``Y0`` (d,) is the image of the centre point; ``Yplus``/``Yminus`` (r, d) the images of
    the ``r`` pairs ``x +/- sqrt(c) L_k`` that do not map onto ``Y0`` (the others contribute
    ``Y0`` and are folded in exactly through the weights, see :class:`~linegraph.estimation.backends.ukf.UKFSlam`). Dimensions in
    ``angles`` are angles: every difference is wrapped and their mean is the *circular* mean
    ``atan2(sum W sin d, sum W cos d)`` of the wrapped deviations ``d`` from ``Y0`` (rotation
    invariance of the circular mean lets us centre on ``Y0``, which keeps the sums free of
    the cancellation a large negative ``W0m`` would cause)::

        d_i  = Y_i - Y0   (wrapped),   m = sum_i W_i d_i   (circular for angles)
        mean = Y0 + m
        cov  = sum_{i>0} Wi (d_i - m)(d_i - m)^T + W0c m m^T

    (the last term is the centre point's ``(Y0 - mean)(Y0 - mean)^T`` with ``W0c``; each
    folded point adds its ``Wi m m^T`` too).
    Returns ``(mean, cov, Dplus, Dminus)`` with the wrapped deviations ``d`` for the
    cross-covariance.
    """
    Dp = Yplus - Y0
    Dm = Yminus - Y0
    for a in angles:
        Dp[:, a] = wrap_angle(Dp[:, a])
        Dm[:, a] = wrap_angle(Dm[:, a])
    # the folded-in points (images == Y0, deviation 0) carry the rest of the weight: the mean
    # of the deviations only sees the 2r explicit points (and W0m/others times zero)
    m = Wi * (Dp.sum(axis=0) + Dm.sum(axis=0))
    n_explicit = 2 * Dp.shape[0]
    for a in angles:
        sin_sum = Wi * (np.sin(Dp[:, a]).sum() + np.sin(Dm[:, a]).sum())
        # weight of every point whose deviation is 0 (cos 0 = 1): all weights but the explicit ones
        cos_sum = Wi * (np.cos(Dp[:, a]).sum() + np.cos(Dm[:, a]).sum()) + (1.0 - n_explicit * Wi)
        m[a] = np.arctan2(sin_sum, cos_sum)
    Ep = Dp - m
    Em = Dm - m
    for a in angles:
        Ep[:, a] = wrap_angle(Ep[:, a])
        Em[:, a] = wrap_angle(Em[:, a])
    # centre (weight W0c) and folded points (total weight 1 - W0m - 2r Wi) all deviate by -m
    folded = 1.0 - W0m - n_explicit * Wi
    cov = Wi * (Ep.T @ Ep + Em.T @ Em) + (W0c + folded) * np.outer(m, m)
    mean = Y0 + m
    for a in angles:
        mean[a] = wrap_angle(mean[a])
    return mean, cov, Dp, Dm
