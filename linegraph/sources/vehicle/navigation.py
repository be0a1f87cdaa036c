"""Velocity and IMU samples (in time order) as controls and compass headings.

Controls. Each velocity sample at ``t_k`` closes the interval ``[t_{k-1}, t_k]``: a
:class:`~linegraph.stream.Control` with the sample's body velocity ``(v_x, v_y)`` and the
gyro's mean yaw rate over the interval, ``omega = (psi_g(t_k) - psi_g(t_{k-1})) / dt`` where
``psi_g`` integrates the IMU's yaw rate (trapezoids between samples, the last rate held to
``t_k``; docs/METHOD.md §1). Without an IMU rate the velocity message's own angular z is used.
Its covariance is the message's (each standard deviation raised to the config's floor) or the
config's value where the message says it does not know.

Headings. A compass heading is made on request at a keyframe time ``t`` (at most one per
``heading_interval``): the latest compass yaw ``psi_c`` at ``t_c``, carried to ``t`` by the
gyro, ``psi = psi_c + psi_g(t) - psi_g(t_c)``, with standard deviation
``sqrt(sigma_stated^2 + sigma_bias^2)``. ``sigma_bias`` is the larger of the config's
``compass_bias_deg`` and the measured spread (standard deviation) of ``psi_c - psi_g`` over
the run so far: a compass whose bias wanders against the gyro shows it there, whatever its
message claims. The same headings reach every backend, so each fuses the compass alike.

The dead-reckoned track (the controls integrated from the start, :meth:`Navigator.pose_at`)
serves the MSIS motion compensation of :mod:`linegraph.sources.vehicle.sonar`.

Memory. By default the whole track and every compass disagreement are kept (a bag replay).
``bounded=True`` (a live node that runs for hours) keeps the track only from the time
:meth:`Navigator.forget_before` names (the oldest ping still waiting for its sector) and the
disagreement's spread as running sums (Welford): the same figures to rounding, in memory that
does not grow with the messages.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from typing import Optional

import numpy as np

from linegraph.sources.bags.messages import BodyVelocity, ImuSample
from linegraph.errors import DataError
from linegraph.factors.odometry import motion_model
from linegraph.geometry import interpolate_poses, wrap_angle
from linegraph.stream import Control, Heading
from linegraph.sources.vehicle.config import NavigationConfig


class Navigator:
    """Turns time-ordered velocity and IMU samples into controls and headings (module docstring)."""

    def __init__(self, cfg: NavigationConfig = NavigationConfig(), bounded: bool = False):
        self.cfg = cfg
        self.bounded = bounded
        self._t_imu: Optional[float] = None  # last gyro sample
        self._rate = 0.0
        self._rate_sigma: Optional[float] = None  # the gyro's stated standard deviation
        self._psi_g = 0.0  # integrated gyro heading at _t_imu
        self._compass: Optional[tuple[float, float, float]] = None  # (t, yaw, stated sigma)
        self._disagreement: list[float] = []  # psi_c - psi_g at every compass sample, unwrapped (not bounded)
        self._last_disagreement: Optional[float] = None
        self._spread = (0, 0.0, 0.0)  # count, mean and sum of squared deviations of the disagreement
        self._last_heading = -math.inf
        self._t_vel: Optional[float] = None
        self._psi_g_vel = 0.0  # gyro heading at the last velocity sample
        self._track_t: list[float] = []
        self._track: list[np.ndarray] = []
        self.first_yaw: Optional[float] = None

    # -- gyro and compass ------------------------------------------------------------------

    def gyro_heading(self, t: float) -> float:
        """``psi_g(t)``: the integrated yaw rate, the last rate held beyond the last sample."""
        if self._t_imu is None:
            return 0.0
        return self._psi_g + self._rate * (t - self._t_imu)

    def imu(self, s: ImuSample) -> None:
        if s.yaw_rate is not None:
            if self._t_imu is not None:
                self._psi_g += 0.5 * (self._rate + s.yaw_rate) * (s.t - self._t_imu)
            self._t_imu, self._rate = s.t, float(s.yaw_rate)
            self._rate_sigma = None if s.yaw_rate_var is None else math.sqrt(s.yaw_rate_var)
        if s.yaw is not None and self.cfg.use_compass:
            sigma = math.sqrt(s.yaw_var) if s.yaw_var is not None else math.radians(self.cfg.compass_sigma_deg)
            self._compass = (s.t, float(s.yaw), sigma)
            d = wrap_angle(s.yaw - self.gyro_heading(s.t))
            if self._last_disagreement is not None:  # unwrap against the previous one
                d = self._last_disagreement + wrap_angle(d - self._last_disagreement)
            self._add_disagreement(float(d))
        if s.yaw is not None and self.first_yaw is None:
            self.first_yaw = float(s.yaw)

    def _add_disagreement(self, d: float) -> None:
        self._last_disagreement = d
        if not self.bounded:
            self._disagreement.append(d)
            return
        n, mean, m2 = self._spread
        n += 1
        delta = d - mean
        mean += delta / n
        self._spread = (n, mean, m2 + delta * (d - mean))

    def bias_sigma(self) -> float:
        """``max(compass_bias_deg, std(psi_c - psi_g))``, rad (the spread once 10 samples are in)."""
        floor = math.radians(self.cfg.compass_bias_deg)
        if not self.bounded:
            return floor if len(self._disagreement) < 10 else max(floor, float(np.std(self._disagreement)))
        n, _, m2 = self._spread
        return floor if n < 10 else max(floor, math.sqrt(m2 / n))

    def heading(self, t: float) -> Optional[Heading]:
        """A compass heading at ``t`` (module docstring), or None: none due yet, or no compass."""
        if self._compass is None or t - self._last_heading < self.cfg.heading_interval:
            return None
        tc, yaw, stated = self._compass
        if t - tc > self.cfg.max_gap:
            return None  # the compass went quiet: an old reading carried far by the gyro is no fix
        self._last_heading = t
        psi = wrap_angle(yaw + self.gyro_heading(t) - self.gyro_heading(tc))
        return Heading(t, psi, math.sqrt(stated ** 2 + self.bias_sigma() ** 2))

    # -- velocity --------------------------------------------------------------------------

    def _covariance(self, s: BodyVelocity) -> np.ndarray:
        """diag(sigma_vx^2, sigma_vy^2, sigma_omega^2): velocity from the message, yaw rate from
        the gyro when it gives the rate (else from the message), config values where unknown;
        each raised to its floor."""
        c = self.cfg
        sig = np.array([c.velocity_sigma, c.velocity_sigma, c.yaw_rate_sigma])
        if s.cov is not None:
            sig = np.sqrt(np.diag(s.cov))
        if self._t_imu is not None:
            sig[2] = c.yaw_rate_sigma if self._rate_sigma is None else self._rate_sigma
        floors = np.array([c.velocity_sigma_floor, c.velocity_sigma_floor, c.yaw_rate_sigma_floor])
        return np.diag(np.maximum(sig, floors) ** 2)

    def velocity(self, s: BodyVelocity) -> Optional[Control]:
        """The control that ends at this sample (None for the first one)."""
        psi_g = self.gyro_heading(s.t)
        if self._t_vel is None:
            self._t_vel, self._psi_g_vel = s.t, psi_g
            self._track_t.append(s.t)
            self._track.append(np.zeros(3))
            return None
        dt = s.t - self._t_vel
        if dt <= 0:
            return None  # a repeated stamp: nothing elapsed
        omega = (psi_g - self._psi_g_vel) / dt if self._t_imu is not None else float(s.v[2])
        if self._t_imu is not None and s.t - self._t_imu > self.cfg.max_gap:
            raise DataError(f"velocity at t={s.t:.3f} s: the IMU's yaw rate stopped {s.t - self._t_imu:.1f} s "
                            f"earlier (navigation.max_gap {self.cfg.max_gap:g} s)")
        u = np.array([float(s.v[0]), float(s.v[1]), omega])
        # made before the state moves on: a sample the Control refuses (a value off its limits)
        # must leave the clock where it was, so a corrected copy at the same stamp is still used
        ctrl = Control(s.t, dt, u, self._covariance(s))
        self._t_vel, self._psi_g_vel = s.t, psi_g
        self._track_t.append(s.t)
        self._track.append(motion_model(self._track[-1], u, dt)[0])
        return ctrl

    @property
    def last_velocity_time(self) -> float:
        """Stamp of the latest velocity sample, s (-inf before the first)."""
        return -math.inf if self._t_vel is None else self._t_vel

    def forget_before(self, t: float) -> None:
        """With ``bounded``, drop the track before its last sample at or before ``t``: no pose
        before ``t`` will be asked for (a few dozen samples are dropped at a time)."""
        k = bisect_right(self._track_t, t) - 1
        if self.bounded and k >= 64:
            del self._track_t[:k], self._track[:k]

    def pose_at(self, t: np.ndarray) -> np.ndarray:
        """Dead-reckoned poses ``(n, 3)`` at times ``t`` (interpolated; held beyond the ends)."""
        if not self._track:
            return np.zeros((len(t), 3))
        P = np.array(self._track)
        P[:, 2] = np.unwrap(P[:, 2])
        return interpolate_poses(t, np.asarray(self._track_t), P, ends="hold", angle="linear")
