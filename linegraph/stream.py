"""The measurement stream every backend consumes, and the estimate every backend exposes.

A run is a loop over time-ordered events (:class:`Control`, :class:`Heading`,
:class:`LineScan`); the same loop serves a log replay and a simulation, and nothing in it
knows which backend it feeds. Frames: lines in a :class:`LineScan` are in the *vehicle*
frame at the scan time; everything in an :class:`Estimate` is in the map frame W.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Iterator, Optional, Sequence, Union

import numpy as np

from linegraph import limits
from linegraph.errors import DataError
from linegraph.geometry import Segment, project_interval, segment_from_interval


# -- checks shared by the constructors: each refusal is one line naming the field ---------------

def _number(v) -> str:
    """A value for a message: ``1.5``, ``nan``, ``1e+07`` (never a numpy repr)."""
    try:
        return f"{float(v):.6g}"
    except (TypeError, ValueError):
        return type(v).__name__


def _scalar(owner: str, name: str, v, lo: float, hi: float, limit: str) -> float:
    """``v`` as a float in ``[lo, hi]`` (``limit``: where the bound and its reason are stated)."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise DataError(f"{owner}: {name} must be a number, got {type(v).__name__}") from None
    if not lo <= f <= hi:  # also refuses NaN
        raise DataError(f"{owner}: {name} = {_number(f)} is outside [{lo:g}, {hi:g}] ({limit})")
    return f


def _array(owner: str, name: str, a, shape: tuple) -> np.ndarray:
    """``a`` as a finite float array of ``shape``; refusals summarise it, never print it."""
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{owner}: {name} must be a numeric array of shape {shape}") from None
    if a.shape != shape:
        raise DataError(f"{owner}: {name} must have shape {shape}, got {a.shape}")
    bad = a.size - int(np.count_nonzero(np.isfinite(a)))
    if bad:
        raise DataError(f"{owner}: {name} has {bad} non-finite value(s) of {a.size}")
    return a


def _bounded(owner: str, name: str, a: np.ndarray, bounds, where: str) -> None:
    """Every ``|a[i]| <= bounds[i]`` (``a`` finite already; ``where``: units and limit names)."""
    over = np.flatnonzero(np.abs(a) > bounds)
    if over.size:
        i = int(over[0])
        raise DataError(f"{owner}: {name}[{i}] = {_number(a[i])} exceeds +-{float(np.broadcast_to(bounds, a.shape)[i]):g}"
                        f" ({where})")


def _variances(owner: str, name: str, C: np.ndarray) -> None:
    """A finite covariance of an estimate within ``MAX_COORDINATE**2`` (an uncertainty beyond
    the size of the Earth is a diverged backend, not a belief)."""
    if C.size and not np.abs(C).max() <= limits.MAX_COORDINATE ** 2:
        raise DataError(f"{owner}: {name} has entries beyond {limits.MAX_COORDINATE ** 2:g} (largest "
                        f"{_number(np.abs(C).max())}; a diverged estimate; linegraph.limits.MAX_COORDINATE)")


def _covariance(owner: str, name: str, C: np.ndarray, sigma_max, axes: tuple) -> np.ndarray:
    """``C`` (finite, square) symmetric positive semi-definite with every standard deviation
    ``sqrt(C_ii) <= sigma_max[i]`` (``axes`` name them); returns its eigenvalues (ascending)."""
    scale = float(np.abs(C).max())
    if np.abs(C - C.T).max() > 1e-9 * scale:
        raise DataError(f"{owner}: {name} is not symmetric")
    lam = np.linalg.eigvalsh(C)
    if lam[0] < -1e-12 * max(scale, 1e-300):
        raise DataError(f"{owner}: {name} is not positive semi-definite (smallest eigenvalue {_number(lam[0])})")
    sigma = np.sqrt(np.maximum(np.diag(C), 0.0))
    over = np.flatnonzero(sigma > sigma_max)
    if over.size:
        i = int(over[0])
        raise DataError(f"{owner}: {name} standard deviation of {axes[i]} is {_number(sigma[i])}, above the ceiling "
                        f"{float(np.broadcast_to(sigma_max, sigma.shape)[i]):g} (no information; linegraph.limits)")
    return lam


