"""Nearest-neighbour data association with the individual compatibility gate (docs/METHOD.md §3).

For an observation ``z`` (vehicle frame, covariance ``R``) and a landmark ``m`` (W, covariance
``P_m``) seen from a pose with covariance ``P_x``, the innovation is the line residual ``v``
(four-configuration logic included) and::

    S = H_x P_x H_x^T + H_m P_m H_m^T + R,       compatible  iff  v^T S^-1 v < chi2_2(alpha)

The nearest compatible landmark wins. Cross-covariances between pose and landmark are left
out (marginals only), which is what a factor graph offers cheaply; the filters may pass
``cross`` to include theirs. Extents matter too: a landmark only qualifies when the
observation's extent, placed in W, lies within ``max_gap`` of the landmark's extent along
the line -- two collinear walls with a gap between them stay two landmarks.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from linegraph.backends.config import AssociationConfig
from linegraph.geometry import interval_gap, project_interval, transform_points, union_intervals
from linegraph.line_model import linearise, residual
from linegraph.stream import Landmark, LineObservation


def observation_endpoints_world(pose: Sequence[float], obs: LineObservation) -> np.ndarray:
    """The observed segment's endpoints placed in W with ``pose``."""
    return transform_points(pose, obs.endpoints())


def extent_gap(landmark: Landmark, world_endpoints: np.ndarray) -> float:
    """Gap (m) along the landmark's line between its extent and the observed one (< 0: overlap)."""
    a = project_interval(landmark.line, landmark.endpoints)
    b = project_interval(landmark.line, world_endpoints)
    return interval_gap(a, b)


def merge_extent(landmark: Landmark, world_endpoints: np.ndarray) -> np.ndarray:
    """New landmark endpoints: the union of its extent and the observed one, on its line."""
    line = landmark.line
    a = project_interval(line, landmark.endpoints)
    b = project_interval(line, world_endpoints)
    lo, hi = union_intervals([a, b], max_gap=np.inf)[0]
    theta = float(line[1])
    n = np.array([np.cos(theta), np.sin(theta)])
    t = np.array([-n[1], n[0]])
    foot = float(line[0]) * n
    return np.stack([foot + lo * t, foot + hi * t])


def mahalanobis(pose, pose_cov, landmark_line, landmark_cov, obs: LineObservation,
                pose_coords: str = "local", cross: Optional[np.ndarray] = None) -> tuple[float, np.ndarray]:
    """``(v^T S^-1 v, v)`` for one observation against one landmark.

    ``cross`` is the optional 3x2 pose-landmark cross-covariance (filters).
    """
    v, Hx, Hm = linearise(pose, landmark_line, obs.z, pose_coords=pose_coords)
    S = Hx @ pose_cov @ Hx.T + Hm @ landmark_cov @ Hm.T + obs.R
    if cross is not None:
        C = Hx @ cross @ Hm.T
        S = S + C + C.T
    try:
        d2 = float(v @ np.linalg.solve(S, v))
    except np.linalg.LinAlgError:
        return np.inf, v
    return (d2 if np.isfinite(d2) else np.inf), v


def extent_gaps(lines: np.ndarray, endpoints: np.ndarray, world_endpoints: np.ndarray) -> np.ndarray:
    """:func:`extent_gap` of one observed extent against several landmarks at once: ``lines``
    (C, 2), their extents ``endpoints`` (C, 2, 2). Along each landmark's direction
    ``t = (-sin theta, cos theta)`` the gap is ``max(lo_a, lo_b) - min(hi_a, hi_b)``."""
    tx, ty = -np.sin(lines[:, 1]), np.cos(lines[:, 1])
    a = endpoints[:, :, 0] * tx[:, None] + endpoints[:, :, 1] * ty[:, None]                  # (C, 2)
    b = world_endpoints[None, :, 0] * tx[:, None] + world_endpoints[None, :, 1] * ty[:, None]  # (C, 2)
    return np.maximum(a.min(axis=1), b.min(axis=1)) - np.minimum(a.max(axis=1), b.max(axis=1))


def associate(
    pose: Sequence[float],
    pose_cov: np.ndarray,
    landmarks: Sequence[Landmark],
    observations: Sequence[LineObservation],
    config: AssociationConfig = AssociationConfig(),
    landmark_cov: Optional[Callable[[Landmark], np.ndarray]] = None,
    pose_coords: str = "local",
    lines: Optional[np.ndarray] = None,
    landmark_line: Optional[Callable[[int], np.ndarray]] = None,
) -> list[Optional[int]]:
    """Index into ``landmarks`` of each observation's nearest compatible landmark, or ``None``.

    ``landmark_cov`` returns a landmark's current 2x2 covariance (default: ``lm.cov``); it is
    called only for landmarks that pass the coarse pre-gate and the extent test, so a backend
    whose marginals are expensive (iSAM2) computes few of them. ``lines`` (M, 2) are the lines
    the coarse pre-gate tests (default: every ``lm.line``; a backend keeps them as one array
    so a step does not rebuild it); ``landmark_line(i)`` returns landmark ``i``'s current line
    for the tests after the pre-gate (default ``lm.line``: a backend whose ``lines`` may lag
    the solver refreshes the candidates there, so only the pre-gate sees a lagging line).
    """
    get_cov = landmark_cov or (lambda lm: lm.cov)
    get_line = landmark_line or (lambda i: landmarks[i].line)
    cov_cache: dict[int, np.ndarray] = {}
    line_cache: dict[int, np.ndarray] = {}
    threshold = config.threshold
    result: list[Optional[int]] = []
    if not landmarks:
        return [None] * len(observations)
    if lines is None:
        lines = np.array([lm.line for lm in landmarks])
    for obs in observations:
        world_pts = observation_endpoints_world(pose, obs)
        # coarse pre-gate on the residual against every landmark at once (the form facing z)
        e = residual(pose, lines, obs.z)
        candidates = np.flatnonzero((np.abs(e[:, 0]) < config.coarse_rho) & (np.abs(e[:, 1]) < config.coarse_theta))
        best, best_d2 = None, threshold
        if candidates.size:
            for i in candidates:
                if i not in line_cache:
                    line_cache[i] = np.asarray(get_line(int(i)), dtype=float)
            cand_lines = np.array([line_cache[i] for i in candidates])
            ends = np.array([landmarks[i].endpoints for i in candidates], dtype=float)
            # ~(gap > max_gap), not gap <= max_gap: a NaN gap passes, as it did one at a time
            candidates = candidates[~(extent_gaps(cand_lines, ends, world_pts) > config.max_gap)]
        for i in candidates:
            if i not in cov_cache:
                cov_cache[i] = get_cov(landmarks[i])
            d2, _ = mahalanobis(pose, pose_cov, line_cache[i], cov_cache[i], obs, pose_coords)
            if d2 < best_d2:
                best, best_d2 = int(i), d2
        result.append(best)
    return result
