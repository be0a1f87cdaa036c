"""The limits of the values linegraph accepts, each with its reason: the one place they are stated.

The boundaries where data enters -- the event constructors (:mod:`linegraph.stream`), the
line model (:mod:`linegraph.line_model`), the GTSAM factors (:mod:`linegraph.factors`) and
the line extractors (:mod:`linegraph.frontend`) -- refuse a value outside them with a
one-line :class:`~linegraph.errors.DataError` naming the field. The limits are loose on
purpose: they catch corrupt, mis-scaled and absurd values, never a real measurement of the
sensors and vehicles linegraph models (the marina log's largest values are quoted beside).
:class:`DataLimits` (below) holds the stricter plausibility limits of a vehicle's logs.
"""

import math
from dataclasses import dataclass, fields

from linegraph.errors import ConfigError

#: ``|t|`` (s). Times are seconds: from 0 in a simulation, Unix or day time in a log (the marina
#: log: 1.09e9). 1e10 s is 317 years: beyond it a value is a timestamp in ms / us / ns, or garbage
MAX_ABS_TIME = 1e10

#: control interval dt (s). A velocity held for over an hour is a gap in the log, not a
#: dead-reckoning sample (the marina DVL: 0.2 s at most)
MAX_CONTROL_DT = 3600.0

#: ``|v_x|``, ``|v_y|`` (m/s). 20 m/s (39 kn) is beyond any AUV, ROV or survey boat, and a DVL loses
#: bottom lock far below it (the marina: 1.5 m/s)
MAX_SPEED = 20.0

#: ``|omega|`` (rad/s). Two turns a second is beyond any vehicle's yaw rate and inside a MEMS
#: gyro's measuring range (the marina: 0.18 rad/s)
MAX_YAW_RATE = 4.0 * math.pi

#: ``|x|``, ``|y|`` of a pose and ``|rho|`` of a map line (m), and ``|e_rho|`` of a line residual. A local map
#: frame in metres: 1e7 m is the size of the Earth. Bounded inputs also keep every whitened
#: squared error finite (1e7 m over the sigma floor below squares to 1e28, far from overflow)
MAX_COORDINATE = 1e7

#: ``|angle|`` (rad) of a heading, a pose angle or a line angle. Unwrapped angles are fine; beyond
#: 1e4 rad (1600 turns) the value is in a wrong unit or garbage (float spacing is still 2e-12 rad)
MAX_ANGLE = 1e4

#: ``|rho|`` (m) of a measured line in the vehicle frame: ten times the longest range of the modelled
#: sonars (P900 900 kHz, 100 m; the marina's Miniking: 50 m)
MAX_RANGE = 1e3

#: floor of a measurement's standard deviation: of a line's rho (m) and theta (rad), of a
#: heading (rad). Five orders below the finest resolution of any modelled sensor (1 cm range
#: bins, 0.18-deg beams, a 0.5-deg compass), so no real measurement is refused, while an
#: over-confident covariance (line covariances x 1e-12 drove the EKF kilometres
#: away) is. The factor graphs' ill-conditioned test problems sit at this floor
SIGMA_MIN = 1e-7

#: ceiling of a line's rho standard deviation (m): a line uncertain by more than the sonar
#: range limit carries no information
SIGMA_RHO_MAX = MAX_RANGE

#: ceiling of an angle's standard deviation (rad), a line's theta or a heading: uncertain over
#: half a turn, an angle carries no information (and wrapping makes larger values meaningless)
SIGMA_ANGLE_MAX = math.pi

#: condition number (largest / smallest eigenvalue) of a 2x2 line covariance. Beyond it the
#: matrix is singular in all but name: whitening amplifies rounding by its square root (1e5).
#: Real ones stay far below: the marina's (a 50-m lever arm on the floors) reach 3e5
MAX_CONDITION = 1e10

