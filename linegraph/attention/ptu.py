"""Pan-tilt unit (PTU) model: mechanical limits, stepper resolution, rate limit.

The PTU holds the sonar head. Its pan axis turns within ``[-pi, pi]`` and **cannot wrap**:
going from ``-pi + eps`` to ``pi`` is a near-full turn the long way round. Both axes move in
whole steps of ``resolution`` (2 deg), at most ``rate`` (rad/s) each::

    command(target)   target clipped to the limits and rounded to the nearest step
    step(dt)          n = min(floor((budget + rate dt) / resolution), steps left to target)
                      steps taken towards the target; the remainder of the budget carries
                      over while still moving and is dropped on arrival or a new command

so the reached position is always on the step grid and never runs ahead of the rate limit.
The reached pan (:attr:`PanTiltUnit.pan`) is what the sonar samples.

Positions are kept as integer step counts, so there is no drift: ``-90`` steps is exactly
``-pi`` at 2 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.errors import ConfigError, DataError


@dataclass(frozen=True)
class PTUConfig:
    """Limits (rad), step size (rad) and slew rates (rad/s) of a pan-tilt unit.

    The rates are not from a datasheet: 30 deg/s pan is a typical value for small subsea
    PTUs, and three times the P3 sweep rate (10 deg/s), so P3 is never rate-limited.
    """

    pan_limits: tuple[float, float] = (-np.pi, np.pi)
    tilt_limits: tuple[float, float] = (-np.pi / 2, np.pi / 2)
    resolution: float = np.deg2rad(2.0)
    pan_rate: float = np.deg2rad(30.0)
    tilt_rate: float = np.deg2rad(30.0)

    def __post_init__(self) -> None:
        vals = [*self.pan_limits, *self.tilt_limits, self.resolution, self.pan_rate, self.tilt_rate]
        if not np.all(np.isfinite(vals)):
            raise ConfigError(f"PTUConfig: non-finite value in {vals}")
        if self.resolution <= 0 or self.pan_rate <= 0 or self.tilt_rate <= 0:
            raise ConfigError("PTUConfig: resolution and rates must be > 0")
        for name, (lo, hi) in (("pan", self.pan_limits), ("tilt", self.tilt_limits)):
            if not lo < hi:
                raise ConfigError(f"PTUConfig: {name} limits must satisfy lo < hi, got ({lo}, {hi})")
            if np.floor(hi / self.resolution + 1e-9) < np.ceil(lo / self.resolution - 1e-9):
                raise ConfigError(f"PTUConfig: no step of {self.resolution} rad lies within the {name} limits")


@dataclass(frozen=True)
class PTUState:
    """A snapshot: reached ``pan``/``tilt`` and the commanded targets (rad); ``moving`` if not there."""

    pan: float
    tilt: float
    target_pan: float
    target_tilt: float

    @property
    def moving(self) -> bool:
        return self.pan != self.target_pan or self.tilt != self.target_tilt


class _Axis:
    """One stepper axis: integer position and target within ``[lo, hi]`` steps."""

    def __init__(self, limits: tuple[float, float], resolution: float, rate: float, start: float, name: str):
        self.res = float(resolution)
        self.rate = float(rate)
        self.name = name
        self.lo = int(np.ceil(limits[0] / resolution - 1e-9))
        self.hi = int(np.floor(limits[1] / resolution + 1e-9))
        self.pos = self.to_steps(start)
        self.target = self.pos
        self.budget = 0.0  # angle (rad) already allowed by the rate limit but not yet stepped

    def to_steps(self, angle: float) -> int:
        a = float(angle)
        if not np.isfinite(a):
            raise DataError(f"PTU {self.name} target must be finite, got {a}")
        # Mechanical position: clip, never wrap (a pan of 3 pi / 2 is not -pi / 2 for a PTU).
        return int(np.clip(np.round(a / self.res), self.lo, self.hi))

    def command(self, angle: float) -> None:
        t = self.to_steps(angle)
        if t != self.target:
            self.budget = 0.0
        self.target = t

    def step(self, dt: float) -> None:
        if self.pos == self.target:
            self.budget = 0.0
            return
        self.budget += self.rate * dt
        n = min(int(np.floor(self.budget / self.res + 1e-9)), abs(self.target - self.pos))
        self.pos += n if self.target > self.pos else -n
        self.budget -= n * self.res
        if self.pos == self.target:
            self.budget = 0.0

    @property
    def angle(self) -> float:
        return float(self.pos * self.res)

    @property
    def target_angle(self) -> float:
        return float(self.target * self.res)


class PanTiltUnit:
    """A pan-tilt unit: ``command`` a target, ``step`` time forward, read the reached ``pan``.

    >>> ptu = PanTiltUnit(PTUConfig(pan_rate=np.deg2rad(10)))
    >>> ptu.command(np.deg2rad(30)); ptu.step(1.0); round(np.rad2deg(ptu.pan))
    10
    """

    def __init__(self, config: PTUConfig = PTUConfig(), pan: float = 0.0, tilt: float = 0.0):
        self.config = config
        self._pan = _Axis(config.pan_limits, config.resolution, config.pan_rate, pan, "pan")
        self._tilt = _Axis(config.tilt_limits, config.resolution, config.tilt_rate, tilt, "tilt")

    def command(self, pan: float, tilt: float | None = None) -> None:
        """Set the targets (clipped to the limits, rounded to a step); ``tilt=None`` keeps its target."""
        self._pan.command(pan)
        if tilt is not None:
            self._tilt.command(tilt)

    def step(self, dt: float) -> PTUState:
        """Move both axes toward their targets for ``dt`` seconds; returns the new state."""
        dt = float(dt)
        if not (np.isfinite(dt) and dt >= 0):
            raise DataError(f"PTU step dt must be finite and >= 0, got {dt}")
        self._pan.step(dt)
        self._tilt.step(dt)
        return self.state

    @property
    def pan(self) -> float:
        """Reached pan (rad, vehicle frame): what the sonar samples."""
        return self._pan.angle

    @property
    def tilt(self) -> float:
        return self._tilt.angle

    @property
    def state(self) -> PTUState:
        return PTUState(self._pan.angle, self._tilt.angle, self._pan.target_angle, self._tilt.target_angle)

    def time_to_reach(self, pan: float) -> float:
        """Seconds to move from the reached pan to ``pan`` (after clipping and rounding)."""
        steps = abs(self._pan.to_steps(pan) - self._pan.pos)
        return steps * self.config.resolution / self.config.pan_rate
