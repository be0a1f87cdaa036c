"""Sensor-pointing policies behind one interface (docs/METHOD.md §5, "sensor configurations").

Every policy answers, at a sonar time ``t``::

    pan = policy.next_pan(t, pose, velocity_dir, segments, ptu_state)

with ``pose = (x, y, psi)`` the current estimate in the map frame W, ``velocity_dir`` the
direction of motion in W (an angle in rad, or a 2-vector ``(v_x, v_y)`` in W; ``None`` when
unknown), ``segments`` the ``(N, 2, 2)`` map-frame landmark endpoints, and ``ptu_state`` the
PTU's :class:`~linegraph.attention.ptu.PTUState` (or just its reached pan). The answer is a
pan command in the vehicle frame, on the PTU's step grid within ``[-pi, pi]``; the PTU then
moves toward it within its rate limit.

* **P1** fixed world direction: look along +X of the map, ``pan = wrap(0 - psi)``;
* **P2** along the direction of motion, ``pan = wrap(course - psi)`` (forward when not moving);
* **P3** sweep left-right at 10 deg/s on its own clock (unsynchronised with the sonar): a
  triangle wave of amplitude ``A`` (90 deg), ``pan(t) = tri(rate t + phase)``, starting at 0
  and turning left first;
* **A1** attentive winner-take-all without IoLR, **A2** with IoLR (``k = 0.9``); both do a
  full sweep (to one pan limit and on to the other, lingering on views that pin the
  position: :class:`Attentive`) before attending, and sweep again whenever nothing is known
  within ``r_max`` (:func:`~linegraph.attention.salience.attend`).
  With ``explore=True`` (beyond the thesis; off by default, docs/ATTENTION.md: it fixes pier C
  and costs pier D) they look along the motion while the vehicle is on new ground
  (:meth:`Attentive.on_new_ground`) and attend when it revisits.

Policies keep only their own small state (sweep direction, smoothing history) and are
deterministic: the same inputs give the same pans. :meth:`Policy.reset` starts a new run.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from typing import Optional

import numpy as np

from linegraph.attention.ptu import PTUState
from linegraph.attention.salience import (
    DEFAULT_FOV,
    DEFAULT_MAX_RANGE,
    PAN_LIMITS,
    PAN_RESOLUTION,
    attend,
    bearing_to_pan,
    quantise_pan,
    sweep_target,
)
from linegraph.attention.local_map import check_pose, pins_position
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle

POLICY_NAMES = ("FWD", "P1", "P2", "P3", "A1", "A2")


def reached_pan(ptu_state) -> float:
    """The reached pan of a :class:`PTUState`, or ``ptu_state`` itself when it is a number."""
    pan = ptu_state.pan if isinstance(ptu_state, PTUState) else ptu_state
    pan = float(0.0 if pan is None else pan)
    if not np.isfinite(pan):
        raise DataError(f"PTU pan must be finite, got {pan}")
    return pan


def course_angle(velocity_dir) -> Optional[float]:
    """Direction of motion in W from an angle or a 2-vector; ``None`` if unknown or standing still."""
    if velocity_dir is None:
        return None
    v = np.asarray(velocity_dir, dtype=float)
    if not np.all(np.isfinite(v)):
        raise DataError(f"velocity_dir must be finite, got {v.tolist()}")
    if v.ndim == 0:
        return float(wrap_angle(v))
    if v.shape != (2,):
        raise DataError(f"velocity_dir must be an angle or a 2-vector, got shape {v.shape}")
    if np.hypot(*v) < 1e-9:
        return None
    return float(np.arctan2(v[1], v[0]))


class Policy(ABC):
    """Where to point the sonar next; see the module docstring for the arguments."""

    name: str = ""
    #: True for a policy that reads the whole estimate (poses, covariances, landmarks) through
    #: ``next_pan_from_estimate`` instead of the mapped segments
    needs_estimate: bool = False

    def __init__(self, resolution: float = PAN_RESOLUTION):
        self.resolution = float(resolution)

    def reset(self) -> None:
        """Forget any state (call between runs)."""

    @abstractmethod
    def next_pan(self, t: float, pose, velocity_dir, segments, ptu_state) -> float:
        """Pan command (rad, vehicle frame) at time ``t``."""

    def _look(self, bearing: float, ptu_state) -> float:
        """Pan for a vehicle-frame bearing: the mechanical solution nearest the reached pan, on the step grid."""
        return quantise_pan(bearing_to_pan(wrap_angle(bearing), reached_pan(ptu_state)), self.resolution)


class FixedWorld(Policy):
    """P1: look along a fixed map direction (``direction``, default 0 = +X of the map)."""

    name = "P1"

    def __init__(self, direction: float = 0.0, resolution: float = PAN_RESOLUTION):
        super().__init__(resolution)
        self.direction = float(direction)

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        p = check_pose(pose)
        return self._look(self.direction - p[2], ptu_state)


class AlongMotion(Policy):
    """P2: look along the direction of motion (forward, pan 0, when it is unknown)."""

    name = "P2"

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        p = check_pose(pose)
        course = course_angle(velocity_dir)
        return self._look(0.0 if course is None else course - p[2], ptu_state)


class Forward(Policy):
    """``FWD``: the passive forward-looking sonar (pan held at 0; the pier's passive case)."""

    name = "FWD"

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        return 0.0


class Sweep(Policy):
    """P3: triangle-wave sweep ``[-A, A]`` at ``rate`` rad/s on its own clock.

    ``u = (rate t + A + phase) mod 4A``; ``pan = u - A`` for ``u <= 2A``, else ``3A - u``:
    at ``t = 0`` (phase 0) it is at 0 and turning left (positive pan).
    """

    name = "P3"

    def __init__(self, rate: float = np.deg2rad(10.0), amplitude: float = np.pi / 2, phase: float = 0.0,
                 resolution: float = PAN_RESOLUTION):
        super().__init__(resolution)
        if not (np.isfinite(rate) and rate > 0):
            raise ConfigError(f"sweep rate must be > 0, got {rate}")
        if not (np.isfinite(amplitude) and 0 < amplitude <= np.pi):
            raise ConfigError(f"sweep amplitude must lie in (0, pi], got {amplitude}")
        self.rate, self.amplitude, self.phase = float(rate), float(amplitude), float(phase)

    def pan_at(self, t: float) -> float:
        if not np.isfinite(t):
            raise DataError(f"time must be finite, got {t}")
        a = self.amplitude
        u = np.mod(self.rate * float(t) + a + self.phase, 4 * a)
        pan = u - a if u <= 2 * a else 3 * a - u
        return quantise_pan(pan, self.resolution)

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        return self.pan_at(t)


class Attentive(Policy):
    """A1 / A2: the salience map's winner (:func:`~linegraph.attention.salience.attend`).

    ``initial_sweep``: before the first attentive choice, sweep to one pan limit and on to
    the other (a full turn), so the map around the start is known. The turn goes at the PTU's
    rate, but lingers where the view holds two mapped walls that are not parallel
    (:func:`~linegraph.attention.local_map.pins_position`), and before anything is mapped:
    there it steps at most ``linger`` times the FoV a call (a third: each direction stays in
    view for three frames), so each new wall enters the map in a frame whose pose two known
    walls fix. Turning limit to limit at full rate maps the walls one by one from a drifting
    pose, and the map keeps that offset; in the tank that put A1 / A2 21-24 % above the
    left-right sweep P3 (docs/ATTENTION.md, "The lingering initial turn"). ``linger=None`` is
    the thesis's turn. ``smooth``: circular mean of the last ``smooth`` winners (1 = off).

    ``explore`` (beyond the thesis; default off -- on pier C it brings A2 from 1.79 to 0.84 m
    beside FWD's 0.78 m, but on pier D it takes A2 from 1.60 to 6.78 m, iSAM2, 3 draws,
    docs/ATTENTION.md): after the initial sweep, while the vehicle
    is on new ground (:meth:`on_new_ground`) the head looks along the motion. The salience
    map scores only walls already mapped, and on a first pass those were mapped from the
    present, drifting pose: attending to them (in practice: looking back at what was just
    passed) corrects nothing, while the forward view maps both sides of the way ahead --
    the walls that will correct the pose when the vehicle comes back. On a revisit the
    attentive choice is made as in the thesis. ``guarded`` says whether the last answer
    looked along the motion; ``explore=False`` is the thesis's policy.
    ``revisit_radius`` (m; default half the attention range ``r_max / 2``: the walls seen
    from there were within the sonar's range from the path): see :meth:`on_new_ground`.
    Other keyword arguments go to
    :func:`~linegraph.attention.salience.salience_maps` (``fov``, ``max_range``,
    ``grid_spacing``, ``grid``, ``alpha_*``, ``k``).
    """

    def __init__(self, name: str = "A2", smooth: int = 1, initial_sweep: bool = True,
                 resolution: float = PAN_RESOLUTION, explore: bool = False, revisit_radius: Optional[float] = None,
                 linger: Optional[float] = 1.0 / 3.0, **params):
        super().__init__(resolution)
        if name not in ("A1", "A2"):
            raise ConfigError(f"attentive policy must be 'A1' or 'A2', got {name!r}")
        if int(smooth) < 1:
            raise ConfigError(f"smooth must be >= 1, got {smooth}")
        self.name = name
        self.smooth = int(smooth)
        self.initial_sweep = bool(initial_sweep)
        if linger is not None and not 0.0 < float(linger) <= 1.0:
            raise ConfigError(f"linger must be a share of the FoV in (0, 1] (or None: the PTU's rate), got {linger}")
        self.linger = None if linger is None else float(linger)
        self.explore = bool(explore)
        self.params = params
        r = 0.5 * float(params.get("max_range", DEFAULT_MAX_RANGE)) if revisit_radius is None else float(revisit_radius)
        if not (np.isfinite(r) and r > 0):
            raise ConfigError(f"revisit_radius must be > 0 m, got {revisit_radius}")
        self.revisit_radius = r
        self.reset()

    def reset(self) -> None:
        self.history: deque[float] = deque(maxlen=max(1, self.smooth - 1))
        self.sweep_dir = 1
        self._limits_seen: set[int] = set()
        self.sweeping = self.initial_sweep
        self.guarded = False
        self._track: list[np.ndarray] = []  # positions (W) handed to earlier calls

    def _sweep(self, pan: float, pose: np.ndarray, segments) -> float:
        """The next command of the initial turn: the far limit, or a step of ``linger`` FoV
        towards it where the view pins the position or nothing is mapped yet (class docstring)."""
        target, self.sweep_dir = sweep_target(pan, self.sweep_dir, self.resolution)
        if self.linger is None:
            return target
        fov = float(self.params.get("fov", DEFAULT_FOV))
        mapped = np.asarray(segments, dtype=float).reshape(-1, 2, 2)
        careful = len(mapped) == 0 or pins_position(pose, mapped, pan, fov,
                                                     float(self.params.get("max_range", DEFAULT_MAX_RANGE)))
        step = self.linger * fov
        if careful and abs(target - pan) > step:
            return quantise_pan(pan + np.sign(target - pan) * step, self.resolution)
        return target

    def on_new_ground(self, pose: np.ndarray, course: float) -> bool:
        """Whether the way ahead is new: no earlier position lies within ``revisit_radius``
        ``d`` of the point ``d`` ahead along ``course``, ``q = p + d (cos course, sin course)``.

        The present position is exactly ``d`` from ``q`` and the track just driven lies
        behind it, so only an earlier pass near the way ahead counts as a revisit.
        """
        if not self._track:
            return True
        d = self.revisit_radius
        q = pose[:2] + d * np.array([np.cos(course), np.sin(course)])
        return bool(np.min(np.linalg.norm(np.asarray(self._track) - q, axis=1)) >= d)

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        pan = reached_pan(ptu_state)
        self.guarded = False
        p = check_pose(pose)
        course = course_angle(velocity_dir)
        new_ground = self.explore and not self.sweeping and course is not None and self.on_new_ground(p, course)
        self._track.append(p[:2].copy())
        if new_ground:
            self.guarded = True
            return self._look(course - p[2], ptu_state)
        if self.sweeping:
            # Count a limit as seen once the head is within half a step of it.
            for sign, lim in ((1, PAN_LIMITS[1]), (-1, PAN_LIMITS[0])):
                if abs(pan - lim) <= 0.5 * self.resolution:
                    self._limits_seen.add(sign)
            if len(self._limits_seen) < 2:
                return self._sweep(pan, p, segments)
            self.sweeping = False
        cmd, world, self.sweep_dir = attend(pose, segments, pan, self.name, history=tuple(self.history),
                                            smooth=self.smooth, sweep_dir=self.sweep_dir,
                                            resolution=self.resolution, **self.params)
        if world is not None and self.smooth > 1:
            self.history.append(world)
        return cmd


def make_policy(name: str, **params) -> Policy:
    """Policy by name: ``FWD``, ``P1``, ``P2``, ``P3``, ``A1``, ``A2``; ``params`` go to its constructor."""
    if name == "FWD":
        return Forward(**params)
    if name == "P1":
        return FixedWorld(**params)
    if name == "P2":
        return AlongMotion(**params)
    if name == "P3":
        return Sweep(**params)
    if name in ("A1", "A2"):
        return Attentive(name, **params)
    raise ConfigError(f"unknown policy {name!r}; choose from {', '.join(POLICY_NAMES)}")
