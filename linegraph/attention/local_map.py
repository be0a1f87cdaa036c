"""The local map the attention module reasons about (docs/METHOD.md §5.1).

Input: the vehicle pose ``(x, y, psi)`` in the map frame W and landmark segments as an
``(N, 2, 2)`` array of W-frame endpoints (what :meth:`linegraph.stream.Estimate.landmark_segments`
returns). Output: the segments within ``r_max`` of the vehicle, expressed in the **vehicle
frame** ``p_V = R(psi)^T (p_W - t)``, with the per-segment quantities the weights need:

* the canonical normal ``(rho_i >= 0, theta_i)`` (``theta_i`` is the bearing of the foot of
  the perpendicular, i.e. the look direction of normal incidence);
* the angular span ``span_i = |wrap(beta_1 - beta_0)|`` the segment subtends from the
  vehicle (``beta_k`` the endpoint bearings) and the bearing of its centre
  ``c_i = wrap(beta_0 + wrap(beta_1 - beta_0) / 2)``.

A segment is dropped when its distance *and* both endpoints' distances exceed ``r_max``.
We take "its distance" as the distance from the vehicle to the nearest point *of the
segment*; that is never larger than either endpoint's distance, so the rule reduces to
``dist(vehicle, segment) > r_max``. (The distance to the infinite line would keep a far
segment whose line happens to pass near the vehicle.) Zero-length segments carry no line
and are dropped as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.errors import DataError
from linegraph.geometry import wrap_angle


@dataclass(frozen=True)
class LocalMap:
    """Local segments in the vehicle frame; every array has the segment axis first.

    ``endpoints`` (N, 2, 2), ``rho``/``theta`` (N,) canonical normal, ``span``/``centre``
    (N,) the subtended angle and its centre bearing, ``distance`` (N,) vehicle to segment,
    ``index`` (N,) each kept segment's row in the input array.
    """

    endpoints: np.ndarray
    rho: np.ndarray
    theta: np.ndarray
    span: np.ndarray
    centre: np.ndarray
    distance: np.ndarray
    index: np.ndarray

    def __len__(self) -> int:
        return int(self.rho.size)


def check_pose(pose) -> np.ndarray:
    """``pose`` as a finite float array ``(x, y, psi)``; :class:`DataError` (a ValueError) otherwise."""
    p = np.asarray(pose, dtype=float)
    if p.shape != (3,):
        raise DataError(f"pose must be (x, y, psi), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise DataError(f"pose has a non-finite value: {p.tolist()}")
    return p


def check_segments(segments) -> np.ndarray:
    """``segments`` as a finite ``(N, 2, 2)`` float array (``N`` may be 0)."""
    s = np.asarray(segments, dtype=float)
    if s.size == 0:
        return np.zeros((0, 2, 2))
    if s.ndim != 3 or s.shape[1:] != (2, 2):
        raise DataError(f"segments must be an (N, 2, 2) array of endpoints, got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        bad = np.unique(np.nonzero(~np.isfinite(s))[0])
        raise DataError(f"segments have non-finite endpoints in rows {bad.tolist()}")
    return s


def local_map(pose, segments, max_range: float, min_length: float = 1e-9) -> LocalMap:
    """Segments within ``max_range`` of ``pose``, in the vehicle frame, with their polar data."""
    p = check_pose(pose)
    s = check_segments(segments)
    # W -> vehicle frame: p_V = R(psi)^T (p_W - t); as row vectors (p_W - t) @ R(psi).
    c, sn = np.cos(p[2]), np.sin(p[2])
    R = np.array([[c, -sn], [sn, c]])
    v_pts = (s - p[:2]) @ R
    p0, p1 = v_pts[:, 0, :], v_pts[:, 1, :]
    d = p1 - p0
    length2 = np.einsum("ij,ij->i", d, d)
    # Nearest point of each segment to the vehicle (the origin of the vehicle frame).
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.clip(-np.einsum("ij,ij->i", p0, d) / length2, 0.0, 1.0)
    u = np.where(length2 > 0, u, 0.0)
    nearest = p0 + u[:, None] * d
    dist = np.hypot(nearest[:, 0], nearest[:, 1])
    keep = (dist <= max_range) & (length2 > min_length**2)
    idx = np.nonzero(keep)[0]
    p0, p1, d, v_pts, dist = p0[idx], p1[idx], d[idx], v_pts[idx], dist[idx]
    length = np.sqrt(length2[idx])
    # Normal = direction rotated by -90 deg, flipped so rho >= 0 (canonical, docs/METHOD.md §0).
    n = np.stack([d[:, 1], -d[:, 0]], axis=1) / length[:, None]
    rho = np.einsum("ij,ij->i", p0, n)
    flip = rho < 0
    n[flip] *= -1.0
    rho = np.abs(rho)
    theta = wrap_angle(np.arctan2(n[:, 1], n[:, 0]))  # arctan2 may give -pi; keep (-pi, pi]
    b0 = np.arctan2(p0[:, 1], p0[:, 0])
    b1 = np.arctan2(p1[:, 1], p1[:, 0])
    db = wrap_angle(b1 - b0)  # the short way round: a segment not through the vehicle spans < pi
    span = np.abs(db)
    centre = wrap_angle(b0 + 0.5 * db)
    return LocalMap(v_pts, rho, theta, span, centre, dist, idx)


def visible_lengths(pose, endpoints: np.ndarray, pans: np.ndarray, fov: float, max_range: float,
                    sample_step: float = 0.05) -> np.ndarray:
    """``(C, N)`` length (m) of each landmark's extent inside the sonar wedge at each pan.

    ``endpoints`` ``(N, 2, 2)`` in W; the wedge is range ``<= max_range`` and bearing within
    ``fov/2`` of ``pan`` in the vehicle frame. Each segment is sampled every ``sample_step``
    (at its sample midpoints, so a count times the step is a length).
    """
    pose = np.asarray(pose, dtype=float)
    E = np.asarray(endpoints, dtype=float).reshape(-1, 2, 2)
    pans = np.asarray(pans, dtype=float).ravel()
    if len(E) == 0:
        return np.zeros((len(pans), 0))
    lengths = np.linalg.norm(E[:, 1] - E[:, 0], axis=1)
    k = max(2, int(np.ceil(lengths.max() / sample_step)))
    # Sample k midpoints per segment; shorter segments get the same count but a smaller step.
    s = (np.arange(k) + 0.5) / k
    pts = E[:, None, 0] + s[None, :, None] * (E[:, None, 1] - E[:, None, 0])  # (N, k, 2)
    d = pts - pose[:2]
    c, si = np.cos(pose[2]), np.sin(pose[2])
    lx = c * d[..., 0] + si * d[..., 1]  # vehicle frame: R(psi)^T (p - t)
    ly = -si * d[..., 0] + c * d[..., 1]
    r = np.hypot(lx, ly)
    b = np.arctan2(ly, lx)
    in_range = r <= max_range  # (N, k)
    off = np.abs(wrap_angle(b[None] - pans[:, None, None]))  # (C, N, k)
    vis = (off <= 0.5 * fov) & in_range[None]
    return vis.sum(axis=2) * (lengths / k)[None, :]


def pins_position(pose, segments, pan: float, fov: float, max_range: float, min_length: float = 0.3,
                  min_angle: float = np.deg2rad(30.0)) -> bool:
    """Whether the view at ``pan`` holds two mapped walls at least ``min_angle`` apart.

    A wall in view fixes the position across it only; two walls whose directions differ by
    ``|sin(a_i - a_j)| >= sin(min_angle)`` fix it in both directions. A wall is in view when at
    least ``min_length`` m of it lies in the wedge (:func:`visible_lengths`). ``segments``
    ``(N, 2, 2)`` in W.
    """
    segs = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
    if len(segs) < 2:
        return False
    seen = segs[visible_lengths(pose, segs, np.array([pan]), fov, max_range)[0] >= min_length]
    d = seen[:, 1] - seen[:, 0]
    a = np.arctan2(d[:, 1], d[:, 0])
    s = np.abs(np.sin(a[:, None] - a[None, :]))
    return bool(np.any(s >= np.sin(min_angle) - 1e-12))
