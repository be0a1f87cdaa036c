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

from linegraph.errors import DataError
from linegraph.geometry import Segment, project_interval, segment_from_interval


def _finite(name: str, *arrays) -> None:
    for a in arrays:
        if not np.all(np.isfinite(np.asarray(a, dtype=float))):
            raise DataError(f"{name}: non-finite value in {a!r}")


@dataclass(frozen=True)
class Control:
    """Body-frame velocities ``u = (v_x, v_y, omega)`` held over ``[t - dt, t]``; ``Q`` their 3x3 covariance."""

    t: float
    dt: float
    u: np.ndarray
    Q: np.ndarray

    def __post_init__(self) -> None:
        _finite("Control", self.t, self.dt, self.u, self.Q)
        if self.dt < 0:
            raise DataError(f"Control at t={self.t}: negative dt {self.dt}")


@dataclass(frozen=True)
class Heading:
    """Absolute heading ``psi`` (rad, in W) from a compass, with standard deviation ``sigma``."""

    t: float
    psi: float
    sigma: float

    def __post_init__(self) -> None:
        _finite("Heading", self.t, self.psi, self.sigma)
        if self.sigma <= 0:
            raise DataError(f"Heading at t={self.t}: sigma must be > 0")


@dataclass(frozen=True)
class LineObservation:
    """One measured line in the vehicle frame: canonical ``z = (rho, theta)``, covariance ``R``,
    and the seen extent as a :class:`Segment` on that line (``segment.rho/theta == z``)."""

    z: np.ndarray
    R: np.ndarray
    segment: Segment

    def __post_init__(self) -> None:
        _finite("LineObservation", self.z, self.R)
        R = np.asarray(self.R, dtype=float)
        if R.shape != (2, 2):
            raise DataError(f"LineObservation: R must be 2x2, got shape {R.shape}")
        if np.linalg.eigvalsh(0.5 * (R + R.T))[0] <= 0:
            raise DataError(f"LineObservation: R is not positive definite: {R.tolist()}")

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
        _finite("LineScan", self.t)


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
    """

    id: int
    line: np.ndarray
    cov: np.ndarray
    endpoints: np.ndarray
    n_obs: int = 1

    def segment(self) -> Segment:
        """The landmark's extent as a canonical :class:`Segment` on its current line."""
        return segment_from_interval(self.line, project_interval(self.line, self.endpoints))

    def to_dict(self) -> dict:
        seg = self.segment()
        return {"id": int(self.id), "rho": float(seg.rho), "theta": float(seg.theta),
                "length": float(seg.length), "d": float(seg.d),
                "endpoints": seg.endpoints().round(6).tolist(),
                "covariance": np.asarray(self.cov).round(12).tolist(), "observations": int(self.n_obs)}


@dataclass
class Estimate:
    """What every backend exposes: the pose history at keyframes and the landmark map.

    ``times`` (K,), ``poses`` (K, 3) as ``(x, y, psi)`` in W; ``pose_cov`` the 3x3
    covariance of the latest pose in ``(x, y, psi)`` world coordinates. ``joint_cov``, when
    the backend keeps one (EKF, UKF): the ``(3 + 2N)``-square covariance of the latest pose and
    ``landmarks`` in their order, ``(x, y, psi, rho_1, theta_1, ..., rho_N, theta_N)``.
    """

    times: np.ndarray
    poses: np.ndarray
    pose_cov: np.ndarray
    landmarks: list[Landmark] = field(default_factory=list)
    joint_cov: Optional[np.ndarray] = None
    odometry_scale: Optional[float] = None

    @property
    def pose(self) -> np.ndarray:
        return self.poses[-1]

    def landmark_segments(self) -> np.ndarray:
        """``(N, 2, 2)`` map-frame endpoints of every landmark (the attention module's input)."""
        if not self.landmarks:
            return np.zeros((0, 2, 2))
        return np.stack([lm.segment().endpoints() for lm in self.landmarks])


def stack_poses(poses: Sequence[np.ndarray]) -> np.ndarray:
    return np.zeros((0, 3)) if len(poses) == 0 else np.vstack(poses)
