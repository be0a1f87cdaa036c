"""Data association (docs/METHOD.md §3): nearest neighbour with the individual compatibility
gate, and joint compatibility (JCBB) over a keyframe's lines.

For an observation ``z`` (vehicle frame, covariance ``R``) and a landmark ``m`` (W, covariance
``P_m``) seen from a pose with covariance ``P_x``, the innovation is the line residual ``v``
(four-configuration logic included) and::

    S = H_x P_x H_x^T + H_m P_m H_m^T + R,       compatible  iff  v^T S^-1 v < chi2_2(alpha)

The nearest compatible landmark wins. Cross-covariances between pose and landmark are left
out (marginals only), which is what a factor graph offers cheaply; the filters may pass
``cross`` to include theirs. Extents matter too: a landmark only qualifies when the
observation's extent, placed in W, lies within ``max_gap`` of the landmark's extent along
the line -- two collinear walls with a gap between them stay two landmarks.

Before any covariance (or fresh line) is read, two vectorised pre-gates over every landmark
at once discard the hopeless ones: the coarse residual gate, and the extent test on the lines
as the caller last stored them with ``max_gap + EXTENT_SLACK``. Along a quay the infinite
lines of the finger ends and of the quay face pass the residual gate for kilometres; without
the extent pre-gate each step would refresh all of them, a cost that grows with the survey.

With ``config.sided`` a landmark is one face of a wall, seen only from its front: the caller
passes each landmark's front normal (``fronts``, the W angle of the normal pointing to where
it was first seen from, :func:`front_normal`) and a landmark the vehicle stands behind --
offset along the front normal below ``-sided_margin`` -- is no candidate
(:func:`behind_faces`). Without it the observation of a pillar's unmapped far face is
nearest to the landmark of its mapped near face, a pillar's width away.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from linegraph.estimation.backends.config import AssociationConfig
from linegraph.geometry import common_part_offsets, interval_gap, project_interval, transform_points, union_intervals
from linegraph.line_model import linearise, residual, to_world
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


def innovation(pose, pose_cov, landmark_line, landmark_cov, obs: LineObservation, pose_coords: str = "local",
               cross: Optional[np.ndarray] = None) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``(v^T S^-1 v, v, H_x, H_m)`` for one observation against one landmark (module docstring);
    ``inf`` when ``S`` is singular or the result is not finite. ``cross`` is the optional 3x2
    pose-landmark cross-covariance (filters)."""
    v, Hx, Hm = linearise(pose, landmark_line, obs.z, pose_coords=pose_coords)
    S = Hx @ pose_cov @ Hx.T + Hm @ landmark_cov @ Hm.T + obs.R
    if cross is not None:
        C = Hx @ cross @ Hm.T
        S = S + C + C.T
    try:
        d2 = float(v @ np.linalg.solve(S, v))
    except np.linalg.LinAlgError:
        return np.inf, v, Hx, Hm
    return (d2 if np.isfinite(d2) else np.inf), v, Hx, Hm


def mahalanobis(pose, pose_cov, landmark_line, landmark_cov, obs: LineObservation,
                pose_coords: str = "local", cross: Optional[np.ndarray] = None) -> tuple[float, np.ndarray]:
    """``(v^T S^-1 v, v)`` for one observation against one landmark (:func:`innovation`)."""
    d2, v, _, _ = innovation(pose, pose_cov, landmark_line, landmark_cov, obs, pose_coords, cross)
    return d2, v


def front_normal(pose: Sequence[float], line: Sequence[float]) -> float:
    """The W angle of the normal of ``line`` ``(rho, theta)`` that points to ``pose``'s side:
    ``theta`` when ``x cos theta + y sin theta - rho >= 0``, else ``theta + pi``."""
    offset = pose[0] * np.cos(line[1]) + pose[1] * np.sin(line[1]) - line[0]
    return float(line[1] if offset >= 0 else line[1] + np.pi)


def behind_faces(pose: Sequence[float], lines: np.ndarray, fronts: np.ndarray, margin: float) -> np.ndarray:
    """Whether ``pose`` stands behind each face (M,): its offset from line ``(rho, theta)``
    along the front normal ``phi``, ``sign(cos(theta - phi)) (x cos theta + y sin theta - rho)``,
    is below ``-margin``. The sign makes it independent of the line's form; a NaN front
    (unknown) is never behind."""
    c, s = np.cos(lines[:, 1]), np.sin(lines[:, 1])
    offset = np.sign(np.cos(lines[:, 1] - fronts)) * (pose[0] * c + pose[1] * s - lines[:, 0])
    return offset < -margin


