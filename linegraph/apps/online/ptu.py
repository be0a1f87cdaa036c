"""The online side of attention: :class:`OnlinePtu` turns what :class:`~linegraph.apps.online.OnlineSlam`
sees (the PTU's reached pan, the latest velocity, the sonar's first sample) into
:class:`~linegraph.attention.director.PtuCommand` s, through the same
:class:`~linegraph.attention.director.AttentionDirector` as the simulated closed loop.

* **The sonar** gives the policy its field of view and range: a multibeam frame its fan
  (``angle_max - angle_min``, beams without a return included: the returns of the first frame
  may span a few degrees of a 90-deg head, or none) and ``range_max``, an image the span of its
  bearings; an MSIS ping gives ``[sonar] sector_deg``, a point cloud the span of its points'
  bearings.
* **The motion** over the next interval: with ``[ptu] plan_topic``, the controls that fly the
  autopilot's latest plan from the keyframe's time over the interval
  (:meth:`~linegraph.attention.director.Motion.along_plan`), as the simulated loop reads its
  autopilot's set-points; without a plan, or when the latest one does not cover the time
  (stale, or not yet begun), the latest velocity sample held over the interval
  (:meth:`~linegraph.attention.director.Motion.held`). Either way each control's noise is the
  velocity sample's covariance, else the navigation's default sigma. With a gyro the yaw rate
  held is the IMU's latest, as the navigation integrates it: a DVL measures translation, and
  most publish 0 (or nothing) as the twist's angular z, so a turn would be held as no turn.
* **When**: after every keyframe, and at least every ``[ptu] command_period`` s of message time
  between them (P3 runs on its own clock; a sonar that gives no keyframe does not stall the
  head); the first command when the first sonar sample has been seen. A command is the
  policy's pan clipped to the limits, at the configured rate.
"""

from __future__ import annotations

import warnings

from typing import Optional

import numpy as np

from linegraph.attention.director import AttentionDirector, Motion, PtuCommand, make_pointing_policy
from linegraph.attention.ptu import PTUState
from linegraph.sources.bags.messages import (BodyVelocity, ImuSample, PanSample, PlanSample, SonarFrame, SonarImage, SonarPing,
                                     SonarPoints)
from linegraph.sources.vehicle import VehicleConfig


def sonar_view(sample, sector_deg: float) -> Optional[tuple[float, float]]:
    """``(fov rad, max range m)`` of a sonar sample (module docstring), None if it tells neither."""
    if isinstance(sample, SonarPing):
        rng = float(np.max(sample.ranges)) if np.size(sample.ranges) else np.nan
        return float(np.deg2rad(min(sector_deg, 360.0))), rng
    if isinstance(sample, SonarPoints):
        xy = np.asarray(sample.xyz, dtype=float)[:, :2]
        if len(xy) < 2:
            return None
        b = np.arctan2(xy[:, 1], xy[:, 0])
        return float(np.ptp(b)), float(np.max(np.hypot(*xy.T)))
    if isinstance(sample, SonarFrame) and np.isfinite(sample.fan) and np.isfinite(sample.range_max):
        return float(sample.fan), float(sample.range_max)
    if isinstance(sample, (SonarFrame, SonarImage)):
        b = np.asarray(sample.bearings, dtype=float)
        rmax = getattr(sample, "range_max", np.nan)
        rng = float(rmax) if np.isfinite(rmax) else float(np.max(sample.ranges))
        return (float(np.ptp(b)) if b.size > 1 else np.nan), rng
    return None


#: rad: a PTU whose pan stays this far from its target ... (above a joint encoder's noise and a
#: PTU's step, below any sonar's field of view)
FOLLOW_TOLERANCE = float(np.deg2rad(2.0))
#: s: ... without moving for this long (or two command periods, if longer) does not follow its
#: commands: a head at its rate has moved well past the tolerance in a fraction of it
FOLLOW_SLACK = 2.0


class PtuNotFollowingWarning(UserWarning):
    """The PTU's reported pan stays away from the commanded one without moving (warned once;
    each such stretch is counted in ``ptu_not_following``)."""


