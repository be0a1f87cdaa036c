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

Limits: every value a loader returns lies within :data:`linegraph.limits.LIMITS`
(speeds, rates, angle ranges, the longest pause between rows) or is NaN; a finite value
outside them, or an infinite one, is refused with :class:`MarinaFormatError` naming the file
and line (a corrupt value would otherwise move the result unnoticed). Where the format has a
validity flag, only the values it marks valid are held to the limits (a DVL velocity whose
status is 0 is never used, so its value does not matter).

Row order: the loaders take ``on_disorder`` (see :func:`linegraph.sources.datasets._text.order_rows`):
``"sort"`` (default for these logs) sorts by time and drops duplicate times with a
:class:`~linegraph.sources.datasets.MarinaFormatWarning`; ``"raise"`` refuses with :class:`MarinaFormatError` at the
offending line; ``"keep"`` keeps file order. The shipped logs are strictly increasing.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from linegraph.sources.datasets._text import (MarinaFormatError, Table, check_gaps, check_range, header_lines, order_rows,
                                      read_table, read_text)
from linegraph.sources.datasets.geo import latlon_to_local
from linegraph.limits import LIMITS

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


def _ordered(table: Table, on_disorder: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Rows in time order with invalid flags as NaN (never in the time column), their line
    numbers, and the number of flags; no pause between rows longer than ``LIMITS.max_gap``."""
    idx = order_rows(table.values[:, 0], table.lines, table.path, on_disorder)
    values, lines = table.values[idx], table.lines[idx]
    check_gaps(values[:, 0], lines, table.path, LIMITS.max_gap)
    data, n_flags = _flags_to_nan(values[:, 1:])
    return np.column_stack([values[:, 0], data]), lines, n_flags


def _limit(name: str) -> tuple[float, float, str]:
    """``(lo, hi, tag)`` of a limit of :data:`LIMITS` for :func:`check_range`: a range as
    stated, a maximum magnitude as ``[-max, max]``."""
    value = getattr(LIMITS, name)
    lo, hi = value if isinstance(value, tuple) else (-value, value)
    return lo, hi, f"DataLimits.{name}"


def _check_codes(values: np.ndarray, lines: np.ndarray, path: str, what: str, allowed) -> None:
    """Refuse a status code not in ``allowed`` (NaN, the invalid flag, passes: it is no code)."""
    bad = ~(np.isnan(values) | np.isin(values, allowed))
    if bad.any():
        i = int(np.argmax(bad))
        raise MarinaFormatError(f"{path}:{int(lines[i])}: {what} {float(values[i]):g} is not one of "
                                f"{', '.join(f'{a:g}' for a in allowed)}")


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
        source: the file read (for messages).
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
    source: str = ""


def load_dvl(path: str | os.PathLike, *, on_disorder: str = "sort") -> DvlLog:
    """Read ``_040825_1735_DVL.log`` (either header variant).

    Checked (file and line named): the velocity statuses are 0 or 1 (the only codes of this
    log), a velocity marked valid has no component beyond ``LIMITS.max_speed`` (NaN in it
    makes the sample invalid, as the 32767 flag does), the heading lies in ``[0, 360]`` deg
    and pitch and roll in ``[-180, 180]`` deg.
    """
    table = read_table(path, len(DVL_COLUMNS), header_word="bottomVel")
    values, lines, n_flags = _ordered(table, on_disorder)

    def velocity(first: int, status_col: int, what: str) -> tuple[np.ndarray, np.ndarray]:
        _check_codes(values[:, status_col], lines, table.path, f"{what} status", (0.0, 1.0))
        v = values[:, first:first + 3] / 100.0  # cm/s -> m/s
        marked = values[:, status_col] == 1
        check_range(np.where(marked[:, None], v, np.nan), lines, table.path, f"{what} velocity (m/s)",
                    *_limit("max_speed"))
        valid = marked & np.isfinite(v).all(axis=1)
        v = np.where(valid[:, None], v, np.nan)
        return v, valid

    water, water_ok = velocity(7, 10, "water-track")
    bottom, bottom_ok = velocity(11, 14, "bottom-track")
    check_range(values[:, 22], lines, table.path, "DVL heading (deg)", *_limit("compass_deg"))
    check_range(values[:, 23:25], lines, table.path, "DVL pitch/roll (deg)", *_limit("attitude_deg"))
    return DvlLog(
        time=values[:, 0], water_velocity=water, water_valid=water_ok,
        bottom_velocity=bottom, bottom_valid=bottom_ok, range_bottom=values[:, 15:18],
        heading=np.deg2rad(values[:, 22]), pitch=np.deg2rad(values[:, 23]),
        roll=np.deg2rad(values[:, 24]), temperature=values[:, 25], raw=values,
        n_invalid_flags=n_flags, source=table.path,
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
        source: the file read (for messages).
    """

    time: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    n_invalid_flags: int
    source: str = ""


def load_mti(path: str | os.PathLike, *, on_disorder: str = "sort") -> MtiLog:
    """Read ``_040825_1735_MTi.log`` (or the raw variant's ``_MTI.log``).

    Checked (file and line named): roll, pitch, yaw in ``[-180, 180]`` deg, gyro within
    ``LIMITS.max_rate``, acceleration within ``LIMITS.max_accel``. A NaN (or flagged) yaw or
    gyro is kept NaN here; the navigation drops such samples.
    """
    table = read_table(path, 10, header_word="accelerationZ")
    values, lines, n_flags = _ordered(table, on_disorder)
    check_range(values[:, 1:4], lines, table.path, "MTi roll/pitch/yaw (deg)", *_limit("attitude_deg"))
    check_range(values[:, 4:7], lines, table.path, "MTi gyro (rad/s)", *_limit("max_rate"))
    check_range(values[:, 7:10], lines, table.path, "MTi acceleration (m/s^2)", *_limit("max_accel"))
    rpy = np.deg2rad(values[:, 1:4])
    return MtiLog(time=values[:, 0], roll=rpy[:, 0], pitch=rpy[:, 1], yaw=rpy[:, 2],
                  gyro=values[:, 4:7], accel=values[:, 7:10], n_invalid_flags=n_flags, source=table.path)


@dataclass(frozen=True)
class DgpsLog:
    """DGPS fixes, 1 Hz; ground truth (the vehicle stayed at the surface).

    Attributes:
        time: (n,) logTime, s.
        lat_deg, lon_deg: (n,) WGS84 latitude north and longitude east, decimal degrees
            (converted from NMEA ddmm.mmmm / dddmm.mmmm). See
            :func:`linegraph.sources.datasets.geo.latlon_to_local` for metres.
        status: (n,) fix status as logged (1 throughout this log).
        altitude: (n,) m. geoid_altitude: (n,) m.
        true_course_deg, magnetic_course_deg: (n,) course over ground, deg clockwise from
            north, as logged (noisy at these speeds).
        speed_knots: (n,) speed over ground, knots, as logged. speed: (n,) the same in m/s.
        n_invalid_flags: how many 32767 flags the file held (became NaN).
        source: the file read (for messages).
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
    source: str = ""

    @property
    def valid(self) -> np.ndarray:
        """(n,) bool: a usable fix, see :func:`valid_fixes`."""
        return valid_fixes(self.lat_deg, self.lon_deg, self.status)


#: NMEA GGA fix-quality codes: 0 no fix, 1 GPS, 2 DGPS, 3 PPS, 4-5 RTK, 6 estimated, 7 manual, 8 simulated.
DGPS_STATUS_CODES = tuple(float(c) for c in range(9))


def valid_fixes(lat_deg: np.ndarray, lon_deg: np.ndarray, status: np.ndarray) -> np.ndarray:
    """A fix is usable when latitude and longitude are numbers and its status says there is a
    fix: status is the format's validity flag (NMEA fix quality, 0 = no fix; a flagged or NaN
    status is no fix either). The marina log has status 1 throughout."""
    return np.isfinite(lat_deg) & np.isfinite(lon_deg) & (np.nan_to_num(status, nan=0.0) >= 1)


def nmea_minutes(value: np.ndarray) -> np.ndarray:
    """The minutes part ``mm.mmmm`` of NMEA ``(d)ddmm.mmmm`` values; NaN where not finite."""
    value = np.asarray(value, dtype=np.float64)
    a = np.abs(np.where(np.isfinite(value), value, 0.0))
    return np.where(np.isfinite(value), a - 100.0 * np.floor(a / 100.0), np.nan)


def nmea_to_degrees(value: np.ndarray) -> np.ndarray:
    """NMEA ``(d)ddmm.mmmm`` to decimal degrees; NaN stays NaN (and +-inf stays +-inf, for the
    range checks to refuse).

    Raises:
        MarinaFormatError: a minutes part of 60 or more (not NMEA).
    """
    value = np.asarray(value, dtype=np.float64)
    minutes = nmea_minutes(value)
    if np.any(minutes >= 60.0):
        raise MarinaFormatError(f"value {float(value.reshape(-1)[np.argmax(minutes.reshape(-1) >= 60.0)]):g}: minutes "
                                "of 60 or more, not NMEA ddmm.mmmm")
    degrees = np.floor(np.abs(value) / 100.0)
    with np.errstate(invalid="ignore"):  # inf - inf where the value is infinite: replaced below
        out = np.sign(value) * (degrees + minutes / 60.0)
    return np.where(np.isfinite(value), out, value)


def load_dgps(path: str | os.PathLike, *, on_disorder: str = "sort") -> DgpsLog:
    """Read ``_040825_1735_DGPS.log`` (either header variant; Latin-1 degree signs).

    Checked (file and line named): latitude and longitude in range, status an NMEA fix
    quality (0-8), courses in ``[0, 360]`` deg, speed up to ``LIMITS.max_speed``, and no jump
    between consecutive valid fixes (:func:`valid_fixes`) faster than ``LIMITS.max_speed``.
    """
    table = read_table(path, 10, header_word="latitude")
    values, lines, n_flags = _ordered(table, on_disorder)
    coords = []
    for col, what in ((1, "latitude"), (2, "longitude")):
        bad = nmea_minutes(values[:, col]) >= 60.0  # (NaN compares False)
        if bad.any():
            i = int(np.argmax(bad))
            raise MarinaFormatError(f"{table.path}:{int(lines[i])}: {what} {float(values[i, col]):g}: "
                                    "minutes of 60 or more, not NMEA ddmm.mmmm")
        coords.append(nmea_to_degrees(values[:, col]))
    check_range(coords[0], lines, table.path, "latitude (deg)", *_limit("latitude_deg"))
    check_range(coords[1], lines, table.path, "longitude (deg)", *_limit("longitude_deg"))
    _check_codes(values[:, 3], lines, table.path, "fix status", DGPS_STATUS_CODES)
    check_range(values[:, 6:8], lines, table.path, "course (deg)", *_limit("compass_deg"))
    check_range(values[:, 8] * (1852.0 / 3600.0), lines, table.path, "speed over ground (m/s)", 0.0,
                LIMITS.max_speed, "DataLimits.max_speed")
    _check_fix_jumps(values[:, 0], coords[0], coords[1], values[:, 3], lines, table.path)
    return DgpsLog(
        time=values[:, 0], lat_deg=coords[0], lon_deg=coords[1], status=values[:, 3],
        altitude=values[:, 4], geoid_altitude=values[:, 5], true_course_deg=values[:, 6],
        magnetic_course_deg=values[:, 7], speed_knots=values[:, 8],
        speed=values[:, 8] * (1852.0 / 3600.0), n_invalid_flags=n_flags, source=table.path,
    )


def _check_fix_jumps(t: np.ndarray, lat: np.ndarray, lon: np.ndarray, status: np.ndarray, lines: np.ndarray,
                     path: str) -> None:
    """Refuse two consecutive valid fixes further apart than ``LIMITS.max_speed`` allows."""
    ok = np.flatnonzero(valid_fixes(lat, lon, status))
    if ok.size < 2:
        return
    east, north = latlon_to_local(lat[ok], lon[ok])
    speed = np.hypot(np.diff(east), np.diff(north)) / np.diff(t[ok])
    bad = np.flatnonzero(speed > LIMITS.max_speed)
    if bad.size:
        i = int(bad[0])
        raise MarinaFormatError(f"{path}:{int(lines[ok[i + 1]])}: fix jumps {float(speed[i]):.3g} m/s from the fix "
                                f"at line {int(lines[ok[i]])}, faster than {LIMITS.max_speed:g} m/s "
                                "(DataLimits.max_speed)")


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
        source: the file read (for messages).
    """

    time: np.ndarray
    setpoint: np.ndarray
    velocity: np.ndarray
    velocity_quality: np.ndarray
    n_invalid_flags: int
    source: str = ""