#: standard deviation of a velocity noise (``Control.Q``; m/s for v_x, v_y, rad/s for omega):
#: a noise larger than the largest plausible speed or yaw rate carries no information
SIGMA_SPEED_MAX = MAX_SPEED
SIGMA_YAW_RATE_MAX = MAX_YAW_RATE

#: a sonar intensity or point weight: fractions of full scale, or raw ADC counts (32-bit: 4.3e9).
#: Beyond it a value is garbage or in a wrong unit, and the weighted moments of the line fits
#: (w x^2 summed over 1e6 points at MAX_RANGE) stay twenty orders below overflow
MAX_INTENSITY = 1e12

#: the smallest positive point weight: the fits square the weights (effective point count
#: ``(sum w)^2 / sum w^2``), which underflow to zero below ~1e-154. A weight this far below any
#: intensity scale (float32 denormals reach 1e-45) is a wrong unit; zero weights are dropped
MIN_WEIGHT = 1e-100

#: cells of a Hough accumulator (2**24, 128 MB of float64). The defaults need 1.2e5 (multibeam,
#: 100 m at 15 cm x 2 deg) and 6e4 (MSIS, 50 m at 30 cm x 1 deg); a finer grid is a mistake
MAX_ACCUMULATOR_CELLS = 2 ** 24

#: pixels of a polar-to-Cartesian resampling (about 45 bytes each for the remap tables and their
#: temporaries: ~1 GB). The MB2250 at 2 cm needs 3.5e5; a long-range sonar needs coarser pixels
MAX_CARTESIAN_PIXELS = 2 * 10 ** 7

#: beams of one sonar frame that reach the line extractors. Real forward-looking multibeams
#: have 256-1024 (a dense lidar-like LaserScan a few thousand); the extractors' split steps
#: grow faster than linearly in the beam count, so a frame with more beams is thinned to every
#: k-th beam (k = ceil(n / this)) in linear time before it is used, never left to hang the run
MAX_SCAN_BEAMS = 4096

#: poses of one planned path (nav_msgs/Path) the PTU's lookahead reads: an hour at 10 Hz. Only
#: the next sonar interval of it is used, so a longer one is a planner's whole mission, refused
#: rather than copied on every message
MAX_PLAN_POSES = 36000

#: s by which two topics' header clocks may disagree, each measured against the bag's record
#: time of its first message. Driver latency and a sonar's buffered frames stay well under a
#: few seconds; beyond this a sensor runs on another clock (an unsynchronised computer, a time
#: zone, a GPS-week offset) and its samples would be fused at the wrong times
MAX_CLOCK_SKEW = 30.0

#: s by which a waited-for stream (velocity, IMU, sonar) may lag the newest sample before it is
#: taken as silent and no longer waited for. Bags reorder topics by a few seconds (a sonar's
#: frames are recorded after the DVL samples that follow their stamps); a minute is far beyond
#: that
MAX_STREAM_LAG = 60.0

#: samples that may wait for a lagging stream before it is taken as silent: about 10 MB (some
#: 500 bytes each), several minutes of a vehicle's topics. A replay at many times real time can
#: run one topic's thread a minute of stamps ahead for a moment; only a buffer this full is a
#: topic that stopped
MAX_WAITING_SAMPLES = 20_000