def extent_gaps(lines: np.ndarray, endpoints: np.ndarray, world_endpoints: np.ndarray) -> np.ndarray:
    """:func:`extent_gap` of one observed extent against several landmarks at once: ``lines``
    (C, 2), their extents ``endpoints`` (C, 2, 2). Along each landmark's direction
    ``t = (-sin theta, cos theta)`` the gap is ``max(lo_a, lo_b) - min(hi_a, hi_b)``."""
    tx, ty = -np.sin(lines[:, 1]), np.cos(lines[:, 1])
    a = endpoints[:, :, 0] * tx[:, None] + endpoints[:, :, 1] * ty[:, None]                  # (C, 2)
    b = world_endpoints[None, :, 0] * tx[:, None] + world_endpoints[None, :, 1] * ty[:, None]  # (C, 2)
    return np.maximum(a.min(axis=1), b.min(axis=1)) - np.minimum(a.max(axis=1), b.max(axis=1))


def mapped_face(world_endpoints: np.ndarray, front: float, extents: np.ndarray, fronts: np.ndarray,
                absorb: tuple[float, float]) -> Optional[int]:
    """The stored face an unmatched observed segment lies on (``association.absorb``), or None.

    ``world_endpoints`` (2, 2) and ``front`` (its front normal's W angle) describe the observed
    line; ``extents`` (M, 2, 2) and ``fronts`` (M,) the faces. A face qualifies when it faces
    the same way, ``cos(front_i - front) > 0``, and the observed segment lies within
    ``absorb = (angle deg, distance m)`` of its line over their common part
    (:func:`~linegraph.geometry.common_part_offsets`); of several, the nearest on average.
    """
    same = np.flatnonzero(np.cos(np.asarray(fronts, dtype=float) - front) > 0)
    max_angle, max_distance = float(np.deg2rad(absorb[0])), float(absorb[1])
    best, best_offset = None, np.inf
    for i in same:
        off = common_part_offsets(extents[i], world_endpoints, max_angle)
        if off is not None and np.all(off <= max_distance) and off.mean() < best_offset:
            best, best_offset = int(i), float(off.mean())
    return best


def observation_face(pose: Sequence[float], obs: LineObservation, extents: np.ndarray, fronts: np.ndarray,
                     absorb: tuple[float, float]) -> Optional[int]:
    """:func:`mapped_face` of an observation seen from ``pose``: its endpoints placed in W and
    the W normal of its line towards ``pose``."""
    line, _, _ = to_world(pose, obs.z)
    return mapped_face(observation_endpoints_world(pose, obs), front_normal(pose, line), extents, fronts, absorb)


#: metres added to ``max_gap`` in the extent pre-gate on stored lines: a stored line lags the
#: solver by a direction change ``d theta``, which moves a gap by at most ``|d theta|`` times the
#: distance between the endpoints compared (0.01 rad over 100 m is 1 m); the exact test on the
#: fresh line follows, so the slack only has to keep every landmark the exact test would keep
EXTENT_SLACK = 5.0


def chi2_even_quantile(alpha: float, dof: int) -> float:
    """``chi2_dof(alpha)`` for an even ``dof = 2n``, whose CDF has the closed form
    ``F(x) = 1 - exp(-x/2) sum_{k<n} (x/2)^k / k!``; inverted by bisection (no statistics library)."""
    n = dof // 2

    def cdf(x: float) -> float:
        h, term, acc = x / 2.0, 1.0, 1.0
        for k in range(1, n):
            term *= h / k
            acc += term
        return 1.0 - np.exp(-h) * acc

    lo, hi = 0.0, 2.0 * dof + 50.0
    while cdf(hi) < alpha:
        hi *= 2.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < alpha else (lo, mid)
    return 0.5 * (lo + hi)