def check_line_covariance(R, owner: str = "line covariance") -> np.ndarray:
    """A measured line's 2x2 covariance over ``(rho, theta)`` as a float array, checked.

    Finite, symmetric, positive definite, condition number at most
    :data:`~linegraph.limits.MAX_CONDITION`, standard deviations between
    :data:`~linegraph.limits.SIGMA_MIN` and :data:`~linegraph.limits.SIGMA_RHO_MAX` (rho) /
    :data:`~linegraph.limits.SIGMA_ANGLE_MAX` (theta). Raises :class:`DataError` naming
    ``owner``. The one copy of these checks: events and factors both call it.
    """
    R = _array(owner, "R", R, (2, 2))
    axes = ("rho (m)", "theta (rad)")
    lam = _covariance(owner, "R", R, np.array([limits.SIGMA_RHO_MAX, limits.SIGMA_ANGLE_MAX]), axes)
    for i, what in enumerate(axes):
        # the floor allows a covariance's round trip through a noise model (relative 1e-9)
        if not R[i, i] >= limits.SIGMA_MIN ** 2 * (1.0 - 1e-9):
            raise DataError(f"{owner}: R standard deviation of {what} is {_number(np.sqrt(R[i, i]))}, below the floor "
                            f"{limits.SIGMA_MIN:g} (an over-confident covariance; linegraph.limits.SIGMA_MIN)")
    if not lam[0] > 0:
        raise DataError(f"{owner}: R is not positive definite (eigenvalues {_number(lam[0])}, {_number(lam[1])})")
    if lam[1] > limits.MAX_CONDITION * lam[0]:
        raise DataError(f"{owner}: R has condition number {_number(lam[1] / lam[0])}, above "
                        f"{limits.MAX_CONDITION:g} (numerically singular; linegraph.limits.MAX_CONDITION)")
    return R


def _time(owner: str, t) -> float:
    return _scalar(owner, "t", t, -limits.MAX_ABS_TIME, limits.MAX_ABS_TIME, "seconds; linegraph.limits.MAX_ABS_TIME")


_U_BOUNDS = np.array([limits.MAX_SPEED, limits.MAX_SPEED, limits.MAX_YAW_RATE])
_Q_SIGMA_MAX = np.array([limits.SIGMA_SPEED_MAX, limits.SIGMA_SPEED_MAX, limits.SIGMA_YAW_RATE_MAX])


@dataclass(frozen=True)
class Control:
    """Body-frame velocities ``u = (v_x, v_y, omega)`` held over ``[t - dt, t]``; ``Q`` their 3x3 covariance.

    Refused (:class:`DataError`): non-finite values, ``dt`` outside ``[0, MAX_CONTROL_DT]``,
    speeds or a yaw rate beyond :mod:`linegraph.limits`, a ``Q`` that is not a symmetric
    positive semi-definite 3x3 with standard deviations below the ceilings there.
    """

    t: float
    dt: float
    u: np.ndarray
    Q: np.ndarray

    def __post_init__(self) -> None:
        t = _time("Control", self.t)
        owner = f"Control at t={t:.6f}"
        _scalar(owner, "dt", self.dt, 0.0, limits.MAX_CONTROL_DT, "s; linegraph.limits.MAX_CONTROL_DT")
        u = _array(owner, "u", self.u, (3,))
        _bounded(owner, "u", u, _U_BOUNDS, "m/s, m/s, rad/s; linegraph.limits.MAX_SPEED, MAX_YAW_RATE")
        _covariance(owner, "Q", _array(owner, "Q", self.Q, (3, 3)), _Q_SIGMA_MAX, ("v_x", "v_y", "omega"))


