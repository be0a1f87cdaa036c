"""What the marina's input data may hold: every plausibility limit, in one place.

The loaders of :mod:`linegraph.datasets` and the navigation of :mod:`linegraph.marina` refuse
a value outside these limits with a :class:`~linegraph.errors.DataError` naming the file and
line (or the field) and the limit, instead of letting it move a result. ``NaN`` and the
loggers' 32767 flag mean "no value" and are never outside a limit (each loader says what it
does with a missing value); ``+-inf`` is a value, and outside every limit.

Each limit is far from what the real log holds (its largest value is quoted beside it) and
far from what a corrupt token gives, so the real log passes untouched and a corrupt one does
not: they bound *plausibility*, they are not tuning parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class DataLimits:
    """The limits (module docstring); :data:`LIMITS` is the one instance every check uses."""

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
    #: need (:mod:`linegraph.marina.coverage`): the shipped logs start within 0.9 s of each
    #: other; 2 s is two DGPS periods
    coverage_slack: float = 2.0
    #: deg, range of a compass heading or a course over ground (clockwise from north)
    compass_deg: tuple = (0.0, 360.0)
    #: deg, range of a logged attitude angle (roll, pitch, MTi yaw)
    attitude_deg: tuple = (-180.0, 180.0)
    #: deg, WGS84 latitude and longitude ranges
    latitude_deg: tuple = (-90.0, 90.0)
    longitude_deg: tuple = (-180.0, 180.0)


#: The limits every loader and the marina navigation check against.
LIMITS = DataLimits()