def _gated(pose, obs: LineObservation, landmarks, lines: np.ndarray, extents: np.ndarray,
           config: AssociationConfig, get_line: Callable[[int], np.ndarray], line_cache: dict,
           behind: Optional[np.ndarray] = None) -> np.ndarray:
    """Indices of the landmarks that pass the pre-gates on the stored ``lines`` (M, 2) and
    ``extents`` (M, 2, 2) -- every landmark at once, the form facing ``z`` (module docstring),
    and not ``behind`` (M,) when given -- and then the extent test on their current lines
    (``get_line``, cached in ``line_cache``)."""
    world_pts = observation_endpoints_world(pose, obs)
    e = residual(pose, lines, obs.z)
    near = (np.abs(e[:, 0]) < config.coarse_rho) & (np.abs(e[:, 1]) < config.coarse_theta)
    candidates = np.flatnonzero(near if behind is None else near & ~behind)
    if not candidates.size:
        return candidates
    stale_gaps = extent_gaps(lines[candidates], extents[candidates], world_pts)
    candidates = candidates[~(stale_gaps > config.max_gap + EXTENT_SLACK)]
    if not candidates.size:
        return candidates
    for i in candidates:
        if i not in line_cache:
            line_cache[i] = np.asarray(get_line(int(i)), dtype=float)
    cand_lines = np.array([line_cache[i] for i in candidates])
    ends = np.array([landmarks[i].endpoints for i in candidates], dtype=float)
    # ~(gap > max_gap), not gap <= max_gap: a NaN gap passes, as it did one at a time
    return candidates[~(extent_gaps(cand_lines, ends, world_pts) > config.max_gap)]


def _compatible(pose, pose_cov, landmarks, obs, config, lines, extents, get_line, get_cov, caches,
                pose_coords, behind=None) -> list:
    """``[(landmark index, d2, v, H_x, H_m, P_m)]`` of the individually compatible landmarks, nearest first."""
    line_cache, cov_cache = caches
    out = []
    for i in _gated(pose, obs, landmarks, lines, extents, config, get_line, line_cache, behind):
        if i not in cov_cache:
            cov_cache[i] = get_cov(landmarks[i])
        d2, v, Hx, Hm = innovation(pose, pose_cov, line_cache[i], cov_cache[i], obs, pose_coords)
        if d2 < config.threshold:
            out.append((int(i), d2, v, Hx, Hm, cov_cache[i]))
    return sorted(out, key=lambda c: c[1])


def _behind(pose, lines: np.ndarray, fronts: Optional[np.ndarray], config: AssociationConfig) -> Optional[np.ndarray]:
    """:func:`behind_faces` when ``config.sided`` and the caller keeps fronts, else None."""
    if not config.sided or fronts is None:
        return None
    return behind_faces(pose, lines, np.asarray(fronts, dtype=float), config.sided_margin)