@dataclass(frozen=True)
class DataLimits:
    """What a vehicle's logs may hold: the plausibility limits the loaders of
    :mod:`linegraph.sources.datasets` and the marina navigation check, stricter than the boundary limits
    above (a log is a real survey vehicle's, not any input). ``NaN`` and the loggers' 32767 flag
    mean "no value" and are never outside a limit; ``+-inf`` is outside every one. Each is far from
    what the real log holds (its largest value is quoted beside it) and from what a corrupt token
    gives, so they bound plausibility and are not tuning parameters. :data:`LIMITS` is the one
    instance every check uses."""

    #: m/s, fastest plausible motion on any axis (DVL velocity, DGPS speed and fix-to-fix
    #: motion, PID velocity estimate): a small AUV moves a few m/s at most; the log's largest
    #: is 3.5 m/s (a DVL water-track sample)
    max_speed: float = 10.0
    #: rad/s, fastest plausible turn on any axis (MTi gyro, PID yaw-rate estimate): half a turn
    #: a second; the log's largest is 0.19 rad/s
    max_rate: float = math.pi
    #: m/s^2, the MTi accelerometer's full scale (5 g); the log's largest is 9.96 (gravity)
    max_accel: float = 50.0
    #: m, longest sonar range: the Miniking MSIS's largest range setting (the marina's is 50 m)
    max_sonar_range: float = 100.0
    #: range bins per ping: far above any MSIS setting (the marina's is 500); bounds the
    #: memory a set-up asks for
    max_range_bins: int = 10_000
    #: pings per head turn: a 0.05-deg step, finer than any MSIS step setting (the marina's
    #: is 1.8 deg, 200 pings)
    max_pings_per_turn: int = 7200
    #: largest echo intensity: the MSIS logs 8-bit amplitudes
    max_echo: float = 255.0
    #: s, longest pause between consecutive rows of a log: the navigation logs' longest is
    #: 1.0 s (DGPS, 1 Hz) and the ping table's 10.6 s (a pause of the head); a longer hole is a
    #: corrupt time or rows of another run, and would be integrated over as one step
    max_gap: float = 60.0
    #: s, how much later a navigation log may start, or earlier end, than the span the scans
    #: need (:mod:`linegraph.sources.marina.coverage`): the shipped logs start within 0.9 s of each
    #: other; 2 s is two DGPS periods
    coverage_slack: float = 2.0
    #: deg, range of a compass heading or a course over ground (clockwise from north)
    compass_deg: tuple[float, float] = (0.0, 360.0)
    #: deg, range of a logged attitude angle (roll, pitch, MTi yaw)
    attitude_deg: tuple[float, float] = (-180.0, 180.0)
    #: deg, WGS84 latitude and longitude ranges
    latitude_deg: tuple[float, float] = (-90.0, 90.0)
    longitude_deg: tuple[float, float] = (-180.0, 180.0)


#: The limits every loader and the marina navigation check against.
LIMITS = DataLimits()

#: MSIS pings waiting for their sector to close (the head to turn ``sonar.sector_deg``). A
#: sector is at most two turns (720 deg), 14,400 pings at the finest head step of
#: :class:`DataLimits` (0.05 deg); three turns' worth at that step is room to spare. A head that
#: stops turning would otherwise gather pings for ever (about 500 bytes each: 11 MB here). The
#: frontend holds fewer when the head's own step is known (three sectors' worth of it)
MAX_SECTOR_PINGS = 3 * LIMITS.max_pings_per_turn

#: sectors' worth of pings, at the head's measured step, that may wait before the head is taken
#: to have stalled: a sector closes after one; three leave room for a slower stretch of the turn
STALLED_SECTORS = 3


# ----------------------------------------------------------------------------- config ranges
#
# The physical ranges of configuration values (linegraph.config reads them from files and
# --set; each config dataclass checks its fields in __post_init__ with check_fields). Like
# the limits above they are loose: they refuse a wrong unit, a typo and garbage, never a
# setting of a real vehicle.

#: ``|x|``, ``|y|`` of a sensor's mounting in the vehicle frame (m): the largest survey ship is about
#: 100 m long, so a lever arm beyond it is a wrong unit (mm) or a typo
MAX_MOUNT_OFFSET = 100.0

#: ``|angle|`` (deg) of a mounting yaw or a head's zero: one turn either way (a value beyond it
#: is in a wrong unit, e.g. rad x 1000, or garbage)
MAX_MOUNT_ANGLE_DEG = 360.0

#: an interval, period or tolerated gap of a sensor stream (s): beyond an hour a survey has no
#: keyframe, heading or bridged gap left in it (the same hour as MAX_CONTROL_DT)
MAX_INTERVAL = 3600.0

