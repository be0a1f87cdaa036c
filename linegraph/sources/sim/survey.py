"""Long simulated surveys: a quay lined with pier fingers, kilometres of it (scaling benchmarks).

**World.** A straight quay wall along +x at ``y = 0`` with a pier finger every ``spacing``
metres, each ``finger_width`` wide and reaching ``finger_length`` out (+y). A finger is three
walls (its two sides and its end cap) and the quay between two fingers one more, so the map
has four walls a finger. ``corridor=True`` adds the facing quay across a channel
``2 (finger_length + standoff)`` wide, its fingers pointing back (eight walls a spacing): a
long corridor whose side walls all run along x.

**Trajectory.** Along the finger tips at ``standoff`` metres, at ``speed``, weaving gently
(yaw rate ``+-weave_rate`` so the heading swings ``+-weave_rate weave_period / 4``) so the
headings vary as a real survey's do; one sonar frame every ``period`` s, with a forward
sensor of ``fov_deg`` and ``max_range``. The world is as long as ``keyframes`` frames need
(plus one sensor range), so a survey of ``keyframes`` frames has about
``keyframes * period * speed / spacing`` fingers in view over its course.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.errors import ConfigError
from linegraph.sources.sim.line_sensor import LineSensorConfig
from linegraph.sources.sim.scenario import Leg, Scenario
from linegraph.sources.sim.world import LineMap


@dataclass(frozen=True)
class SurveyConfig:
    """A long survey along a quay with pier fingers (module docstring)."""

    #: sonar frames (keyframes) the survey lasts
    keyframes: int = 1000
    #: metres between two fingers: 12 m puts ~670 walls along 4000 keyframes at 0.5 m/s, of
    #: which the forward sonar sees ~500 (a finger's far side faces away from it)
    spacing: float = 12.0
    #: metres a finger reaches out from the quay
    finger_length: float = 10.0
    #: metres across a finger
    finger_width: float = 2.0
    #: metres between the finger tips and the track
    standoff: float = 5.0
    #: a second quay facing the first across the channel (a corridor of parallel walls)
    corridor: bool = False
    #: survey speed, m/s (an ROV or a small survey boat)
    speed: float = 0.5
    #: yaw rate of the weave, rad/s (0.01 with a 40 s period: heading within +-6 deg)
    weave_rate: float = 0.01
    #: seconds of one weave (left, right, back)
    weave_period: float = 40.0
    #: a forward sonar: field of view in degrees and range in metres (20 m reaches the quay
    #: wall between the fingers from the track: ~3 lines a frame)
    fov_deg: float = 130.0
    max_range: float = 20.0
    #: seconds between sonar frames
    period: float = 1.0
    #: control period, s (10 Hz DVL / gyro)
    dt: float = 0.1
    #: compass noise in degrees, None for no compass
    compass_sigma_deg: float | None = 2.0
    #: where along x (m of W) the survey starts: a survey kilometres from the map origin is
    #: what the end of a long one looks like to a factor graph, without the run to get there
    start_x: float = 0.0

    def __post_init__(self) -> None:
        if self.keyframes < 1 or self.spacing <= self.finger_width or self.finger_width <= 0:
            raise ConfigError("survey: keyframes must be >= 1 and spacing > finger_width > 0")
        if min(self.finger_length, self.standoff, self.speed, self.max_range, self.period, self.dt) <= 0:
            raise ConfigError("survey: lengths, speed, range and periods must be > 0")
        if self.weave_period <= 0 or not 0 < self.fov_deg <= 360:
            raise ConfigError("survey: weave_period must be > 0 and fov_deg in (0, 360]")


def _finger_walls(x: float, cfg: SurveyConfig, side: float, y0: float) -> list[list[float]]:
    """The quay piece before the finger at ``x`` and the finger's three walls; ``side`` +1
    for fingers reaching +y from a quay at ``y0``, -1 for the facing quay."""
    w, length = cfg.finger_width, cfg.finger_length
    tip = y0 + side * length
    return [[x - cfg.spacing + w, y0, x, y0],          # quay between the previous finger and this one
            [x, y0, x, tip], [x, tip, x + w, tip], [x + w, tip, x + w, y0]]


def survey_map(cfg: SurveyConfig) -> LineMap:
    """The quay (and, for a corridor, the facing quay) long enough for ``cfg.keyframes`` frames."""
    length = cfg.keyframes * cfg.period * cfg.speed + 2 * cfg.max_range
    n = int(np.ceil(length / cfg.spacing)) + 1
    xs = cfg.start_x - cfg.max_range + cfg.spacing * np.arange(n)
    walls = [wall for x in xs for wall in _finger_walls(float(x), cfg, +1.0, 0.0)]
    if cfg.corridor:
        far = 2.0 * (cfg.finger_length + cfg.standoff)
        walls += [wall for x in xs for wall in _finger_walls(float(x), cfg, -1.0, far)]
    kind = "corridor" if cfg.corridor else "quay"
    return LineMap(f"survey_{kind}", np.array(walls).reshape(-1, 2, 2),
                   f"{kind} with pier fingers every {cfg.spacing:g} m, {len(walls)} walls")


def survey_scenario(cfg: SurveyConfig = SurveyConfig()) -> Scenario:
    """The survey as a :class:`~linegraph.sources.sim.scenario.Scenario` (``simulate`` runs it)."""
    quarter = cfg.weave_period / 4.0
    weave = (Leg(quarter, cfg.speed, cfg.weave_rate), Leg(2 * quarter, cfg.speed, -cfg.weave_rate),
             Leg(quarter, cfg.speed, cfg.weave_rate))
    repeat = int(np.ceil(cfg.keyframes * cfg.period / cfg.weave_period))
    sensor = LineSensorConfig(max_range=cfg.max_range, fov=np.deg2rad(cfg.fov_deg))
    compass = None if cfg.compass_sigma_deg is None else float(np.deg2rad(cfg.compass_sigma_deg))
    return Scenario(map=survey_map(cfg), start=(cfg.start_x, cfg.finger_length + cfg.standoff, 0.0), legs=weave,
                    dt=cfg.dt, repeat=repeat, sensor=sensor, sensor_period=cfg.period,
                    sigma_u=(0.05, 0.05, float(np.deg2rad(1.0))), compass_sigma=compass, compass_period=cfg.period)