class OnlinePtu:
    """Commands for the PTU of ``vehicle.ptu`` (module docstring); ``start``: the map pose the
    policy reads before the first keyframe."""

    def __init__(self, vehicle: VehicleConfig):
        self.cfg = vehicle.ptu
        self.vehicle = vehicle
        lo, hi = np.deg2rad(self.cfg.pan_limits_deg)
        self.limits, self.rate = (float(lo), float(hi)), float(np.deg2rad(self.cfg.rate_deg))
        self.director: Optional[AttentionDirector] = None
        self.reached = 0.0  # the newest pan the PTU reported
        self.target: Optional[float] = None  # the last pan commanded
        self.velocity: Optional[BodyVelocity] = None
        self.gyro: Optional[ImuSample] = None  # the newest IMU sample with a yaw rate
        self.plan: Optional[PlanSample] = None  # the autopilot's newest plan
        self.last_command_t = -np.inf
        self.pending: Optional[PtuCommand] = None
        self.commands = 0
        self.not_following = 0  # stretches where the PTU stayed away from its target, unmoving
        self._still: Optional[tuple[float, float]] = None  # (since t, at pan) while away from the target
        self._flagged = False

    def observe(self, role: str, sample) -> None:
        """Note what a sample says about the PTU, the motion or the sonar's view."""
        if role == "pan" and isinstance(sample, PanSample):
            self.reached = float(sample.pan)
            self._check_following(float(sample.t), role)
        elif role == "velocity" and isinstance(sample, BodyVelocity):
            self.velocity = sample
        elif role == "imu" and isinstance(sample, ImuSample) and sample.yaw_rate is not None:
            self.gyro = sample
        elif role == "plan" and isinstance(sample, PlanSample):
            self.plan = sample
        elif role == "sonar" and self.director is None:
            view = sonar_view(sample, self.vehicle.sonar.sector_deg)
            if view is not None and np.all(np.isfinite(view)) and view[0] > 0 and view[1] > 0:
                self.director = AttentionDirector(self._policy(*view), lookahead=True)

    def _check_following(self, t: float, role: str) -> None:
        """Count a stretch where the reported pan stays more than :data:`FOLLOW_TOLERANCE` from
        the target without moving for :data:`FOLLOW_SLACK` s (or two command periods): a PTU
        that is stuck, unpowered or ignoring its commands; warned once, naming the topic."""
        if self.target is None or abs(self.reached - self.target) <= FOLLOW_TOLERANCE:
            self._still, self._flagged = None, False
            return
        if self._still is None or abs(self.reached - self._still[1]) > FOLLOW_TOLERANCE:
            self._still, self._flagged = (t, self.reached), False
            return
        if not self._flagged and t - self._still[0] >= max(FOLLOW_SLACK, 2.0 * self.cfg.command_period):
            self._flagged = True
            self.not_following += 1
            if self.not_following == 1:
                warnings.warn(f"topic {self.cfg.topic!r}: the PTU's pan stayed at {np.rad2deg(self.reached):.1f} deg for "
                              f"{t - self._still[0]:.1f} s while commanded to {np.rad2deg(self.target):.1f} deg: it does not "
                              "follow its commands (the sonar is mapped at the pan it reports; further stretches are "
                              "counted in ptu_not_following)", PtuNotFollowingWarning, stacklevel=4)

    def stats(self) -> dict[str, int]:
        """``ptu_commands`` made and ``ptu_not_following`` stretches (for ``metrics.json``)."""
        return {"ptu_commands": self.commands, "ptu_not_following": self.not_following}

    def _policy(self, fov: float, max_range: float):
        period = self.vehicle.sonar.keyframe_interval or self.cfg.command_period
        return make_pointing_policy(self.cfg.policy, fov=fov, max_range=max_range, period=period,
                                    pan_rate=self.rate, resolution=float(np.deg2rad(self.cfg.resolution_deg)))

    def _motion(self, t: float, interval: float) -> Motion:
        """The motion over ``interval`` from ``t`` (module docstring): along the plan, else held."""
        if self.velocity is None and self.plan is None:
            return Motion.none()
        v, cov = self._velocity()
        if self.plan is not None:
            planned = Motion.along_plan(self.plan.times, self.plan.poses, t, interval, cov)
            if planned is not None:
                return planned
        return Motion.none() if v is None else Motion.held(v, cov, interval)

    def _velocity(self) -> tuple[Optional[np.ndarray], np.ndarray]:
        """The latest body velocity (the gyro's yaw rate where there is one; None before any
        velocity sample) and its covariance, as the navigation reports them."""
        nav = self.vehicle.navigation
        default = np.diag([nav.velocity_sigma ** 2, nav.velocity_sigma ** 2, nav.yaw_rate_sigma ** 2])
        if self.velocity is None:
            return None, default
        v = np.array(self.velocity.v, dtype=float)
        cov = default if self.velocity.cov is None else np.array(self.velocity.cov, dtype=float)
        if self.gyro is not None:
            v[2] = float(self.gyro.yaw_rate)
            var = self.gyro.yaw_rate_var
            sigma = nav.yaw_rate_sigma if var is None else float(np.sqrt(var))
            cov[2, :] = cov[:, 2] = 0.0  # the gyro's error is not the DVL's
            cov[2, 2] = max(sigma, nav.yaw_rate_sigma_floor) ** 2  # as the navigation reports it
        return v, cov

    def decide(self, backend, t: float, sampled: bool) -> Optional[PtuCommand]:
        """The command at ``t`` from ``backend``'s estimate (None before the sonar's view is known)."""
        if self.director is None or backend is None:
            return None
        state = PTUState(self.reached, 0.0, self.reached if self.target is None else self.target, 0.0)
        interval = self.vehicle.sonar.keyframe_interval or self.cfg.command_period
        pan = self.director.next_pan(backend, t, state, self._motion(t, interval), sampled)
        pan = float(np.clip(pan, *self.limits))
        self.target, self.last_command_t = pan, float(t)
        self.pending = PtuCommand(float(t), self.cfg.joint, pan, self.rate)
        self.commands += 1
        return self.pending

    def due(self, t: float) -> bool:
        """Whether a command period has passed since the last command (message time)."""
        return self.director is not None and t - self.last_command_t >= self.cfg.command_period

    def take(self) -> Optional[PtuCommand]:
        """The newest command not yet taken (None if none)."""
        cmd, self.pending = self.pending, None
        return cmd
