"""Planar geometry for line-feature SLAM: angles, SE(2) poses, lines and segments.

Conventions (docs/METHOD.md §0):

* A pose is ``(x, y, psi)``; angles wrap to ``(-pi, pi]``. Vehicle frame: x forward,
  y left, psi counter-clockwise.
* A line in Hessian normal form ``(rho, theta)`` is the set of points ``p`` with
  ``p . n = rho``, ``n = (cos theta, sin theta)``. Canonical form has ``rho >= 0``;
  ``(rho, theta)`` and ``(-rho, theta + pi)`` are the same line.
* A segment adds ``(l, d)``: its length and the signed position of its midpoint along
  ``t = (-sin theta, cos theta)`` measured from the foot of the normal ``rho * n``.
  Endpoints are ``rho*n + (d -/+ l/2) t``.

Only numpy is used here; every higher layer builds on this module.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterable, Optional, Sequence

import numpy as np

from linegraph.errors import DataError

TWO_PI = 2.0 * np.pi


class GeometryError(DataError):
    """Raised for degenerate geometry (zero-length segments, non-finite input)."""


def wrap_angle(a):
    """Wrap angle(s) to ``(-pi, pi]``. Works on scalars and arrays."""
    if isinstance(a, float):
        # the scalar hot path (the line model inside GTSAM callbacks): the same float64
        # operations without the round trip through a 0-d array
        return float(np.pi - np.mod(np.pi - a, TWO_PI))
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=float), TWO_PI)
    return float(w) if np.ndim(w) == 0 else w


def rot2(psi: float) -> np.ndarray:
    """Rotation matrix ``R(psi)`` taking vehicle-frame vectors into the parent frame."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s], [s, c]])