def load_pid(path: str | os.PathLike, *, on_disorder: str = "sort") -> PidLog:
    """Read ``_040825_1735_PID.log`` (a blank line after every row, CRLF).

    Checked (file and line named): set-points and qualities in their ranges, velocities u, v,
    w within ``LIMITS.max_speed`` and r within ``LIMITS.max_rate``.
    """
    table = read_table(path, 13, header_word="setpoint")
    values, lines, n_flags = _ordered(table, on_disorder)
    check_range(values[:, 1:5], lines, table.path, "set-point", -1.0, 1.0, "a normalised set-point")
    check_range(values[:, 5:11:2], lines, table.path, "velocity estimate (m/s)", *_limit("max_speed"))
    check_range(values[:, 11], lines, table.path, "yaw-rate estimate (rad/s)", *_limit("max_rate"))
    check_range(values[:, 6:13:2], lines, table.path, "velocity quality", 0.0, 1.0, "a quality")
    return PidLog(time=values[:, 0], setpoint=values[:, 1:5], velocity=values[:, 5:13:2],
                  velocity_quality=values[:, 6:13:2], n_invalid_flags=n_flags, source=table.path)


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
    """Read ``_040825_1735_SETUP.log`` (one line, no final newline).

    Checked: positive values, a range up to ``LIMITS.max_sonar_range``, at most
    ``LIMITS.max_range_bins`` bins and ``LIMITS.max_pings_per_turn`` pings a turn.
    """
    table = read_table(path, 3)
    if table.values.shape[0] != 1:
        raise MarinaFormatError(f"{table.path}: expected one set-up row, found {table.values.shape[0]}")
    r, b, s = (float(v) for v in table.values[0])
    where = f"{table.path}:{int(table.lines[0])}"
    if not (np.isfinite([r, b, s]).all() and r > 0 and b > 0 and s > 0):
        raise MarinaFormatError(f"{where}: set-up values must be positive")
    if r > LIMITS.max_sonar_range:
        raise MarinaFormatError(f"{where}: range {r:g} m above {LIMITS.max_sonar_range:g} m "
                                "(DataLimits.max_sonar_range)")
    if not 1 <= r / b <= LIMITS.max_range_bins:
        raise MarinaFormatError(f"{where}: {r:g} m in bins of {b:g} m is {r / b:.3g} bins, not 1 to "
                                f"{LIMITS.max_range_bins} (DataLimits.max_range_bins)")
    if not 2 <= 2.0 * np.pi / s <= LIMITS.max_pings_per_turn:
        raise MarinaFormatError(f"{where}: angle step {s:g} rad is {2.0 * np.pi / s:.3g} pings a turn, not 2 to "
                                f"{LIMITS.max_pings_per_turn} (DataLimits.max_pings_per_turn)")
    return SonarSetup(r, b, s)


