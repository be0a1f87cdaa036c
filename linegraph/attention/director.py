"""Where the sonar looks next, from a backend's estimate: the one decision path of the simulated
closed loop (:mod:`linegraph.apps.experiments.closed_loop`) and of the online API
(:meth:`linegraph.apps.online.OnlineSlam.ptu_command`).

:class:`AttentionDirector` asks a :class:`~linegraph.attention.policies.Policy` for the next pan
after a keyframe. The sonar samples at the *next* sonar time, not now, so the estimate is first
predicted over the motion expected in between (:class:`Motion`): the latest pose ``p``, its
covariance ``P`` and the product of the motion Jacobians ``F`` (it carries the pose-landmark
cross terms) step through each control ``u_i`` of period ``dt``::

    p <- f(p, u_i, dt),   P <- F_x P F_x^T + F_u Q F_u^T,   F <- F_x F

Everything the decision needs comes in as plain values: the PTU's state reached, the motion
(controls, ``dt``, ``Q``), the policy (which holds the sonar's FoV and range). The simulator
passes its autopilot's planned set-points; a vehicle online passes the controls of its
autopilot's published plan (:meth:`Motion.along_plan`), or without one its latest velocity
estimate held over the interval (:meth:`Motion.held`).

:class:`PtuCommand` is what comes out: a target pan and rate for one joint, as a
``sensor_msgs/JointState``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from linegraph.attention.information import InformationPolicy
from linegraph.attention.policies import Forward, Policy, Sweep, make_policy
from linegraph.attention.ptu import PTUState
from linegraph.estimation.backends import Backend
from linegraph.errors import ConfigError, DataError
from linegraph.factors.odometry import body_velocity, motion_model
from linegraph.geometry import interpolate_poses, inverse_transform_points, wrap_angle
from linegraph.sources.vehicle.config import PTU_POLICIES as POINTING_POLICIES  # the names a [ptu] section takes

#: s: a plan stamped this little after the sonar time still covers it (stamps rounded to ns)
_STAMP_SLACK = 1e-6


@dataclass(frozen=True)
class Motion:
    """The motion expected until the next sonar frame: body-frame controls ``(v_x, v_y, omega)``
    of period ``dt`` each (none: no lookahead), their noise ``Q`` per control, and ``heading``,
    the control whose direction of travel is the course the policy reads (None: the last of
    ``controls``)."""

    controls: np.ndarray
    dt: float
    Q: np.ndarray
    heading: Optional[np.ndarray] = None

    @staticmethod
    def none() -> "Motion":
        """No motion known: no lookahead, no course."""
        return Motion(np.zeros((0, 3)), 1.0, np.zeros((3, 3)))

    @staticmethod
    def held(v: Sequence[float], cov, interval: float) -> "Motion":
        """Online: the latest velocity estimate ``v`` held for the whole ``interval`` (s) as one
        control of noise ``cov`` (no plan is known; holding the error over the interval is the
        conservative choice for a DVL whose error is mostly a bias)."""
        return Motion(np.asarray(v, dtype=float).reshape(1, 3), float(interval), np.asarray(cov, dtype=float))

    @staticmethod
    def along_plan(times, poses, t: float, interval: float, cov) -> Optional["Motion"]:
        """Online with an autopilot's plan: the controls that fly the planned poses ``poses``
        (n, 3; any frame, only their relative motion is read) at ``times`` (n,, s, increasing)
        from ``t`` over ``interval``, each of noise ``cov``; None when the plan does not cover
        ``t`` (stale or not yet begun), so the caller holds its latest velocity instead.

        The window ``[t, min(t + interval, times[-1])]`` is cut into ``N`` equal steps, ``N``
        the number of plan samples it spans (at least 1); the poses at the step ends are the
        plan's, interpolated (:func:`~linegraph.geometry.interpolate_poses`, heading
        unwrapped, linear), and each step's control is the arc between them
        (:func:`~linegraph.factors.odometry.body_velocity`). At the plan's own stamps this is
        the plan's set-points exactly.
        """
        times, poses = np.asarray(times, dtype=float), np.asarray(poses, dtype=float)
        end = min(float(t) + float(interval), float(times[-1]))
        if not times[0] - _STAMP_SLACK <= t < end:
            return None
        spacing = float(np.min(np.diff(times)))
        n = max(1, int(round((end - t) / spacing)))
        ts = np.linspace(float(t), end, n + 1)
        track = interpolate_poses(ts, times, np.column_stack([poses[:, :2], np.unwrap(poses[:, 2])]),
                                  ends="hold", angle="linear")
        dt = (end - float(t)) / n
        steps = [inverse_transform_points(a, b[None, :2])[0] for a, b in zip(track[:-1], track[1:])]
        controls = np.array([body_velocity((d[0], d[1], b[2] - a[2]), dt)
                             for d, a, b in zip(steps, track[:-1], track[1:])])
        return Motion(controls, dt, np.asarray(cov, dtype=float))

    def course_control(self) -> Optional[np.ndarray]:
        if self.heading is not None:
            return np.asarray(self.heading, dtype=float)
        return np.asarray(self.controls[-1], dtype=float) if len(self.controls) else None


def make_pointing_policy(name: str, fov: float, max_range: float, period: float, pan_rate: float,
                         resolution: float, R: Optional[np.ndarray] = None, min_length: float = 0.3,
                         **params) -> Optional[Policy]:
    """The policy of a configuration name: ``IG``, ``A1``, ``A2``, ``P1``-``P3``, ``FWD``.

    ``fov`` (rad) and ``max_range`` (m) are the sonar's; ``period`` (s) the sonar's frame
    period, ``pan_rate`` (rad/s) and ``resolution`` (rad) the PTU's; ``R`` and ``min_length``
    the line observations' noise and shortest length (IG's information model); ``params`` go
    to the attentive policies (``grid_spacing``, ``alpha_*``, ...). P1-P3 and FWD take none
    of them (they do not read the sonar).
    """
    if name == "FWD":
        return Forward()
    if name in ("A1", "A2"):
        return make_policy(name, fov=fov, max_range=max_range, **params)
    if name == "IG":
        return InformationPolicy(fov=fov, max_range=max_range, R=R, min_length=min_length, period=period,
                                 pan_rate=pan_rate, resolution=resolution, **params)
    if name in ("P1", "P2", "P3"):
        return make_policy(name)
    raise ConfigError(f"unknown pointing policy {name!r}; choose from {', '.join(POINTING_POLICIES)}")


class AttentionDirector:
    """The next pan command from a backend's estimate (module docstring).

    ``lookahead``: predict over the :class:`Motion` before the policy reads the estimate
    (in-place turns of 30 deg per interval would otherwise point the head off by that much).
    ``start``: the pose the policy reads before the backend has one. A continuous policy
    (P3's sweep, :class:`~linegraph.attention.policies.Sweep`) is not asked about the
    estimate: it runs on its own clock (:meth:`pan_at`).
    """

    def __init__(self, policy: Policy, lookahead: bool = True, start: Sequence[float] = (0.0, 0.0, 0.0)):
        self.policy, self.lookahead = policy, bool(lookahead)
        self.start = np.asarray(start, dtype=float)
        self.continuous = isinstance(policy, Sweep)

    def pan_at(self, t: float) -> float:
        """The continuous policy's pan at ``t`` (a DataError for any other policy)."""
        if not self.continuous:
            raise DataError(f"policy {self.policy.name} is not continuous: ask next_pan after a keyframe")
        return self.policy.pan_at(t)

    def next_pan(self, backend: Backend, t: float, ptu: PTUState, motion: Motion, sampled: bool = True) -> float:
        """The policy's next pan (rad, vehicle frame) from the estimate predicted over ``motion``;
        ``ptu``: the PTU's state reached; ``sampled``: a sonar frame has just been taken at the
        reached pan from the latest keyframe pose."""
        if self.continuous:
            return self.pan_at(t)
        est, p, P, F_all = self._predicted(backend, motion)
        course = self._course(p, motion)
        if not self.policy.needs_estimate:
            return self.policy.next_pan(t, p, course, est.landmark_segments(), ptu)
        return self.policy.next_pan_from_estimate(t, p, course, P, est.landmarks, ptu,
                                                  joint_of=self._joint_of(backend, est, P, F_all),
                                                  frame_pose=est.pose if sampled and len(est.poses) else None)

    def _predicted(self, backend: Backend, motion: Motion):
        """The estimate, its latest pose and covariance predicted over ``motion``, and the
        product of the motion Jacobians."""
        est = backend.estimate()
        p = est.pose.copy() if len(est.poses) else self.start.copy()
        P, F_all = est.pose_cov, np.eye(3)
        if self.lookahead:
            for u in motion.controls:
                p, Fx, Fu = motion_model(p, u, motion.dt)
                P = Fx @ P @ Fx.T + Fu @ motion.Q @ Fu.T  # Q per control (the backend gets Q/n per n samples)
                F_all = Fx @ F_all
        return est, p, P, F_all

    @staticmethod
    def _course(p: np.ndarray, motion: Motion) -> Optional[float]:
        """Direction of motion in W at the end of the interval (None when stopped or unknown)."""
        u = motion.course_control()
        if u is None or np.hypot(u[0], u[1]) <= 1e-6:
            return None
        return float(wrap_angle(p[2] + np.arctan2(u[1], u[0])))

    @staticmethod
    def _joint_of(backend: Backend, est, P: np.ndarray, F_all: np.ndarray):
        """``joint_of(idx)``: the joint covariance of the predicted pose and the landmarks at
        positions ``idx`` of ``est.landmarks`` -- the backend's
        :meth:`~linegraph.estimation.backends.Backend.pose_landmark_covariance` (``None`` when it has none
        to give) -- with the same prediction: the pose block is ``P``, the pose-landmark cross
        terms are carried by the motion Jacobians, ``F_all C_pl``."""
        if not len(est.poses):
            return None

        def joint_of(idx):
            joint = backend.pose_landmark_covariance([est.landmarks[i].id for i in np.asarray(idx, dtype=int)])
            if joint is None:
                return None
            joint[:3, :3] = P
            joint[:3, 3:] = F_all @ joint[:3, 3:]
            joint[3:, :3] = joint[:3, 3:].T
            return joint

        return joint_of


@dataclass(frozen=True)
class PtuCommand:
    """A pan-tilt unit command: at time ``t`` (s), turn joint ``joint`` to ``pan`` (rad, within
    the PTU's limits) at ``rate`` (rad/s, at most the PTU's)."""

    t: float
    joint: str
    pan: float
    rate: float

    def __post_init__(self) -> None:
        if not all(np.isfinite([self.t, self.pan, self.rate])):
            raise DataError(f"PtuCommand: non-finite value (t={self.t}, pan={self.pan}, rate={self.rate})")
        if not self.joint:
            raise DataError("PtuCommand: the joint must be named")

    def to_joint_state(self, ros1: bool = False):
        """The command as a rosbags ``sensor_msgs/msg/JointState`` (ROS 2 types, or ROS 1's):
        ``header.stamp = t``, ``name = [joint]``, ``position = [pan]``, ``velocity = [rate]``,
        ``effort = []``."""
        from linegraph.sources.bags.write import joint_state_message

        return joint_state_message(self.t, [self.joint], [self.pan], [self.rate], ros1=ros1)
