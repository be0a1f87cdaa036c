"""Landmark merging: two landmarks that are one wall become one (docs/METHOD.md §3).

A wall first seen in pieces, or seen again after the pose drifted past the association gate,
starts a second landmark beside the first. After each keyframe every landmark that keyframe
observed is tested against the others:

* coarse gate: the lines differ by less than ``coarse_rho`` / ``coarse_theta`` (the
  association's) once ``b`` is written in ``a``'s branch of the line,
  ``(rho, theta) ~ (-rho, theta + pi)``;
* extents: ``b``'s extent, projected on ``a``'s line, overlaps ``a``'s or leaves a gap of at
  most ``max_gap`` (the association's): collinear walls with a larger gap stay two;
* compatibility under the joint covariance ``C`` of ``(l_a, l_b)`` (the solver's joint
  marginal, cross-covariance included; landmarks seen from the same drifting poses are
  correlated)::

      d = l_a - F l_b (angle wrapped),   F = diag(+-1, 1),   J = [I, -F]
      D^2 = d^T (J C J^T)^-1 d  <  chi2_2(merge_alpha) = -2 ln(1 - merge_alpha)

A pair that passes is merged: a tight :func:`~linegraph.factors.gtsam_factors.LineEqualityFactor`
joins the two variables (:func:`equality_sigma`); the younger landmark is retired (association and the map see the
older one, whose extent becomes the union and whose observation count the sum). The test is
the decision's statistic; ``merge_alpha`` is close to 1 so that only walls a second look
cannot tell apart are merged. Reversal rule: none -- a merge is final. A factor graph keeps
every observation, so a wrong merge would pull two walls together for the rest of the run;
the strict gate (joint covariance, overlap or a short gap) is what guards against it.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from linegraph.estimation.backends.association import extent_gap
from linegraph.estimation.backends.config import chi2_2_quantile
from linegraph.geometry import wrap_angle
from linegraph.stream import Landmark


def branch_differences(a: np.ndarray, lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(d, flip)`` of ``a`` against each of ``lines`` (M, 2) at once: each written in ``a``'s
    branch and ``d = l_a - F l_b`` (module docstring), (M, 2) and (M,)."""
    lines = np.asarray(lines, dtype=float).reshape(-1, 2)
    dth = wrap_angle(a[1] - lines[:, 1])
    flip = np.abs(dth) > np.pi / 2
    d = np.column_stack([np.where(flip, a[0] + lines[:, 0], a[0] - lines[:, 0]),
                         np.where(flip, wrap_angle(dth - np.pi), dth)])
    return d, flip


def branch_difference(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """``(d, flip)`` of one pair (:func:`branch_differences`)."""
    d, flip = branch_differences(a, np.asarray(b, dtype=float)[None])
    return d[0], bool(flip[0])


def merge_statistic(a: np.ndarray, b: np.ndarray, joint_cov: np.ndarray,
                    wall: np.ndarray = np.zeros((2, 2))) -> tuple[float, bool]:
    """``(D^2, flip)`` of the pair under the 4x4 joint covariance of ``(l_a, l_b)``, plus
    ``wall``: how far two fits of one wall may differ beyond their covariances."""
    d, flip = branch_difference(a, b)
    F = np.diag([-1.0 if flip else 1.0, 1.0])
    J = np.hstack([np.eye(2), -F])
    S = J @ joint_cov @ J.T + wall
    try:
        return float(d @ np.linalg.solve(S, d)), flip
    except np.linalg.LinAlgError:
        return np.inf, flip


def merge_candidates(touched: Sequence[int], landmarks: Sequence[Landmark], active: Sequence[bool],
                     coarse_rho: float, coarse_theta: float, max_gap: float) -> list[tuple[int, int]]:
    """Pairs ``(older, younger)`` of active landmarks, one of them in ``touched``, that pass
    the coarse gate and the extent rule (module docstring), nearest first."""
    idx = [i for i, ok in enumerate(active) if ok]
    if len(idx) < 2:
        return []
    lines = np.array([landmarks[i].line for i in idx])
    pairs: dict[tuple[int, int], float] = {}
    for t in touched:
        if not active[t]:
            continue
        d, _ = branch_differences(landmarks[t].line, lines)
        near = (np.abs(d[:, 0]) < coarse_rho) & (np.abs(d[:, 1]) < coarse_theta)
        for n in np.flatnonzero(near):
            i = idx[n]
            if i == t:
                continue
            a, b = (i, t) if i < t else (t, i)
            if (a, b) not in pairs and extent_gap(landmarks[a], landmarks[b].endpoints) <= max_gap:
                pairs[(a, b)] = abs(d[n, 0]) + abs(d[n, 1])
    return sorted(pairs, key=pairs.get)


def select_merges(pairs: Sequence[tuple[int, int]], landmarks: Sequence[Landmark],
                  joint_cov: Callable[[int, int], np.ndarray], threshold: float,
                  wall: np.ndarray = np.zeros((2, 2))) -> list[tuple[int, int, bool, float, np.ndarray]]:
    """``(keep, retire, flip, D^2, C)`` for the pairs that pass the joint test, nearest first,
    ``C`` the joint covariance the test used (what :func:`equality_sigma` sizes the merge by);
    a landmark retires at most once and a retired one keeps nothing (a kept one may absorb
    several: each is tested against its pre-merge estimate, the looser one)."""
    retired: set[int] = set()
    out = []
    for a, b in pairs:
        if a in retired or b in retired:
            continue
        C = joint_cov(a, b)
        d2, flip = merge_statistic(landmarks[a].line, landmarks[b].line, C, wall)
        if d2 < threshold:
            out.append((a, b, flip, d2, C))
            retired.add(b)
    return out


#: an equality factor's standard deviation as a share of the better-known landmark's: tight
#: against the evidence (1e4 times its information) without the condition numbers that make
#: iSAM2's elimination fail -- a fixed 1 mm / 1 mrad did on the marina ("indeterminant linear
#: system" at a merged landmark once association was sided; its lines' sigmas are 0.4 m)
EQUALITY_SHARE = 0.01


def equality_sigma(joint_cov: np.ndarray, wall_sigma=(0.0, 0.0)) -> np.ndarray:
    """The ``(rho, theta)`` standard deviations of the equality factor of a merge:
    ``max(wall_sigma, EQUALITY_SHARE min(sigma_a, sigma_b), 1e-9)`` per component, with
    ``sigma_a``, ``sigma_b`` the two landmarks' marginal standard deviations in W (the
    diagonal of their 4x4 joint covariance)."""
    d = np.sqrt(np.maximum(np.diag(np.asarray(joint_cov, dtype=float)), 0.0))
    return np.maximum(np.maximum(np.asarray(wall_sigma, dtype=float), EQUALITY_SHARE * np.minimum(d[:2], d[2:])), 1e-9)


def threshold(alpha: Optional[float]) -> float:
    """``chi2_2(alpha)`` (:func:`~linegraph.estimation.backends.config.chi2_2_quantile`); None (merging off) gives -inf."""
    return -np.inf if alpha is None else chi2_2_quantile(alpha)