@dataclass(frozen=True)
class PingTimes:
    """The ping time table ``_IS_timestamps.log``: one row per sonar ping, in ping order.

    Row ``i`` is ping ``i`` (0-based) of the raw sonar log; the scan-to-ping mapping of
    :mod:`linegraph.sources.datasets.marina_sonar` indexes these rows, so the row order is kept.

    Attributes:
        time: (n,) logTime of the ping, s.
        sensor_time_ms: (n,) the sonar's own clock, ms (float64; integers in the file).
        source: the file read (for messages).
    """

    time: np.ndarray
    sensor_time_ms: np.ndarray
    source: str = ""

    def __len__(self) -> int:
        return int(self.time.shape[0])


def load_ping_times(path: str | os.PathLike, *, on_disorder: str = "raise") -> PingTimes:
    """Read ``_040825_1735_IS_timestamps.log`` (no header; ``logTime sensorTime`` rows).

    ``on_disorder`` defaults to ``"raise"``: sorting or dropping pings would shift every
    later ping's row number and so break the scan-to-ping mapping. No pause between pings
    may exceed ``LIMITS.max_gap``.
    """
    table = read_table(path, 2)
    idx = order_rows(table.values[:, 0], table.lines, table.path, on_disorder)
    values = table.values[idx]
    check_gaps(values[:, 0], table.lines[idx], table.path, LIMITS.max_gap)
    return PingTimes(time=values[:, 0], sensor_time_ms=values[:, 1], source=table.path)


def read_header(path: str | os.PathLike) -> tuple[str, ...]:
    """The ``%`` header lines of a log (without the ``%``), e.g. to tell the variants apart."""
    return header_lines(read_text(path))
