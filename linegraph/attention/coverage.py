"""Where the sonar has already looked: a coverage grid in the map frame (beyond the thesis).

The salience map and the information gain of :mod:`~linegraph.attention.information` score
only walls already mapped; space never inside the sonar's field of view scores nothing,
however much structure it may hold (pier C: the unmapped pillars beside the outbound leg).
This module keeps the cells of a square grid of spacing ``s`` in W that some sonar frame has
covered -- within ``max_range`` and within ``fov/2`` of the sonar axis ``psi + pan`` -- and
answers, for candidate pans, the fraction ``f(c)`` of the wedge at pan ``c`` not yet covered.

Cells are ``(floor(x / s), floor(y / s))``; a wedge is represented by a fixed set of sample
points of about one per cell (rings every ``s`` in range, points every ``s`` along each ring),
so ``f(c)`` is the fraction of those points whose cell was never covered. Occlusion is
ignored: a wall hides what lies behind it, but on the piers the walls are thin and what lies
behind is within range of another pass.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from linegraph.errors import ConfigError


def wedge_points(fov: float, max_range: float, spacing: float) -> np.ndarray:
    """``(M, 2)`` sample points of the wedge at pan 0 in the sensor frame: rings at ranges
    ``s/2, 3s/2, ...`` below ``max_range``, each with ``ceil(r fov / s)`` points spread evenly
    over the bearings ``[-fov/2, fov/2]`` (about one point per cell of area ``s^2``)."""
    if not (np.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"coverage spacing must be > 0 m, got {spacing}")
    pts = []
    for r in np.arange(0.5 * spacing, max_range, spacing):
        n = max(1, int(np.ceil(r * fov / spacing)))
        b = (np.arange(n) + 0.5) / n * fov - 0.5 * fov
        pts.append(np.column_stack([r * np.cos(b), r * np.sin(b)]))
    return np.vstack(pts) if pts else np.zeros((0, 2))


class Coverage:
    """The set of covered cells; :meth:`add` one frame, :meth:`unseen_fraction` for candidates."""

    def __init__(self, fov: float, max_range: float, spacing: float):
        self.spacing, self.max_range = float(spacing), float(max_range)
        self.template = wedge_points(float(fov), float(max_range), self.spacing)
        self.reset()

    def reset(self) -> None:
        self._seen = np.zeros(0, dtype=np.int64)  # sorted cell keys

    def points(self, pose, pans) -> np.ndarray:
        """``(C, M, 2)`` the template points turned to ``psi + pan`` at ``pose`` (W)."""
        a = float(pose[2]) + np.asarray(pans, dtype=float).reshape(-1, 1)
        c, s = np.cos(a), np.sin(a)
        tx, ty = self.template[:, 0], self.template[:, 1]
        return np.stack([pose[0] + c * tx - s * ty, pose[1] + s * tx + c * ty], axis=-1)

    def _keys(self, pose, pans) -> np.ndarray:
        """``(C, M)`` cell keys of the template points turned to ``psi + pan`` at ``pose``."""
        p = self.points(pose, pans)
        ix = np.floor(p[..., 0] / self.spacing).astype(np.int64)
        iy = np.floor(p[..., 1] / self.spacing).astype(np.int64)
        return (ix << 32) + (iy & 0xFFFFFFFF)

    def add(self, pose, pan: float) -> None:
        """Mark the wedge the sonar covered at ``pose`` (W) with the reached ``pan``."""
        self._seen = np.union1d(self._seen, self._keys(pose, [pan]).ravel())

    def covered(self, points) -> np.ndarray:
        """Whether the cell of each point ``(..., 2)`` (W) was covered by some frame."""
        p = np.asarray(points, dtype=float)
        ix = np.floor(p[..., 0] / self.spacing).astype(np.int64)
        iy = np.floor(p[..., 1] / self.spacing).astype(np.int64)
        return np.isin((ix << 32) + (iy & 0xFFFFFFFF), self._seen)

    def unseen_in_reach(self, pose, pans, course: Optional[float]) -> np.ndarray:
        """``(C,)`` mean over each wedge's points of ``w (1 - covered)``, with ``w`` the share of
        the time a point stays within ``max_range`` if the vehicle goes on along ``course``:
        for a point ``a`` ahead and ``l`` beside the track, ``h = sqrt(r^2 - l^2)``,
        ``w = (max(0, a + h) - max(0, a - h)) / 2r`` -- 1 well ahead, 0 once passed out of reach.
        A wall mapped where the vehicle is going is seen again on the following frames and
        passed within range; one mapped behind is not. ``course`` ``None`` (standing still): ``w = 1``."""
        pts = self.points(pose, pans)
        unseen = ~self.covered(pts)
        if course is None:
            return unseen.mean(axis=1)
        d = pts - np.asarray(pose[:2], dtype=float)
        a = d[..., 0] * np.cos(course) + d[..., 1] * np.sin(course)
        l = -d[..., 0] * np.sin(course) + d[..., 1] * np.cos(course)
        h = np.sqrt(np.maximum(self.max_range ** 2 - l ** 2, 0.0))
        w = (np.maximum(0.0, a + h) - np.maximum(0.0, a - h)) / (2 * self.max_range)
        return (w * unseen).mean(axis=1)

    def unseen_fraction(self, pose, pans) -> np.ndarray:
        """``(C,)`` fraction of the wedge at each pan never covered by an earlier frame."""
        if not len(self.template):
            return np.zeros(len(np.atleast_1d(pans)))
        return 1.0 - np.isin(self._keys(pose, pans), self._seen).mean(axis=1)
