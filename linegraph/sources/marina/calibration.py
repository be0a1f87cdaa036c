"""Sonar mounting and DVL axis sense from map sharpness (no DGPS).

A scan point with head angle ``a`` (rad, sonar head frame) and range ``r`` (m) lies in the
vehicle frame V at bearing ``beta = s*a + a0`` (``s`` = +1/-1 the rotation sense of the
head against V, ``a0`` the direction of the head's zero in V). Placed with the dead-reckoned
pose ``(x, y, psi)`` of its ping time::

    p_W = (x, y) + r (cos(psi + beta), sin(psi + beta))

Every point of every scan placed this way forms one map. With the right mounting the
marina's walls from different scans fall on top of each other; a wrong ``a0`` or ``s``
smears them. The score is the Shannon entropy (nats) of the normalised 2D histogram of all
points on a ``cell`` grid::

    H = -sum_c p_c ln p_c,    p_c = n_c / N

lower = sharper. The DVL's y sign is scored the same way (a mirrored sway smears the map
too). A constant compass offset only rotates the whole map and is not observable here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SweepResult:
    """Entropy ``H[i, j]`` for sense ``senses[i]`` and zero direction ``angles[j]`` (rad)."""

    senses: np.ndarray
    angles: np.ndarray
    H: np.ndarray

    def best(self) -> tuple[int, float, float]:
        i, j = np.unravel_index(np.argmin(self.H), self.H.shape)
        return int(self.senses[i]), float(self.angles[j]), float(self.H[i, j])


def map_entropy(px: np.ndarray, py: np.ndarray, cell: float = 0.5) -> float:
    """Entropy (nats) of the 2D histogram of points on a ``cell`` (m) grid."""
    ix = np.floor(px / cell).astype(np.int64)
    iy = np.floor(py / cell).astype(np.int64)
    key = (ix - ix.min()) * (iy.max() - iy.min() + 1) + (iy - iy.min())
    counts = np.bincount(key)
    p = counts[counts > 0] / px.size
    return float(-(p * np.log(p)).sum())


def place_points(poses: np.ndarray, head_angle: np.ndarray, r: np.ndarray, sense: float,
                 zero: float) -> tuple[np.ndarray, np.ndarray]:
    """World positions of points: ``poses`` (P, 3) at the ping times, head angle and range."""
    b = poses[:, 2] + sense * head_angle + zero
    return poses[:, 0] + r * np.cos(b), poses[:, 1] + r * np.sin(b)


def mounting_sweep(poses: np.ndarray, head_angle: np.ndarray, r: np.ndarray, angles: np.ndarray,
                   senses=(1.0, -1.0), cell: float = 0.5) -> SweepResult:
    """Entropy for every (sense, zero direction) candidate."""
    H = np.array([[map_entropy(*place_points(poses, head_angle, r, s, a), cell=cell) for a in angles]
                  for s in senses])
    return SweepResult(np.asarray(senses, float), np.asarray(angles, float), H)
