"""How good a line map is, without ground truth: near-duplicate landmarks and echo support.

Near-duplicates. Two segments ``a`` and ``b`` (W, endpoints) are an overlapping near-duplicate
pair within ``(max_angle, max_distance)`` when the angle between their lines is at most
``max_angle`` and, over the part of ``a``'s extent that ``b`` overlaps (``b``'s endpoints
projected on ``a``'s direction), both ends of that common part on ``b`` lie within
``max_distance`` of ``a``'s line. One wall mapped as two landmarks gives such a pair; two
parallel walls farther apart than ``max_distance``, and collinear walls with a gap, do not.
With the landmarks' front normals (sided association) a pair is also told apart by facing:
the same way (one face mapped twice) or opposite ways (the two faces of a thin structure,
such as a pontoon passed on both sides, which are two faces, not a duplicate).

Support. A segment is sampled every ``step`` m; a sample is supported when some placed echo
point lies within ``radius`` m of it. The support of a map is the length-weighted share of
supported samples: 1 when every landmark sits on echoes, lower for a landmark off the wall.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from linegraph.geometry import common_part_offsets


def _pair_is_duplicate(a: np.ndarray, b: np.ndarray, max_angle: float, max_distance: float) -> bool:
    off = common_part_offsets(a, b, max_angle)
    return off is not None and bool(np.all(off <= max_distance))


def duplicate_index_pairs(segments: np.ndarray, max_angle_deg: float, max_distance: float):
    """The index pairs ``(i, j)``, ``i < j``, of the overlapping near-duplicates (module docstring)."""
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    max_angle = float(np.deg2rad(max_angle_deg))
    return ((i, j) for i in range(len(seg)) for j in range(i + 1, len(seg))
            if _pair_is_duplicate(seg[i], seg[j], max_angle, max_distance))


def duplicate_pairs(segments: np.ndarray, max_angle_deg: float = 10.0, max_distance: float = 3.0) -> int:
    """Overlapping near-duplicate pairs among ``segments`` (N, 2, 2) (module docstring)."""
    return sum(1 for _ in duplicate_index_pairs(segments, max_angle_deg, max_distance))


def same_face_index_pairs(segments: np.ndarray, fronts: np.ndarray, max_angle_deg: float, max_distance: float):
    """The pairs of :func:`duplicate_index_pairs` whose front normals ``fronts`` (N,) (W angles)
    point the same way, ``cos(front_a - front_b) > 0``; a NaN front counts as the same way."""
    f = np.asarray(fronts, dtype=float)
    return ((i, j) for i, j in duplicate_index_pairs(segments, max_angle_deg, max_distance)
            if not np.cos(f[i] - f[j]) <= 0)


def duplicate_pairs_same_face(segments: np.ndarray, fronts: np.ndarray, max_angle_deg: float = 10.0,
                              max_distance: float = 3.0) -> int:
    """How many pairs :func:`same_face_index_pairs` gives: one face mapped twice."""
    return sum(1 for _ in same_face_index_pairs(segments, fronts, max_angle_deg, max_distance))


def echo_support(segments: np.ndarray, points: np.ndarray, radius: float = 1.0, step: float = 0.25) -> float:
    """Length-weighted share of the segments' samples within ``radius`` of a point (module docstring)."""
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    if len(seg) == 0:
        return float("nan")
    tree = cKDTree(np.asarray(points, dtype=float))
    supported = total = 0.0
    for a, b in seg:
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        s = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        d, _ = tree.query(s, distance_upper_bound=radius)
        length = float(np.linalg.norm(b - a))
        supported += length * float(np.mean(np.isfinite(d)))
        total += length
    return supported / total if total > 0 else float("nan")


def map_quality(segments: np.ndarray, points=None, fronts=None) -> dict:
    """The map figures a run reports: landmarks, the duplicate pairs at 10 deg / 3 m and
    15 deg / 5 m (with ``fronts``, also those facing the same way), total segment length, and
    (with placed echo ``points``) the echo support."""
    seg = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    out = {"map_landmarks": int(len(seg)), "map_length_m": float(np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1).sum()),
           "duplicate_pairs_10deg_3m": duplicate_pairs(seg, 10.0, 3.0),
           "duplicate_pairs_15deg_5m": duplicate_pairs(seg, 15.0, 5.0)}
    if fronts is not None:
        out["duplicate_pairs_10deg_3m_same_face"] = duplicate_pairs_same_face(seg, fronts, 10.0, 3.0)
        out["duplicate_pairs_15deg_5m_same_face"] = duplicate_pairs_same_face(seg, fronts, 15.0, 5.0)
    if points is not None:
        out["echo_support_1m"] = echo_support(seg, points, radius=1.0)
    return out
