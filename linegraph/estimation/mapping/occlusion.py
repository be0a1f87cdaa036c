"""Detection probability of mapped lines with the map itself as occluders (docs/METHOD.md §3).

The GM-PHD's missed-detection term keeps ``(1 - p_D) w`` of a component: a line predicted in
view but not seen is gone in a frame or two. Predicting "in view" from the *infinite* line
crossing the sensor's sector (:func:`linegraph.estimation.mapping.phd.detection_probability`) says yes
far too often -- the extension of a wall crosses the sector much more often than the wall.
Here the mapper's own extracted lines are the occluders: in a convex room they bound every
wall to its true extent, so this is the sensor footprint of the *estimated* map, no ground
truth needed.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from linegraph.geometry import line_distance, wrap_angle

#: d_h angle scale for "an occluder is the line itself": 10 deg counts as one metre (docs/METHOD.md §0)
SAME_LINE_H = np.deg2rad(10.0)


def occlusion_detection(pose: Sequence[float], means: np.ndarray, occluders: np.ndarray, p_detection: float,
                        max_range: float, fov: float, min_length: float, samples: int = 41,
                        same_line: float = 0.3) -> np.ndarray:
    """``p_D`` (J,) of lines ``means`` (J, 2) in W seen from ``pose`` with ``occluders`` (I, 2) lines in W.

    Points ``p_k`` are sampled on each line's chord inside the range disc: with ``rho_c`` the
    sensor's distance to the line and ``half = sqrt(max_range^2 - rho_c^2)``, ``samples``
    points evenly over ``[-half, half]`` along it (spacing ``delta = 2 half / (samples - 1)``).
    ``p_k`` is visible when its bearing from the sensor ``c`` lies within half the field of
    view and no occluder ``i`` separates it from ``c``:
    ``sign(n_i . c - rho_i) == sign(n_i . p_k - rho_i)``. An occluder within ``d_h <
    same_line`` (:data:`SAME_LINE_H` = 1 m) of the line is the line itself and is skipped.
    ``p_D = p_detection`` when ``|rho_c| < max_range`` and ``delta * #visible >= min_length``,
    else 0.
    """
    means = np.atleast_2d(np.asarray(means, dtype=float)).reshape(-1, 2)
    J = len(means)
    if J == 0:
        return np.zeros(0)
    x, y, psi = (float(v) for v in pose)
    c = np.array([x, y])
    n = np.stack([np.cos(means[:, 1]), np.sin(means[:, 1])], axis=1)
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    rho_c = means[:, 0] - n @ c                                   # distance of the sensor to each line
    half = np.sqrt(np.maximum(max_range ** 2 - rho_c ** 2, 0.0))
    u = np.linspace(-1.0, 1.0, samples)
    along = u[None, :] * half[:, None]                            # J x K
    pts = (c + rho_c[:, None] * n)[:, None, :] + along[..., None] * t[:, None, :]   # J x K x 2
    rel = pts - c
    bearing = wrap_angle(np.arctan2(rel[..., 1], rel[..., 0]) - psi)
    vis = np.abs(bearing) <= 0.5 * fov
    occluders = np.asarray(occluders, dtype=float).reshape(-1, 2)
    if len(occluders):
        vis &= ~_occluded(pts, c, means, occluders, same_line)
    delta = 2.0 * half / (samples - 1)
    seen = (np.abs(rho_c) < max_range) & (vis.sum(axis=1) * delta >= min_length)
    return np.where(seen, p_detection, 0.0)


def _occluded(pts: np.ndarray, c: np.ndarray, means: np.ndarray, occluders: np.ndarray,
              same_line: float) -> np.ndarray:
    """``(J, K)``: some occluder other than line ``j`` itself lies between ``c`` and ``pts[j, k]``."""
    J = len(means)
    no = np.stack([np.cos(occluders[:, 1]), np.sin(occluders[:, 1])], axis=1)
    side_c = no @ c - occluders[:, 0]                          # I
    side_p = np.einsum("jkd,id->jki", pts, no) - occluders[:, 0]
    cut = np.sign(side_p) != np.sign(side_c)[None, None, :]   # J x K x I
    same = line_distance(np.repeat(means, len(occluders), axis=0), np.tile(occluders, (J, 1)),
                         h=SAME_LINE_H).reshape(J, len(occluders)) < same_line
    cut &= ~same[:, None, :]
    return cut.any(axis=2)
