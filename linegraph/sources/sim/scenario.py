"""Simulated scenarios: a map, a trajectory made of control legs, sensors and noise.

A scenario file is a map file (:mod:`linegraph.sources.sim.world`) with extra fields::

    "trajectory": {
      "start": [x, y, psi],                      # pose in W at t = 0 (the map frame origin)
      "dt": 0.1,                                 # control period (s)
      "legs": [{"duration": s, "v": m/s, "omega": rad/s, "vy": m/s}, ...],
      "repeat": 1                                # how many times the legs are flown
    },
    "sensor": {"max_range": 10, "fov_deg": 90, "min_length": 0.5,
               "sigma_rho": 0.05, "sigma_theta_deg": 1.0, "period": 1.0},
    "noise":  {"velocity_fraction": 0.1}         # odometry noise std = fraction x max |u| per axis
              or {"sigma_v": m/s, "sigma_vy": m/s, "sigma_omega_deg": deg/s},
    "compass": {"sigma_deg": 2.0, "period": 1.0} # optional

:func:`simulate` turns a scenario and a seed into the event stream of :mod:`linegraph.stream`
and the ground truth. The same seed gives the same noise draws.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from linegraph.errors import ConfigError
from linegraph.factors.odometry import motion_model
from linegraph.geometry import wrap_angle
from linegraph.recording import Recording, Truth
from linegraph.sources.sim.line_sensor import LineSensorConfig, observe_lines
from linegraph.sources.sim.world import LineMap, load_map
from linegraph.stream import Control, Event, Heading, LineScan


@dataclass(frozen=True)
class Leg:
    duration: float
    v: float
    omega: float = 0.0
    vy: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """Everything a simulated run needs, with defaults for the optional parts."""

    map: LineMap
    start: tuple[float, float, float]
    legs: tuple[Leg, ...]
    dt: float = 0.1
    repeat: int = 1
    sensor: LineSensorConfig = field(default_factory=LineSensorConfig)
    sensor_period: float = 1.0
    sigma_u: tuple[float, float, float] = (0.05, 0.05, np.deg2rad(1.0))
    compass_sigma: Optional[float] = None
    compass_period: float = 1.0

    @property
    def duration(self) -> float:
        return self.repeat * sum(leg.duration for leg in self.legs)


def scenario_from_map(m: LineMap) -> Scenario:
    """Read the scenario fields of a map's JSON (see the module docstring)."""
    tr = m.extra.get("trajectory")
    if not tr or "legs" not in tr:
        raise ConfigError(f"map {m.name!r} has no trajectory; it is a map, not a scenario")
    legs = tuple(Leg(float(l["duration"]), float(l.get("v", 0.0)), float(l.get("omega", 0.0)), float(l.get("vy", 0.0)))
                 for l in tr["legs"])
    if any(l.duration <= 0 for l in legs):
        raise ConfigError(f"scenario {m.name!r}: every leg needs a positive duration")
    s: dict[str, Any] = m.extra.get("sensor", {})
    sensor = LineSensorConfig(
        max_range=float(s.get("max_range", 10.0)), fov=np.deg2rad(float(s.get("fov_deg", 90.0))),
        min_length=float(s.get("min_length", 0.5)), sigma_rho=float(s.get("sigma_rho", 0.05)),
        sigma_theta=np.deg2rad(float(s.get("sigma_theta_deg", 1.0))),
    )
    n: dict[str, Any] = m.extra.get("noise", {})
    if "velocity_fraction" in n:
        f = float(n["velocity_fraction"])
        vmax = max(abs(l.v) for l in legs)
        vymax = max(max(abs(l.vy) for l in legs), vmax)
        wmax = max(abs(l.omega) for l in legs)
        sigma_u = (f * vmax, f * vymax, f * wmax)
    else:
        sigma_u = (float(n.get("sigma_v", 0.05)), float(n.get("sigma_vy", 0.05)), np.deg2rad(float(n.get("sigma_omega_deg", 1.0))))
    c = m.extra.get("compass")
    return Scenario(
        map=m, start=tuple(float(v) for v in tr.get("start", (0.0, 0.0, 0.0))), legs=legs,
        dt=float(tr.get("dt", 0.1)), repeat=int(tr.get("repeat", 1)), sensor=sensor,
        sensor_period=float(s.get("period", 1.0)), sigma_u=sigma_u,
        compass_sigma=None if not c else np.deg2rad(float(c["sigma_deg"])),
        compass_period=1.0 if not c else float(c.get("period", 1.0)),
    )


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A scenario shipped with the package (``loop``, ...) or from a JSON file."""
    return scenario_from_map(load_map(name_or_path))


@dataclass
class Simulation:
    """A simulated run: the event stream and the ground truth.

    ``gt_times``/``gt_poses`` at every control step; ``scan_times``/``scan_poses`` at each
    sonar frame; ``scan_walls[k]`` the true wall index of each line of frame ``k``.
    """

    events: list[Event]
    gt_times: np.ndarray
    gt_poses: np.ndarray
    scan_times: np.ndarray
    scan_poses: np.ndarray
    scan_walls: list[list[int]]
    scenario: Scenario

    def recording(self, info: Optional[dict] = None) -> Recording:
        """The run as the pipeline takes it: events, start pose, truth and the true walls."""
        return Recording(self.scenario.map.name, self.events, tuple(float(v) for v in self.scenario.start),
                         Truth(self.gt_times, self.gt_poses), walls=self.scenario.map.segments,
                         info=dict(info or {}))


def true_controls(sc: Scenario) -> np.ndarray:
    """``(n, 3)`` true body velocities, one row per control step."""
    rows = []
    for _ in range(sc.repeat):
        for leg in sc.legs:
            n = int(round(leg.duration / sc.dt))
            rows.append(np.tile([leg.v, leg.vy, leg.omega], (n, 1)))
    return np.vstack(rows)


def simulate(sc: Scenario, seed: int = 0, pan=None) -> Simulation:
    """Run the scenario: integrate true controls, add odometry noise, sample the sensors.

    The noise draws come from one generator seeded by ``seed`` in a fixed order (odometry
    first, then sensor), so every backend sees the same stream for the same seed. ``pan`` is
    an optional function ``t -> pan angle`` for the sensor (attention experiments).
    """
    rng_odo = np.random.default_rng([seed, 0])
    rng_sensor = np.random.default_rng([seed, 1])
    rng_compass = np.random.default_rng([seed, 2])
    U = true_controls(sc)
    Q = np.diag(np.square(sc.sigma_u))
    noise = rng_odo.normal(0.0, 1.0, U.shape) * np.asarray(sc.sigma_u)
    pose = np.array(sc.start, dtype=float)
    events: list[Event] = []
    gt_t, gt_p = [0.0], [pose.copy()]
    scan_t, scan_p, scan_w = [], [], []
    walls = sc.map.segments
    steps_per_scan = max(1, int(round(sc.sensor_period / sc.dt)))
    steps_per_compass = max(1, int(round(sc.compass_period / sc.dt)))
    for k, u in enumerate(U, start=1):
        t = k * sc.dt
        pose = motion_model(pose, u, sc.dt)[0]
        gt_t.append(t)
        gt_p.append(pose.copy())
        events.append(Control(t, sc.dt, u + noise[k - 1], Q))
        if sc.compass_sigma is not None and k % steps_per_compass == 0:
            events.append(Heading(t, wrap_angle(pose[2] + rng_compass.normal(0, sc.compass_sigma)), sc.compass_sigma))
        if k % steps_per_scan == 0:
            obs, ids = observe_lines(pose, walls, sc.sensor, rng_sensor, pan=0.0 if pan is None else pan(t))
            events.append(LineScan(t, tuple(obs)))
            scan_t.append(t)
            scan_p.append(pose.copy())
            scan_w.append(ids)
    return Simulation(events, np.array(gt_t), np.array(gt_p), np.array(scan_t), np.array(scan_p), scan_w, sc)