def compose(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """SE(2) composition ``a (+) b``: pose ``b`` given in frame ``a``, returned in ``a``'s parent."""
    x, y, psi = a
    c, s = np.cos(psi), np.sin(psi)
    return np.array([x + c * b[0] - s * b[1], y + s * b[0] + c * b[1], wrap_angle(psi + b[2])])


def inverse(a: Sequence[float]) -> np.ndarray:
    """SE(2) inverse ``(-) a``."""
    x, y, psi = a
    c, s = np.cos(psi), np.sin(psi)
    return np.array([-c * x - s * y, s * x - c * y, wrap_angle(-psi)])


def between(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """Relative pose ``(-)a (+) b``: ``b`` expressed in the frame of ``a``."""
    return compose(inverse(a), b)


def _check_finite(*values: float) -> None:
    # math.isfinite per value: the same test as numpy's, without building an array (every
    # extracted line passes here, so a plain loop: all() over a generator costs twice as much)
    finite = True
    try:
        for v in values:
            if not math.isfinite(v):
                finite = False
                break
    except TypeError:          # not a real scalar: numpy decides (and raises for junk)
        finite = bool(np.all(np.isfinite(np.asarray(values, dtype=float))))
    if not finite:
        raise GeometryError(f"non-finite geometry input: {values}")


@dataclass(frozen=True)
class Line:
    """An infinite 2D line in Hessian normal form: ``{p : p . (cos theta, sin theta) = rho}``."""

    rho: float
    theta: float

    def __post_init__(self) -> None:
        _check_finite(self.rho, self.theta)

    @property
    def normal(self) -> np.ndarray:
        """Unit normal ``n = (cos theta, sin theta)``."""
        return np.array([np.cos(self.theta), np.sin(self.theta)])

    @property
    def direction(self) -> np.ndarray:
        """Unit direction ``t = (-sin theta, cos theta)`` (normal rotated +90 deg)."""
        return np.array([-np.sin(self.theta), np.cos(self.theta)])

    def canonical(self) -> "Line":
        """The same line with ``rho >= 0`` and ``theta`` in ``(-pi, pi]``."""
        rho, theta = canonical_line(self.rho, self.theta)
        return Line(rho, theta)

    def flipped(self) -> "Line":
        """The same line written the other way: ``(-rho, theta + pi)``."""
        return Line(-self.rho, wrap_angle(self.theta + np.pi))

    def signed_distance(self, points) -> np.ndarray:
        """``p . n - rho`` for each point (positive on the side the normal points to)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return p @ self.normal - self.rho

    def as_array(self) -> np.ndarray:
        return np.array([self.rho, self.theta])


def canonical_line(rho, theta):
    """Canonical ``(rho >= 0, theta in (-pi, pi])`` form of line(s); vectorised."""
    rho = np.asarray(rho, dtype=float)
    theta = np.asarray(theta, dtype=float)
    neg = rho < 0
    rho_c = np.where(neg, -rho, rho)
    theta_c = wrap_angle(np.where(neg, theta + np.pi, theta))
    if rho_c.ndim == 0:
        return float(rho_c), float(theta_c)
    return rho_c, theta_c


@dataclass(frozen=True)
class Segment:
    """A line segment ``(rho, theta, l, d)`` as docs/METHOD.md §0.

    ``l >= 0`` is the length, ``d`` the signed midpoint position along
    ``t = (-sin theta, cos theta)`` from the foot of the normal.
    """

    rho: float
    theta: float
    length: float
    d: float

    def __post_init__(self) -> None:
        _check_finite(self.rho, self.theta, self.length, self.d)
        if self.length < 0:
            raise GeometryError(f"segment length must be >= 0, got {self.length}")

    @property
    def line(self) -> Line:
        return Line(self.rho, self.theta)

    @classmethod
    def from_endpoints(cls, p0, p1, min_length: float = 1e-9) -> "Segment":
        """Segment through ``p0`` and ``p1``, in canonical form (``rho >= 0``).

        The normal is the segment direction rotated by -90 deg, flipped so ``rho >= 0``.
        Raises :class:`GeometryError` for coincident endpoints (no defined direction).
        """
        p0 = np.asarray(p0, dtype=float)
        p1 = np.asarray(p1, dtype=float)
        _check_finite(*p0, *p1)
        v = p1 - p0
        length = float(np.hypot(v[0], v[1]))
        if length < min_length:
            raise GeometryError(f"degenerate segment: endpoints {p0} and {p1} coincide")
        # direction t = (-sin th, cos th) = v/|v|  =>  n = (t_y, -t_x)
        theta = float(np.arctan2(-v[0], v[1]))
        n = np.array([np.cos(theta), np.sin(theta)])
        rho = float(p0 @ n)
        if rho < 0:
            rho, theta = -rho, wrap_angle(theta + np.pi)
            n = -n
        t = np.array([-n[1], n[0]])
        s0, s1 = float(p0 @ t), float(p1 @ t)
        return cls(rho, wrap_angle(theta), abs(s1 - s0), 0.5 * (s0 + s1))

    def endpoints(self) -> np.ndarray:
        """``(2, 2)`` array: the endpoints ``rho n + (d -/+ l/2) t``, one per row."""
        n = np.array([np.cos(self.theta), np.sin(self.theta)])
        t = np.array([-n[1], n[0]])
        foot = self.rho * n
        return np.stack([foot + (self.d - 0.5 * self.length) * t, foot + (self.d + 0.5 * self.length) * t])

    def canonical(self) -> "Segment":
        """Same segment with ``rho >= 0``; flipping the normal flips ``t`` and so ``d``."""
        if self.rho >= 0:
            return Segment(self.rho, wrap_angle(self.theta), self.length, self.d)
        return Segment(-self.rho, wrap_angle(self.theta + np.pi), self.length, -self.d)

    def interval(self) -> tuple[float, float]:
        """``(s_min, s_max)``: the extent along this segment's own direction ``t``."""
        return self.d - 0.5 * self.length, self.d + 0.5 * self.length

def transform_points(pose: Sequence[float], points) -> np.ndarray:
    """Points given in the frame at ``pose`` expressed in the parent frame: ``R p + t``."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    return p @ rot2(pose[2]).T + np.asarray(pose[:2], dtype=float)


def inverse_transform_points(pose: Sequence[float], points) -> np.ndarray:
    """Parent-frame points expressed in the frame at ``pose``: ``R^T (p - t)``."""
    p = np.atleast_2d(np.asarray(points, dtype=float))
    return (p - np.asarray(pose[:2], dtype=float)) @ rot2(pose[2])


#: :func:`interpolate_poses` ``ends``: hold the end poses beyond the reference, or refuse a query outside it
INTERPOLATION_ENDS = ("hold", "raise")
#: :func:`interpolate_poses` ``angle``: through (cos, sin), or linear in an already continuous heading
INTERPOLATION_ANGLES = ("circular", "linear")
#: :func:`interpolate_poses` with ``ends="raise"``: slack (s) for a query at an end, so rounding does not refuse it
END_SLACK_S = 1e-9


def interpolate_poses(t_query, times, poses, *, ends: str, angle: str) -> np.ndarray:
    """Poses ``(n, 3)`` at ``t_query``, linear in time between the reference ``poses`` (N, 3) at ``times`` (N,).

    Between samples ``k`` and ``k + 1``, with ``a = (t - t_k) / (t_{k+1} - t_k)``::

        x = (1 - a) x_k + a x_{k+1}                     (y likewise)
        "circular": psi = atan2((1 - a) sin psi_k + a sin psi_{k+1},
                                (1 - a) cos psi_k + a cos psi_{k+1})
        "linear":   psi = (1 - a) psi_k + a psi_{k+1}

    ``angle="circular"`` turns the short way round across +-pi (along the chord between the
    two unit vectors, so not at an exactly constant rate) and returns ``psi`` in ``(-pi, pi]``; ``angle="linear"`` needs a continuous heading (``np.unwrap`` it first) and
    returns one, so a heading that has turned several times keeps its turns.
    ``ends="hold"`` gives a query before ``t_0`` (after ``t_{N-1}``) the first (last) pose;
    ``ends="raise"`` refuses a query more than :data:`END_SLACK_S` outside ``[t_0, t_{N-1}]``:
    an extrapolated truth is no truth.

    Raises:
        DataError: no reference poses, ``poses`` not (N, 3), ``times`` not strictly increasing
            (interpolation between them would be silent garbage), a query outside the
            reference with ``ends="raise"``, or an unknown rule.
    """
    if ends not in INTERPOLATION_ENDS or angle not in INTERPOLATION_ANGLES:
        raise DataError(f"interpolate_poses: ends must be one of {INTERPOLATION_ENDS} and angle one of "
                        f"{INTERPOLATION_ANGLES}, got ends={ends!r}, angle={angle!r}")
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float)
    if times.ndim != 1 or times.size == 0 or poses.shape != (times.size, 3):
        raise DataError(f"interpolate_poses: need N >= 1 reference times (N,) and poses (N, 3), got times "
                        f"{times.shape} and poses {poses.shape}")
    step = np.diff(times)
    if not np.all(step > 0):
        i = int(np.argmin(step > 0))
        raise DataError(f"interpolate_poses: reference times must be strictly increasing (sample {i + 1} at "
                        f"{times[i + 1]} s follows {times[i]} s)")
    tq = np.asarray(t_query, dtype=float)
    if ends == "raise" and tq.size and (tq.min() < times[0] - END_SLACK_S or tq.max() > times[-1] + END_SLACK_S):
        raise DataError(f"query times [{tq.min()}, {tq.max()}] outside reference [{times[0]}, {times[-1]}]")
    x = np.interp(tq, times, poses[:, 0])
    y = np.interp(tq, times, poses[:, 1])
    if angle == "linear":
        return np.column_stack([x, y, np.interp(tq, times, poses[:, 2])])
    c = np.interp(tq, times, np.cos(poses[:, 2]))
    s = np.interp(tq, times, np.sin(poses[:, 2]))
    return np.column_stack([x, y, np.arctan2(s, c)])


def compensate(q: np.ndarray, poses_p: np.ndarray, pose_ref: np.ndarray) -> np.ndarray:
    """Motion compensation of points seen over time: ``q_ref = T_ref^-1 T_p q`` for points ``q``
    (P, 2), each in the body frame at its own pose ``poses_p[i]`` (P, 3), into the body frame at
    ``pose_ref`` (an MSIS turn or sector moved to its last ping)."""
    c, s = np.cos(poses_p[:, 2]), np.sin(poses_p[:, 2])
    wx = poses_p[:, 0] + c * q[:, 0] - s * q[:, 1]
    wy = poses_p[:, 1] + s * q[:, 0] + c * q[:, 1]
    dx, dy = wx - pose_ref[0], wy - pose_ref[1]
    cr, sr = np.cos(pose_ref[2]), np.sin(pose_ref[2])
    return np.column_stack([cr * dx + sr * dy, -sr * dx + cr * dy])


def angle_diff(a, b):
    """Wrapped difference ``a - b`` in ``(-pi, pi]``."""
    return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def line_distance(a: Sequence[float], b: Sequence[float], h: float = np.deg2rad(25.0)) -> float:
    """``d_h = sqrt((rho_a - rho_b)^2 + (dtheta / h)^2)`` between two lines.

    Both lines are canonicalised first so either form of the same line gives 0. ``h`` is
    the angle that counts as one metre: 25 deg for the extraction benchmarks, 10 deg for
    the mapping benchmarks (docs/METHOD.md §0). Vectorised over leading dimensions.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    ra, ta = canonical_line(a[..., 0], a[..., 1])
    rb, tb = canonical_line(b[..., 0], b[..., 1])
    d = np.sqrt((np.asarray(ra) - rb) ** 2 + (angle_diff(ta, tb) / h) ** 2)
    return float(d) if np.ndim(d) == 0 else d


def project_interval(line: Sequence[float], points) -> tuple[float, float]:
    """Extent ``(s_min, s_max)`` of ``points`` projected on ``line``'s direction ``t``."""
    theta = float(line[1])
    t = np.array([-np.sin(theta), np.cos(theta)])
    s = np.atleast_2d(np.asarray(points, dtype=float)) @ t
    return float(s.min()), float(s.max())


def interval_gap(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Gap between two intervals on a line: negative when they overlap (minus the overlap)."""
    return max(a[0], b[0]) - min(a[1], b[1])


def union_intervals(intervals: Iterable[tuple[float, float]], max_gap: float = 0.0) -> list[tuple[float, float]]:
    """Union of intervals on one line, merging those closer than ``max_gap``; sorted."""
    items = sorted((min(a, b), max(a, b)) for a, b in intervals)
    out: list[list[float]] = []
    for lo, hi in items:
        if out and lo - out[-1][1] <= max_gap:
            out[-1][1] = max(out[-1][1], hi)
        else:
            out.append([lo, hi])
    return [(lo, hi) for lo, hi in out]


def segment_from_interval(line: Sequence[float], interval: tuple[float, float]) -> Segment:
    """The :class:`Segment` of ``line`` spanning ``interval`` along the line's own ``t``."""
    lo, hi = interval
    return Segment(float(line[0]), float(line[1]), float(hi - lo), 0.5 * float(lo + hi)).canonical()


def segment_overlap(a: Segment, b: Segment) -> float:
    """Length of the overlap of ``b``'s projection onto ``a``'s line with ``a`` (0 if none).

    For collinear segments this is the shared length; it is used to tell apart separate
    walls on the same line.
    """
    ia = a.interval()
    ib = project_interval(a.line.as_array(), b.endpoints())
    return max(0.0, -interval_gap(ia, ib))


def segments_to_array(segments: Sequence[Segment]) -> np.ndarray:
    """``(N, 2, 2)`` array of endpoints."""
    if len(segments) == 0:
        return np.zeros((0, 2, 2))
    return np.stack([s.endpoints() for s in segments])


def _unit_direction(seg: np.ndarray) -> np.ndarray:
    d = seg[1] - seg[0]
    n = np.linalg.norm(d)
    return d / n if n > 0 else np.array([1.0, 0.0])


def common_part_offsets(a: np.ndarray, b: np.ndarray, max_angle: float) -> Optional[np.ndarray]:
    """How far segment ``b`` lies from segment ``a``'s line over their common part, or ``None``.

    ``a``, ``b``: (2, 2) endpoints. ``None`` when the angle between them exceeds ``max_angle``
    (rad) or ``b``'s endpoints projected on ``a``'s direction ``t_a`` leave no common part
    ``[lo, hi]`` with ``a``'s extent (collinear walls with a gap). Otherwise the distances
    ``|(q - a_0) . n_a|`` of ``b``'s two points ``q`` at ``lo`` and ``hi``, shape (2,).
    """
    ta, tb = _unit_direction(a), _unit_direction(b)
    if abs(float(ta @ tb)) < float(np.cos(max_angle)):
        return None
    na = np.array([-ta[1], ta[0]])
    sa = sorted(((a - a[0]) @ ta).tolist())
    sb = (b - a[0]) @ ta
    lo, hi = max(sa[0], min(sb)), min(sa[1], max(sb))
    if hi <= lo:
        return None
    u = (np.array([lo, hi]) - sb[0]) / (sb[1] - sb[0]) if sb[1] != sb[0] else np.zeros(2)
    ends = b[0] + u[:, None] * (b[1] - b[0])
    return np.abs((ends - a[0]) @ na)
