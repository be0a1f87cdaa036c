"""Loaders for the navigation logs of the St. Pere Pescador marina dataset.

Each loader reads one original log as distributed (either header variant of
``SOURCE.txt``: the distribution-style headers with units, or the raw logger headers; tabs
or spaces; LF or CRLF; ``.gz`` allowed) and returns a frozen dataclass of numpy arrays in SI
units unless a field name says otherwise (``_deg``, ``_ms``, ``_knots``).

Clock: every ``time`` is the logger's ``logTime``, POSIX-style seconds (read as UTC it gives
the local CEST clock time). The DVL's own date/time fields come from a wrong clock and are
not returned.

Invalid values: the value 32767 is the loggers' invalid flag. It is never returned as a
value: it becomes NaN, and the DVL velocities also get a ``*_valid`` mask. ``nan`` tokens
stay NaN.

Row order: the loaders take ``on_disorder`` (see :func:`linegraph.datasets._text.order_rows`):
``"sort"`` (default for these logs) sorts by time and drops duplicate times with a
:class:`MarinaFormatWarning`; ``"raise"`` refuses with :class:`MarinaFormatError` at the
offending line; ``"keep"`` keeps file order. The shipped logs are strictly increasing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from linegraph.datasets._text import MarinaFormatError, Table, header_lines, order_rows, read_table, read_text

#: The loggers' invalid-value flag.
INVALID_FLAG = 32767.0

#: Column names of the DVL log (after logTime), as in its distribution header.
DVL_COLUMNS = (
    "logTime", "year", "month", "day", "hour", "minute", "second",
    "waterVelX", "waterVelY", "waterVelZ", "waterVelStatus",
    "bottomVelX", "bottomVelY", "bottomVelZ", "bottomVelStatus",
    "rangeBottom1", "rangeBottom2", "rangeBottom3", "amplitude1", "amplitude2", "amplitude3",
    "percentGoodPings", "heading", "pitch", "roll", "temperature", "pressure", "powerLevel",
    "slosv", "elosv", "distanceTravelX", "distanceTravelY",
)


def _flags_to_nan(values: np.ndarray) -> tuple[np.ndarray, int]:
    """Copy with every exact +-32767 replaced by NaN, and how many there were."""
    flagged = np.abs(values) == INVALID_FLAG
    out = values.copy()
    out[flagged] = np.nan
    return out, int(flagged.sum())


def _ordered(table: Table, on_disorder: str) -> tuple[np.ndarray, int]:
    """Rows in time order with invalid flags as NaN (never in the time column)."""
    idx = order_rows(table.values[:, 0], table.lines, table.path, on_disorder)
    values = table.values[idx]
    data, n_flags = _flags_to_nan(values[:, 1:])
    return np.column_stack([values[:, 0], data]), n_flags


@dataclass(frozen=True)
class DvlLog:
    """SonTek Argonaut DVL (with its own compass), about 1.5 Hz.

    Velocities are in the DVL's XYZ instrument frame (the raw header says
    ``CoordSystem: XYZ``), converted from the logged cm/s to m/s. A velocity is NaN and its
    ``*_valid`` entry False when its status is not 1 or any component is the 32767 flag or
    not finite.

    Attributes:
        time: (n,) logTime, s.
        water_velocity: (n, 3) water-track velocity x, y, z, m/s.
        water_valid: (n,) bool.
        bottom_velocity: (n, 3) bottom-track velocity x, y, z, m/s.
        bottom_valid: (n,) bool.
        range_bottom: (n, 3) the three beams' bottom ranges, m (unit not in the header;
            values of 1.3-1.9 m fit the marina's depth).
        heading: (n,) DVL compass heading, rad, as logged (clockwise from magnetic north by
            the instrument's convention; the offset to the vehicle axis is not known).
        pitch, roll: (n,) rad, as logged.
        temperature: (n,) deg C.
        raw: (n, 32) every column as logged in :data:`DVL_COLUMNS` order (velocities in cm/s,
            angles in deg), with 32767 flags as NaN.
        n_invalid_flags: how many 32767 flags the file held.
    """

    time: np.ndarray
    water_velocity: np.ndarray
    water_valid: np.ndarray
    bottom_velocity: np.ndarray
    bottom_valid: np.ndarray
    range_bottom: np.ndarray
    heading: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    temperature: np.ndarray
    raw: np.ndarray
    n_invalid_flags: int


def load_dvl(path: str | os.PathLike, *, on_disorder: str = "sort") -> DvlLog:
    """Read ``_040825_1735_DVL.log`` (either header variant)."""
    values, n_flags = _ordered(read_table(path, len(DVL_COLUMNS), header_word="bottomVel"), on_disorder)

    def velocity(first: int, status_col: int) -> tuple[np.ndarray, np.ndarray]:
        v = values[:, first:first + 3] / 100.0  # cm/s -> m/s
        valid = (values[:, status_col] == 1) & np.isfinite(v).all(axis=1)
        v = np.where(valid[:, None], v, np.nan)
        return v, valid

    water, water_ok = velocity(7, 10)
    bottom, bottom_ok = velocity(11, 14)
    return DvlLog(
        time=values[:, 0], water_velocity=water, water_valid=water_ok,
        bottom_velocity=bottom, bottom_valid=bottom_ok, range_bottom=values[:, 15:18],
        heading=np.deg2rad(values[:, 22]), pitch=np.deg2rad(values[:, 23]),
        roll=np.deg2rad(values[:, 24]), temperature=values[:, 25], raw=values,
        n_invalid_flags=n_flags,
    )


@dataclass(frozen=True)
class MtiLog:
    """Xsens MTi attitude and heading sensor, about 10 Hz.

    The file's header is wrong (it says position/velocity/acceleration); the columns are
    roll, pitch, yaw in degrees, gyro x, y, z in rad/s and acceleration x, y, z in m/s^2
    (``SOURCE.txt``). Angles are returned in radians. All in the MTi's own sensor frame;
    the yaw is the sensor's, whose offset and sign relative to the vehicle are not
    documented in the source.

    Attributes:
        time: (n,) logTime, s.
        roll, pitch, yaw: (n,) rad, as logged (yaw in (-pi, pi]).
        gyro: (n, 3) angular rate x, y, z, rad/s.
        accel: (n, 3) acceleration x, y, z, m/s^2 (includes gravity, about -9.8 on z).
        n_invalid_flags: how many 32767 flags the file held (became NaN).
    """

    time: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    n_invalid_flags: int


def load_mti(path: str | os.PathLike, *, on_disorder: str = "sort") -> MtiLog:
    """Read ``_040825_1735_MTi.log`` (or the raw variant's ``_MTI.log``)."""
    values, n_flags = _ordered(read_table(path, 10, header_word="accelerationZ"), on_disorder)
    rpy = np.deg2rad(values[:, 1:4])
    return MtiLog(time=values[:, 0], roll=rpy[:, 0], pitch=rpy[:, 1], yaw=rpy[:, 2],
                  gyro=values[:, 4:7], accel=values[:, 7:10], n_invalid_flags=n_flags)


@dataclass(frozen=True)
class DgpsLog:
    """DGPS fixes, 1 Hz; ground truth (the vehicle stayed at the surface).

    Attributes:
        time: (n,) logTime, s.
        lat_deg, lon_deg: (n,) WGS84 latitude north and longitude east, decimal degrees
            (converted from NMEA ddmm.mmmm / dddmm.mmmm). See
            :func:`linegraph.datasets.geo.latlon_to_local` for metres.
        status: (n,) fix status as logged (1 throughout this log).
        altitude: (n,) m. geoid_altitude: (n,) m.
        true_course_deg, magnetic_course_deg: (n,) course over ground, deg clockwise from
            north, as logged (noisy at these speeds).
        speed_knots: (n,) speed over ground, knots, as logged. speed: (n,) the same in m/s.
        n_invalid_flags: how many 32767 flags the file held (became NaN).
    """

    time: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    status: np.ndarray
    altitude: np.ndarray
    geoid_altitude: np.ndarray
    true_course_deg: np.ndarray
    magnetic_course_deg: np.ndarray
    speed_knots: np.ndarray
    speed: np.ndarray
    n_invalid_flags: int


def nmea_to_degrees(value: np.ndarray) -> np.ndarray:
    """NMEA ``(d)ddmm.mmmm`` to decimal degrees; NaN stays NaN.

    Raises:
        ValueError: a minutes part of 60 or more (not NMEA).
    """
    value = np.asarray(value, dtype=np.float64)
    sign = np.sign(value)
    a = np.abs(value)
    degrees = np.floor(a / 100.0)
    minutes = a - 100.0 * degrees
    if np.any(minutes >= 60.0):
        raise ValueError("minutes of 60 or more: not NMEA ddmm.mmmm")
    return sign * (degrees + minutes / 60.0)


def load_dgps(path: str | os.PathLike, *, on_disorder: str = "sort") -> DgpsLog:
    """Read ``_040825_1735_DGPS.log`` (either header variant; Latin-1 degree signs)."""
    table = read_table(path, 10, header_word="latitude")
    values, n_flags = _ordered(table, on_disorder)
    coords = []
    for col, what in ((1, "latitude"), (2, "longitude")):
        try:
            coords.append(nmea_to_degrees(values[:, col]))
        except ValueError as exc:
            raise MarinaFormatError(f"{table.path}: {what}: {exc}") from None
    return DgpsLog(
        time=values[:, 0], lat_deg=coords[0], lon_deg=coords[1], status=values[:, 3],
        altitude=values[:, 4], geoid_altitude=values[:, 5], true_course_deg=values[:, 6],
        magnetic_course_deg=values[:, 7], speed_knots=values[:, 8],
        speed=values[:, 8] * (1852.0 / 3600.0), n_invalid_flags=n_flags,
    )


@dataclass(frozen=True)
class PidLog:
    """The vehicle controller's log, about 5 Hz.

    Attributes:
        time: (n,) logTime, s.
        setpoint: (n, 4) normalised thrust set-points u, v, w, r in [-1, 1].
        velocity: (n, 4) the controller's velocity estimates u, v, w (m/s) and r (rad/s)
            (``velocity[0,1,2,5]`` in the header).
        velocity_quality: (n, 4) their quality in [0, 1].
        n_invalid_flags: how many 32767 flags the file held (became NaN).
    """

    time: np.ndarray
    setpoint: np.ndarray
    velocity: np.ndarray
    velocity_quality: np.ndarray
    n_invalid_flags: int


def load_pid(path: str | os.PathLike, *, on_disorder: str = "sort") -> PidLog:
    """Read ``_040825_1735_PID.log`` (a blank line after every row, CRLF)."""
    values, n_flags = _ordered(read_table(path, 13, header_word="setpoint"), on_disorder)
    return PidLog(time=values[:, 0], setpoint=values[:, 1:5], velocity=values[:, 5:13:2],
                  velocity_quality=values[:, 6:13:2], n_invalid_flags=n_flags)


@dataclass(frozen=True)
class SonarSetup:
    """The MSIS set-up of ``_SETUP.log``: one line ``range bin_size angle_step``.

    Attributes:
        range_m: maximum range, m (50).
        bin_size_m: range bin size, m (0.1).
        angle_step_rad: head step between pings, rad (0.0314159 = 1.8 deg).
    """

    range_m: float
    bin_size_m: float
    angle_step_rad: float

    @property
    def n_bins(self) -> int:
        """Range bins per ping (500)."""
        return int(round(self.range_m / self.bin_size_m))

    @property
    def pings_per_turn(self) -> int:
        """Pings in a 360-degree turn of the head (200)."""
        return int(round(2.0 * np.pi / self.angle_step_rad))


def load_setup(path: str | os.PathLike) -> SonarSetup:
    """Read ``_040825_1735_SETUP.log`` (one line, no final newline)."""
    table = read_table(path, 3)
    if table.values.shape[0] != 1:
        raise MarinaFormatError(f"{table.path}: expected one set-up row, found {table.values.shape[0]}")
    r, b, s = (float(v) for v in table.values[0])
    if not (np.isfinite([r, b, s]).all() and r > 0 and b > 0 and s > 0):
        raise MarinaFormatError(f"{table.path}:{int(table.lines[0])}: set-up values must be positive")
    return SonarSetup(r, b, s)


@dataclass(frozen=True)
class PingTimes:
    """The ping time table ``_IS_timestamps.log``: one row per sonar ping, in ping order.

    Row ``i`` is ping ``i`` (0-based) of the raw sonar log; the scan-to-ping mapping of
    :mod:`linegraph.datasets.marina_sonar` indexes these rows, so the row order is kept.

    Attributes:
        time: (n,) logTime of the ping, s.
        sensor_time_ms: (n,) the sonar's own clock, ms (float64; integers in the file).
    """

    time: np.ndarray
    sensor_time_ms: np.ndarray

    def __len__(self) -> int:
        return int(self.time.shape[0])


def load_ping_times(path: str | os.PathLike, *, on_disorder: str = "raise") -> PingTimes:
    """Read ``_040825_1735_IS_timestamps.log`` (no header; ``logTime sensorTime`` rows).

    ``on_disorder`` defaults to ``"raise"``: sorting or dropping pings would shift every
    later ping's row number and so break the scan-to-ping mapping.
    """
    table = read_table(path, 2)
    idx = order_rows(table.values[:, 0], table.lines, table.path, on_disorder)
    values = table.values[idx]
    return PingTimes(time=values[:, 0], sensor_time_ms=values[:, 1])


def read_header(path: str | os.PathLike) -> tuple[str, ...]:
    """The ``%`` header lines of a log (without the ``%``), e.g. to tell the variants apart."""
    return header_lines(read_text(path))