#: a duration of a run (s), e.g. an evaluation window: the time limit above
MAX_DURATION = MAX_ABS_TIME


#: deg/s: a pan-tilt unit turning faster than a full turn a second is no PTU (a config error)
MAX_PTU_RATE_DEG = 360.0


class FieldRangeError(ConfigError):
    """A config field outside its range: ``field`` (its name in its dataclass, ``[i]`` for an
    item) and ``detail`` (the text after the key) let :mod:`linegraph.config` name the field by
    its full dotted key in the file."""

    def __init__(self, section: str, field: str, detail: str) -> None:
        self.field, self.detail = field, detail
        super().__init__(f"{section + '.' if section else ''}{field}{detail}")


@dataclass(frozen=True)
class Range:
    """An interval ``lo .. hi`` (each end closed unless ``*_open``) in ``unit``, with the reason
    for it. An infinite end is allowed as a value only when that end is closed (``Range(0,
    math.inf)`` takes ``inf``: "disabled"); every other value must be finite."""

    lo: float
    hi: float
    unit: str = ""
    reason: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, v: float) -> bool:
        if math.isnan(v):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        text = f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        return text + (f" {self.unit}" if self.unit else "")


def positive(hi: float = math.inf, unit: str = "", reason: str = "") -> Range:
    """``(0, hi)``, finite: a sigma, a cell size, a rate (``hi`` is closed when finite)."""
    return Range(0.0, hi, unit, reason, lo_open=True, hi_open=math.isinf(hi))


def non_negative(hi: float = math.inf, unit: str = "", reason: str = "") -> Range:
    """``[0, hi)``, finite (``hi`` is closed when finite)."""
    return Range(0.0, hi, unit, reason, hi_open=math.isinf(hi))


def symmetric(bound: float, unit: str = "", reason: str = "") -> Range:
    """``[-bound, bound]``."""
    return Range(-bound, bound, unit, reason)


def _float_items(name: str, value):
    """``(key, float)`` of a float field, of each float of a tuple field (``name[i]``); ints,
    bools, text, None and sections give nothing."""
    if isinstance(value, bool) or value is None:
        return
    if isinstance(value, float):  # np.float64 is a float too
        yield name, float(value)
    elif isinstance(value, (tuple, list)):
        for i, v in enumerate(value):
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                yield f"{name}[{i}]", float(v)


def _show(v) -> str:
    return repr(float(v)) if isinstance(v, float) else repr(v)


def check_fields(cfg, section: str, ranges: dict) -> None:
    """Every float of the dataclass ``cfg`` (tuple items too) finite unless its range has an
    infinite closed end, and each field named in ``ranges`` (field -> :class:`Range`, which a
    tuple field's every item must meet, or a tuple of them, one per item) inside its range;
    int fields are checked the same way.

    Raises:
        FieldRangeError: one line, ``section.field = value is outside RANGE (reason)``.
    """
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        spec = ranges.get(f.name)
        for i, (key, v) in enumerate(_float_items(f.name, value)):
            rng = spec[i] if isinstance(spec, tuple) else spec
            if rng is None and not math.isfinite(v):
                raise FieldRangeError(section, key, f" = {_show(v)} is not a finite number")
            if rng is not None and v not in rng:
                raise _outside(section, key, v, rng)
        if isinstance(spec, Range) and isinstance(value, int) and not isinstance(value, bool) and value not in spec:
            raise _outside(section, f.name, value, spec)


def _outside(section: str, key: str, v, rng: Range) -> FieldRangeError:
    why = f" ({rng.reason})" if rng.reason else ""
    return FieldRangeError(section, key, f" = {_show(v)} is outside {rng}{why}")


def check_choice(section: str, field: str, value, choices) -> None:
    """``value`` one of ``choices`` (a FieldRangeError naming them)."""
    if value not in choices:
        raise FieldRangeError(section, field, f" = {value!r} is not one of {', '.join(map(repr, choices))}")