@dataclass(frozen=True)
class Heading:
    """Absolute heading ``psi`` (rad, in W) from a compass, with standard deviation ``sigma``.

    Refused: non-finite values, ``|psi| > MAX_ANGLE``, ``sigma`` outside
    ``[SIGMA_MIN, SIGMA_ANGLE_MAX]`` (:mod:`linegraph.limits`).
    """

    t: float
    psi: float
    sigma: float

    def __post_init__(self) -> None:
        owner = f"Heading at t={_time('Heading', self.t):.6f}"
        _scalar(owner, "psi", self.psi, -limits.MAX_ANGLE, limits.MAX_ANGLE, "rad; linegraph.limits.MAX_ANGLE")
        _scalar(owner, "sigma", self.sigma, limits.SIGMA_MIN, limits.SIGMA_ANGLE_MAX,
                "rad; linegraph.limits.SIGMA_MIN, SIGMA_ANGLE_MAX")


_Z_BOUNDS = np.array([limits.MAX_RANGE, limits.MAX_ANGLE])
_LINE_BOUNDS = np.array([limits.MAX_COORDINATE, limits.MAX_ANGLE])
_POSE_BOUNDS = np.array([limits.MAX_COORDINATE, limits.MAX_COORDINATE, limits.MAX_ANGLE])


@dataclass(frozen=True)
class LineObservation:
    """One measured line in the vehicle frame: canonical ``z = (rho, theta)``, covariance ``R``,
    and the seen extent as a :class:`Segment` on that line (``segment.rho/theta == z``).

    Refused: a ``z`` that is not a finite pair within ``MAX_RANGE`` / ``MAX_ANGLE``, an ``R``
    that fails :func:`check_line_covariance`, a ``segment`` that is not a :class:`Segment`.
    """

    z: np.ndarray
    R: np.ndarray
    segment: Segment

    def __post_init__(self) -> None:
        z = _array("LineObservation", "z", self.z, (2,))
        _bounded("LineObservation", "z", z, _Z_BOUNDS, "m, rad; linegraph.limits.MAX_RANGE, MAX_ANGLE")
        check_line_covariance(self.R, "LineObservation")
        if not isinstance(self.segment, Segment):
            raise DataError(f"LineObservation: segment must be a Segment, got {type(self.segment).__name__}")

    @classmethod
    def from_segment(cls, segment: Segment, R) -> "LineObservation":
        s = segment.canonical()
        return cls(np.array([s.rho, s.theta]), np.asarray(R, dtype=float), s)

    def endpoints(self) -> np.ndarray:
        return self.segment.endpoints()


@dataclass(frozen=True)
class LineScan:
    """The lines extracted from one sonar frame at time ``t``; the backends' keyframe."""

    t: float
    lines: tuple[LineObservation, ...] = ()

    def __post_init__(self) -> None:
        t = _time("LineScan", self.t)
        if not isinstance(self.lines, (tuple, list)):  # a generator would be used up by this check
            raise DataError(f"LineScan at t={t:.6f}: lines must be a tuple of LineObservation, "
                            f"got {type(self.lines).__name__}")
        for i, ln in enumerate(self.lines):
            if not isinstance(ln, LineObservation):
                raise DataError(f"LineScan at t={t:.6f}: lines[{i}] is a {type(ln).__name__}, not a LineObservation")


Event = Union[Control, Heading, LineScan]


def check_time_order(events: Iterable[Event]) -> Iterator[Event]:
    """Pass events through, raising :class:`DataError` on a timestamp going backwards."""
    last = -np.inf
    for k, ev in enumerate(events):
        if ev.t < last:
            raise DataError(f"event {k} ({type(ev).__name__}) at t={ev.t} is earlier than the previous one at t={last}")
        last = ev.t
        yield ev


