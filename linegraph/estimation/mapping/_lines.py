"""Line arithmetic in W shared by the mappers: observations to W, flip-aware differences.

Comparing two lines in the same frame is the observation model of docs/METHOD.md §2
(:mod:`linegraph.line_model`) seen from the origin (pose zero): the predicted line is
compared in the form whose normal faces the measured one, so ``(rho, theta)`` and
``(-rho, theta + pi)`` of one line give a zero difference and lines through (or near) the
origin stay continuous::

    dtheta = wrap(theta_m - theta_z);  s = -1 if |dtheta| > pi/2 else +1
    e = (s rho_m - rho_z, wrap(theta_m + (s < 0) pi - theta_z)),   de/dm = diag(s, 1)
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from linegraph.geometry import wrap_angle
from linegraph.line_model import linearise, to_world
from linegraph.stream import LineObservation

#: the pose the mappers' W-frame comparisons are made from
ORIGIN = np.zeros(3)


def line_difference(means: np.ndarray, z: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Flip-aware differences ``e = h(m) - z`` (J, 2) of ``J`` lines from one line ``z``,
    with the sign ``s`` (J,) of the form used (the Jacobian is ``diag(s, 1)``)."""
    e, _, H_m = linearise(ORIGIN, np.atleast_2d(np.asarray(means, dtype=float)), z)
    return e, H_m[:, 0, 0]


def flip_cov(covs: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``diag(s, 1) C diag(s, 1)``: the covariance of a line written in its other form when
    ``s = -1`` (only the off-diagonal changes sign)."""
    out = np.array(covs, dtype=float, copy=True)
    out[..., 0, 1] *= s
    out[..., 1, 0] *= s
    return out


def canonicalise(means: np.ndarray, covs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lines to ``rho >= 0``, ``theta`` wrapped, covariances following the flip."""
    means = np.array(means, dtype=float, copy=True)
    neg = means[:, 0] < 0
    means[neg, 0] *= -1.0
    means[:, 1] = wrap_angle(np.where(neg, means[:, 1] + np.pi, means[:, 1]))
    return means, flip_cov(covs, np.where(neg, -1.0, 1.0))


def observation_to_world(pose: Sequence[float], obs: LineObservation) -> tuple[np.ndarray, np.ndarray]:
    """A vehicle-frame observation in W on a *known* pose: ``z_W = g(z)``, ``R_W = G_z R G_z^T``."""
    zw, _, Gz = to_world(pose, obs.z)
    return zw, Gz @ np.asarray(obs.R, dtype=float) @ Gz.T


def inv2(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and determinant of a stack of 2x2 matrices (closed form, vectorised)."""
    a, b, c, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
    det = a * d - b * c
    inv = np.empty_like(S)
    inv[..., 0, 0] = d / det
    inv[..., 0, 1] = -b / det
    inv[..., 1, 0] = -c / det
    inv[..., 1, 1] = a / det
    return inv, det