def _stored(landmarks, lines: Optional[np.ndarray], extents: Optional[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The pre-gates' ``lines`` (M, 2) and ``extents`` (M, 2, 2): the caller's, else the landmarks'."""
    if lines is None:
        lines = np.array([lm.line for lm in landmarks], dtype=float)
    if extents is None:
        extents = np.array([lm.endpoints for lm in landmarks], dtype=float)
    return lines, extents


def joint_nis(pose_cov: np.ndarray, pairs: Sequence[tuple], observations: Sequence[LineObservation]) -> float:
    """Joint NIS of a hypothesis ``pairs = [(obs index, candidate)]``: the stacked innovations
    ``v`` against ``S = H_x P_x H_x^T + blockdiag(H_m P_m H_m^T + R)`` -- the shared pose
    correlates every pairing, which is what the individual gate cannot see."""
    v = np.concatenate([c[2] for _, c in pairs])
    Hx = np.vstack([c[3] for _, c in pairs])
    S = Hx @ pose_cov @ Hx.T
    for n, (i, c) in enumerate(pairs):
        b = slice(2 * n, 2 * n + 2)
        S[b, b] += c[4] @ c[5] @ c[4].T + observations[i].R
    try:
        return float(v @ np.linalg.solve(S, v))
    except np.linalg.LinAlgError:
        return np.inf


def jcbb(pose, pose_cov, landmarks, observations, config: AssociationConfig = AssociationConfig(),
         landmark_cov: Optional[Callable[[Landmark], np.ndarray]] = None, pose_coords: str = "local",
         max_nodes: int = 5000, lines: Optional[np.ndarray] = None,
         landmark_line: Optional[Callable[[int], np.ndarray]] = None,
         extents: Optional[np.ndarray] = None, fronts: Optional[np.ndarray] = None) -> list[Optional[int]]:
    """Joint-compatibility branch and bound (Neira and Tardos, 2001) over one keyframe's lines.

    The hypothesis with the most pairings whose joint NIS is below ``chi2_{2n}(alpha)`` wins
    (ties: the lower joint NIS); each landmark pairs at most one line. Candidates are the
    individually compatible landmarks (the gate of :func:`associate`, with its ``lines``,
    ``extents``, ``fronts`` and ``landmark_line``); the search visits at most ``max_nodes`` nodes and keeps the best
    hypothesis found by then.
    """
    if not landmarks:
        return [None] * len(observations)
    get_cov = landmark_cov or (lambda lm: lm.cov)
    get_line = landmark_line or (lambda i: landmarks[i].line)
    lines, extents = _stored(landmarks, lines, extents)
    behind = _behind(pose, lines, fronts, config)
    caches: tuple[dict, dict] = ({}, {})
    cands = [_compatible(pose, pose_cov, landmarks, o, config, lines, extents, get_line, get_cov, caches,
                         pose_coords, behind) for o in observations]
    best: dict = {"pairs": [], "nis": np.inf}
    nodes = [0]
    thresholds: dict[int, float] = {}

    def visit(i: int, pairs: list, used: frozenset) -> None:
        nodes[0] += 1
        if i == len(observations):
            nis = joint_nis(pose_cov, pairs, observations) if pairs else 0.0
            if len(pairs) > len(best["pairs"]) or (len(pairs) == len(best["pairs"]) and nis < best["nis"]):
                best.update(pairs=list(pairs), nis=nis)
            return
        possible = len(pairs) + sum(1 for c in cands[i:] if c)
        if possible < len(best["pairs"]) or nodes[0] > max_nodes:
            return
        for c in cands[i]:
            if c[0] in used:
                continue
            trial = pairs + [(i, c)]
            n = len(trial)
            if n not in thresholds:
                thresholds[n] = chi2_even_quantile(config.alpha, 2 * n)
            if joint_nis(pose_cov, trial, observations) < thresholds[n]:
                visit(i + 1, trial, used | {c[0]})
        if len(pairs) + sum(1 for c in cands[i + 1:] if c) >= len(best["pairs"]):
            visit(i + 1, pairs, used)  # line i left unpaired (a new landmark or clutter)

    visit(0, [], frozenset())
    out: list[Optional[int]] = [None] * len(observations)
    for i, c in best["pairs"]:
        out[i] = c[0]
    return out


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
    extents: Optional[np.ndarray] = None,
    fronts: Optional[np.ndarray] = None,
) -> list[Optional[int]]:
    """Index into ``landmarks`` of each observation's nearest compatible landmark, or ``None``.

    ``landmark_cov`` returns a landmark's current 2x2 covariance (default: ``lm.cov``); it is
    called only for landmarks that pass the coarse pre-gate and the extent test, so a backend
    whose marginals are expensive (iSAM2) computes few of them. ``lines`` (M, 2) are the lines
    the coarse pre-gate tests (default: every ``lm.line``; a backend keeps them as one array
    so a step does not rebuild it) and ``extents`` (M, 2, 2) their endpoints as stored with
    them (default: every ``lm.endpoints``), ``fronts`` (M,) their front normals for
    ``config.sided`` (module docstring; None: unsided); ``landmark_line(i)`` returns landmark ``i``'s current line
    for the tests after the pre-gate (default ``lm.line``: a backend whose ``lines`` may lag
    the solver refreshes the candidates there, so only the pre-gate sees a lagging line). ``config.method == "jcbb"`` hands the lines to
    :func:`jcbb` instead.
    """
    if config.method == "jcbb":
        return jcbb(pose, pose_cov, landmarks, observations, config, landmark_cov, pose_coords,
                    lines=lines, landmark_line=landmark_line, extents=extents, fronts=fronts)
    if not landmarks:
        return [None] * len(observations)
    get_cov = landmark_cov or (lambda lm: lm.cov)
    get_line = landmark_line or (lambda i: landmarks[i].line)
    cov_cache: dict[int, np.ndarray] = {}
    line_cache: dict[int, np.ndarray] = {}
    threshold = config.threshold
    result: list[Optional[int]] = []
    lines, extents = _stored(landmarks, lines, extents)
    behind = _behind(pose, lines, fronts, config)
    for obs in observations:
        best, best_d2 = None, threshold
        for i in _gated(pose, obs, landmarks, lines, extents, config, get_line, line_cache, behind):
            if i not in cov_cache:
                cov_cache[i] = get_cov(landmarks[i])
            d2, _ = mahalanobis(pose, pose_cov, line_cache[i], cov_cache[i], obs, pose_coords)
            if d2 < best_d2:
                best, best_d2 = int(i), d2
        result.append(best)
    return result