@dataclass
class Landmark:
    """A line landmark in W with its covariance and the extent seen so far.

    ``endpoints`` (2x2) bound the union of every associated observation projected onto the
    line; they travel beside ``(rho, theta)`` and are re-projected when the line moves.
    ``front`` is the W angle of the normal pointing to the side the face was first seen from
    (sided association, docs/METHOD.md §3; None: not known).
    """

    id: int
    line: np.ndarray
    cov: np.ndarray
    endpoints: np.ndarray
    n_obs: int = 1
    front: Optional[float] = None

    def __post_init__(self) -> None:
        # at construction only (the backends move lines in place): finite, the right shapes,
        # within the map frame's bounds -- a diverged backend's NaN landmark stops here
        owner = f"Landmark {self.id}"
        line = _array(owner, "line", self.line, (2,))
        _bounded(owner, "line", line, _LINE_BOUNDS, "m, rad; linegraph.limits.MAX_COORDINATE, MAX_ANGLE")
        _variances(owner, "cov", _array(owner, "cov", self.cov, (2, 2)))
        _array(owner, "endpoints", self.endpoints, (2, 2))
        if self.front is not None and not abs(float(self.front)) <= limits.MAX_ANGLE:
            raise DataError(f"{owner}: front must be a finite angle within {limits.MAX_ANGLE:g} rad, got {self.front!r}")

    def segment(self) -> Segment:
        """The landmark's extent as a canonical :class:`Segment` on its current line."""
        return segment_from_interval(self.line, project_interval(self.line, self.endpoints))

    def to_dict(self) -> dict:
        seg = self.segment()
        return {"id": int(self.id), "rho": float(seg.rho), "theta": float(seg.theta),
                "length": float(seg.length), "d": float(seg.d),
                "endpoints": seg.endpoints().round(6).tolist(),
                "covariance": np.asarray(self.cov).round(12).tolist(), "observations": int(self.n_obs),
                **({} if self.front is None else {"front": round(float(self.front), 9)})}


@dataclass
class Estimate:
    """What every backend exposes: the pose history at keyframes and the landmark map.

    ``times`` (K,), ``poses`` (K, 3) as ``(x, y, psi)`` in W; ``pose_cov`` the 3x3
    covariance of the latest pose in ``(x, y, psi)`` world coordinates. (The joint covariance
    of that pose and the landmarks comes from the backend:
    :meth:`linegraph.estimation.backends.Backend.pose_landmark_covariance`.)
    """

    times: np.ndarray
    poses: np.ndarray
    pose_cov: np.ndarray
    landmarks: list[Landmark] = field(default_factory=list)
    odometry_scale: Optional[float] = None

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        if times.ndim != 1:
            raise DataError(f"Estimate: times must be one-dimensional, got shape {times.shape}")
        if times.size and not np.abs(times).max() <= limits.MAX_ABS_TIME:  # also NaN
            raise DataError(f"Estimate: times must be finite seconds within +-{limits.MAX_ABS_TIME:g} "
                            "(linegraph.limits.MAX_ABS_TIME)")
        poses = np.asarray(self.poses, dtype=float)
        if poses.shape != (len(times), 3):
            raise DataError(f"Estimate: poses must have shape ({len(times)}, 3) like the times, got {poses.shape}")
        bad = np.flatnonzero(~(np.abs(poses) <= _POSE_BOUNDS).all(axis=1))  # also NaN
        if bad.size:  # a diverged backend: name the first keyframe that left the map
            k = int(bad[0])
            raise DataError(f"Estimate: the pose at keyframe {k} (t={_number(times[k])}) is not finite or beyond "
                            f"+-({limits.MAX_COORDINATE:g} m, {limits.MAX_ANGLE:g} rad) (linegraph.limits)")
        _variances("Estimate", "pose_cov", _array("Estimate", "pose_cov", self.pose_cov, (3, 3)))
        for i, lm in enumerate(self.landmarks):
            if not isinstance(lm, Landmark):
                raise DataError(f"Estimate: landmarks[{i}] is a {type(lm).__name__}, not a Landmark")
        if self.odometry_scale is not None:
            _scalar("Estimate", "odometry_scale", self.odometry_scale, 0.0, np.inf, "a positive factor")

    @property
    def pose(self) -> np.ndarray:
        return self.poses[-1]

    def landmark_segments(self) -> np.ndarray:
        """``(N, 2, 2)`` map-frame endpoints of every landmark (the attention module's input)."""
        if not self.landmarks:
            return np.zeros((0, 2, 2))
        return np.stack([lm.segment().endpoints() for lm in self.landmarks])

    def landmark_fronts(self) -> np.ndarray:
        """``(N,)`` each landmark's front angle (:class:`Landmark`), NaN where not known."""
        return np.array([np.nan if lm.front is None else float(lm.front) for lm in self.landmarks])


def stack_poses(poses: Sequence[np.ndarray]) -> np.ndarray:
    return np.zeros((0, 3)) if len(poses) == 0 else np.vstack(poses)
