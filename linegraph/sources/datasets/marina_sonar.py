"""The marina's sonar: the raw MSIS log, the key-frame point clouds, and ping times.

Conventions (from ``st_pere_pescador_keyframe_pcd/SOURCE.txt``, re-checked on the data):

* The Miniking head steps 1.8 deg (2*pi/200) per ping and its logged angle goes DOWN by
  one step per ping. ``theta`` is the logged transducer angle, rad, in [0, 2*pi), in the
  sonar head's own polar frame; where theta = 0 points on the vehicle and the sign of theta
  against the vehicle's yaw are NOT known (they are found from the data elsewhere).
* Range bin ``b`` (1..500) is at ``r = 0.1*b`` m.
* A scan is the 200 pings after one ping with angle exactly 0, up to and including the
  next angle-0 ping. Scan ``N`` (1-based) is ping rows ``147+200*(N-1) .. 146+200*N`` of
  the ping table (rows 0-based, in file order).
* A key-frame point sits on beam ``k`` (``theta = 2*pi*k/200``, k = 0..199) and bin ``b``.
  It comes from ping ``j = 200 - k`` of its scan (``j = 200`` for ``k = 0``), which is
  ping row ``146 + 200*(N-1) + j``.
* Key-frame points have NO motion correction, mounting transform or world frame.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from linegraph.sources.datasets._text import (MarinaFormatError, check_range, iter_table_chunks, read_text,
                                      rows_to_float)
from linegraph.limits import LIMITS
from linegraph.sources.datasets.marina_nav import PingTimes
from linegraph.geometry import wrap_angle
from linegraph.errors import one_line

#: Pings per 360-degree head turn, and range bin size (m).
PINGS_PER_SCAN = 200
BIN_SIZE_M = 0.1
N_BINS = 500
#: Ping row (0-based, in the ping table) of the first ping of scan 1.
FIRST_SCAN_PING = 147
#: Default tolerance of :func:`cloud_to_grid`, as a fraction of a beam step or bin.
GRID_TOLERANCE = 0.01


@dataclass(frozen=True)
class RawSonarLog:
    """The raw MSIS log ``_IS.log``: one row per ping, in ping order.

    Row layout: ``logTime sensorTime transducerAngle bin_1 .. bin_500``.

    Attributes:
        time: (n,) logTime, s.
        sensor_time_ms: (n,) the sonar's clock, ms.
        angle: (n,) transducer angle as logged, rad (the head's own frame).
        bins: (n, n_bins) echo intensities as logged, float32; bin ``b`` (1-based) is
            column ``b - 1`` at range ``b * bin_size``.
        source: the file read (for messages).
    """

    time: np.ndarray
    sensor_time_ms: np.ndarray
    angle: np.ndarray
    bins: np.ndarray
    source: str = ""

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def ping_times(self) -> PingTimes:
        """The ``IS_timestamps`` table this log gives (its first two columns)."""
        return PingTimes(time=self.time.copy(), sensor_time_ms=self.sensor_time_ms.copy(), source=self.source)


def load_raw_sonar(path: str | os.PathLike, *, n_bins: int = N_BINS) -> RawSonarLog:
    """Read a raw ``_IS.log`` (``%`` headers, tabs/spaces, CRLF, ``.gz`` allowed).

    Row order is kept as is: it is the ping order that defines scans. Non-increasing
    times are refused with :class:`MarinaFormatError` (file and line), since no repair
    keeps the ping numbering right; so are a pause longer than ``LIMITS.max_gap``, an angle
    outside ``[0, 2 pi]`` and an intensity outside ``[0, LIMITS.max_echo]``. Read in chunks,
    so a 50-100 MB log needs about n*n_bins*4 bytes for the intensities plus a few MB.
    """
    times, sensor, angle, bins = [], [], [], []
    last_time, last_line = 0.0, 0
    for values, lines in iter_table_chunks(path, 3 + n_bins):
        t = values[:, 0]
        bad = ~np.isfinite(values).all(axis=1)  # no flag in this log: every value is a measurement
        if bad.any():
            raise MarinaFormatError(f"{path}:{int(lines[np.argmax(bad)])}: a time, angle or intensity is not a "
                                    "finite number")
        # the log's first row has no row before it: give it a valid step (1 s)
        step = np.diff(np.concatenate(([t[0] - 1.0 if last_line == 0 else last_time], t)))
        bad = (step <= 0) | (step > LIMITS.max_gap)
        if bad.any():
            i = int(np.argmax(bad))
            what = "does not increase" if step[i] <= 0 else f"jumps {float(step[i]):.6g} s (DataLimits.max_gap)"
            raise MarinaFormatError(f"{path}:{int(lines[i])}: ping time {what} "
                                    f"(after line {last_line if i == 0 else int(lines[i - 1])})")
        check_range(values[:, 2], lines, str(path), "transducer angle (rad)", 0.0, 2.0 * np.pi, "a head angle")
        check_range(values[:, 3:], lines, str(path), "echo intensity", 0.0, LIMITS.max_echo, "DataLimits.max_echo")
        last_time, last_line = float(t[-1]), int(lines[-1])
        times.append(t)
        sensor.append(values[:, 1])
        angle.append(values[:, 2])
        bins.append(values[:, 3:].astype(np.float32))
    if not times:
        raise MarinaFormatError(f"{path}: no data rows")
    return RawSonarLog(np.concatenate(times), np.concatenate(sensor), np.concatenate(angle),
                       np.concatenate(bins), str(path))


def scan_first_pings(angle: np.ndarray, *, pings_per_scan: int = PINGS_PER_SCAN) -> np.ndarray:
    """First ping row of every scan, found from the logged angles as the key frames were.

    A scan starts right after a ping whose angle is exactly 0 and runs to the next angle-0
    ping included. For the marina log this gives ``147, 347, ...``.

    Raises:
        MarinaFormatError: two angle-0 pings not ``pings_per_scan`` pings apart (a missed
            or extra ping would shift every later point's time).
    """
    zeros = np.flatnonzero(np.asarray(angle) == 0.0)
    gaps = np.diff(zeros)
    if np.any(gaps != pings_per_scan):
        i = int(np.argmax(gaps != pings_per_scan))
        raise MarinaFormatError(f"angle-0 pings at rows {zeros[i]} and {zeros[i + 1]} are "
                                f"{gaps[i]} pings apart, not {pings_per_scan}")
    return zeros[:-1] + 1


def rotation_sense(angle: np.ndarray) -> int:
    """+1 if the logged head angle increases from ping to ping, -1 if it decreases."""
    d = wrap_angle(np.diff(np.asarray(angle, dtype=np.float64)))
    s = np.sign(np.median(d))
    if s == 0:
        raise MarinaFormatError("angle: the head does not turn (median step between pings is 0)")
    return int(s)


# --------------------------------------------------------------------------- point clouds


@dataclass(frozen=True)
class PointCloud:
    """An ASCII PCD v0.7 point cloud.

    Attributes:
        values: (n, n_fields) float64, exactly the decimal values of the file.
        fields: the field names (``("x", "y", "z")`` here), metres for x, y, z.
        viewpoint: the VIEWPOINT header as 7 floats.
    """

    values: np.ndarray
    fields: tuple[str, ...]
    viewpoint: tuple[float, ...]

    def field(self, name: str) -> np.ndarray:
        """One field's column, e.g. ``cloud.field("x")``."""
        try:
            return self.values[:, self.fields.index(name)]
        except ValueError:
            raise MarinaFormatError(f"no field {name!r} in this cloud (fields {' '.join(self.fields)})") from None


_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
#: The fields of the key-frame clouds, in order.
XYZ_FIELDS = ("x", "y", "z")


def _pcd_header(lines: list[str], path) -> tuple[dict[str, tuple[int, list[str]]], int]:
    """``{KEY: (line number, values)}`` of a PCD header and the index of the first data line.

    Raises:
        MarinaFormatError: an unknown or repeated key, or no DATA line (file and line named).
    """
    header: dict[str, tuple[int, list[str]]] = {}
    for i, line in enumerate(lines):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        key = parts[0].upper()
        if key not in _PCD_KEYS:
            raise MarinaFormatError(f"{path}:{i + 1}: unexpected PCD header line {one_line(line, 200)!r}")
        if key in header:
            raise MarinaFormatError(f"{path}:{i + 1}: PCD header repeats {key} (first at line {header[key][0]})")
        header[key] = (i + 1, parts[1:])
        if key == "DATA":
            return header, i + 1
    raise MarinaFormatError(f"{path}: no DATA line in the PCD header")


def _pcd_int(header: dict, key: str, path, default: str | None = None) -> int:
    """A non-negative integer header value (file and line named if it is not one)."""
    number, values = header.get(key, (0, [default] if default is not None else []))
    try:
        (text,) = values
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise MarinaFormatError(f"{path}:{number}: PCD {key} needs one non-negative integer, not "
                                f"{' '.join(values)!r}" if number else f"{path}: PCD header has no {key}")
    return value


def load_pcd(path: str | os.PathLike, *, fields: tuple[str, ...] | None = XYZ_FIELDS) -> PointCloud:
    """Read an ASCII PCD file (``.gz`` allowed). Binary PCD is refused.

    ``fields``: the FIELDS the cloud must have, in order (default ``x y z``, the key frames'
    layout); ``None`` accepts any. SIZE, TYPE and COUNT must give one entry per field (COUNT
    1), WIDTH x HEIGHT must equal POINTS, and the number of data rows must equal POINTS (a
    short file is refused rather than guessed at); every row must have one value per field.

    Raises:
        MarinaFormatError: any of the above, naming the file and the header or data line.
    """
    text = read_text(path)
    lines = text.split("\n")
    header, body_start = _pcd_header(lines, path)
    if header["DATA"][1] != ["ascii"]:
        raise MarinaFormatError(f"{path}:{header['DATA'][0]}: PCD DATA {' '.join(header['DATA'][1])} is not "
                                "supported, only ascii")
    fields_line, names = header.get("FIELDS", (0, []))
    if not names:
        raise MarinaFormatError(f"{path}: PCD header has no FIELDS")
    if fields is not None and tuple(names) != tuple(fields):
        raise MarinaFormatError(f"{path}:{fields_line}: PCD FIELDS {' '.join(names)!r}, expected {' '.join(fields)!r}")
    for key in ("SIZE", "TYPE", "COUNT"):
        number, values = header.get(key, (0, None))
        if values is not None and len(values) != len(names):
            raise MarinaFormatError(f"{path}:{number}: PCD {key} has {len(values)} entries for {len(names)} fields")
    if any(c != "1" for c in header.get("COUNT", (0, ["1"]))[1]):
        raise MarinaFormatError(f"{path}:{header['COUNT'][0]}: PCD fields with COUNT > 1 are not supported")
    n_points = _pcd_int(header, "POINTS", path)
    if "WIDTH" in header and _pcd_int(header, "WIDTH", path) * _pcd_int(header, "HEIGHT", path, "1") != n_points:
        raise MarinaFormatError(f"{path}:{header['WIDTH'][0]}: PCD WIDTH x HEIGHT is not POINTS ({n_points})")
    vp_line, vp = header.get("VIEWPOINT", (0, "0 0 0 1 0 0 0".split()))
    try:
        viewpoint = tuple(float(v) for v in vp)
    except ValueError:
        viewpoint = ()
    if len(viewpoint) != 7:
        raise MarinaFormatError(f"{path}:{vp_line}: PCD VIEWPOINT needs 7 numbers")
    rows = [(i + 1, ln.split()) for i, ln in enumerate(lines[body_start:], start=body_start) if ln.strip()]
    if len(rows) != n_points:
        raise MarinaFormatError(f"{path}: POINTS says {n_points} but the file has {len(rows)} data rows")
    for number, parts in rows:
        if len(parts) != len(names):
            raise MarinaFormatError(f"{path}:{number}: expected {len(names)} values, found {len(parts)}")
    values = rows_to_float(rows, str(path)) if rows else np.zeros((0, len(names)))
    return PointCloud(values.reshape(n_points, len(names)), tuple(names), viewpoint)


def cloud_to_grid(x: np.ndarray, y: np.ndarray, *, pings_per_scan: int = PINGS_PER_SCAN,
                  bin_size: float = BIN_SIZE_M, n_bins: int = N_BINS,
                  tolerance: float = GRID_TOLERANCE, where: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Beam index ``k`` and range bin ``b`` of points that sit on the polar sonar grid.

    Args:
        x, y: point coordinates in the sonar head frame, m.
        tolerance: largest allowed distance from a grid node, as a fraction of the beam
            step (measured as an angle) and of the bin size.
        where: prefix for error messages (e.g. the file name).

    Returns:
        ``(k, b)``: uint8 beam index 0..pings_per_scan-1 with ``theta = 2*pi*k/pings``, and
        uint16 bin 1..n_bins with ``r = b*bin_size``.

    Raises:
        MarinaFormatError: a non-finite point, or one off the grid or out of range (with
            its index and residuals) -- such a cloud cannot be stored as grid indices.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise MarinaFormatError(f"{where}point {int(np.argmin(np.isfinite(x) & np.isfinite(y)))} is not finite")
    r = np.hypot(x, y)
    bf = r / bin_size
    b = np.rint(bf)
    step = 2.0 * np.pi / pings_per_scan
    kf = np.mod(np.arctan2(y, x), 2.0 * np.pi) / step
    k = np.rint(kf)
    r_res = np.abs(bf - b)
    k_res = np.abs(kf - k)
    bad = (r_res >= tolerance) | (k_res >= tolerance) | (b < 1) | (b > n_bins)
    if bad.any():
        i = int(np.argmax(bad))
        raise MarinaFormatError(
            f"{where}{int(bad.sum())} points off the {pings_per_scan}-beam x {bin_size:g} m grid; first is "
            f"point {i} ({float(x[i]):.6g}, {float(y[i]):.6g}): bin {float(bf[i]):.4f}, beam {float(kf[i]):.4f} "
            f"(tolerance {tolerance:g})")
    return (np.mod(k, pings_per_scan).astype(np.uint8 if pings_per_scan <= 256 else np.uint16),
            b.astype(np.uint16))


def format_pcd(x: np.ndarray, y: np.ndarray) -> str:
    """A planar cloud as PCD text in the exact layout of the key-frame files.

    Ten header lines, then ``"x y 0.0000 "`` rows with 4 decimals and a trailing space, LF
    endings. Formatting the bundled values with this gives back the original files byte
    for byte (``-0.0000`` included), which is how the tests check the bundle without the
    originals.
    """
    n = int(np.shape(x)[0])
    head = (f"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\n"
            f"HEIGHT 1\nVIEWPOINT 0.0 0.0 0.0 1.0 0.0 0.0 0.0\nPOINTS {n}\nDATA ascii\n")
    return head + "".join(f"{a:.4f} {b:.4f} 0.0000 \n" for a, b in zip(x.tolist(), y.tolist()))


@dataclass(frozen=True)
class KeyframeTimes:
    """``keyFrameTimeStamps.csv``: the time span of each scan.

    Attributes:
        number: (S,) scan numbers N, 1-based.
        begin: (S,) logTime of the angle-0 ping just before the scan (not in it), s.
        end: (S,) logTime of the scan's last ping (angle 0, in the scan), s.
            Both run 0.63-0.66 ms later than the matching rows of the ping table.
    """

    number: np.ndarray
    begin: np.ndarray
    end: np.ndarray


def load_keyframe_times(path: str | os.PathLike) -> KeyframeTimes:
    """Read ``keyFrameTimeStamps.csv`` (header line, then ``N,begin,end`` rows)."""
    lines = read_text(path).split("\n")
    rows = []
    header_seen = False
    for i, line in enumerate(lines, start=1):
        s = line.strip()
        if not s:
            continue
        parts = [p.strip() for p in s.split(",")]
        if not header_seen:
            header_seen = True
            if parts[0].lower() == "keyframe":
                continue
        if len(parts) != 3:
            raise MarinaFormatError(f"{path}:{i}: expected 3 comma-separated fields, found {len(parts)}")
        try:
            rows.append((int(parts[0]), float(parts[1]), float(parts[2])))
        except ValueError:
            raise MarinaFormatError(f"{path}:{i}: not numbers: {s!r}") from None
    if not rows:
        raise MarinaFormatError(f"{path}: no key frames")
    number = np.array([r[0] for r in rows], dtype=np.int64)
    begin = np.array([r[1] for r in rows])
    end = np.array([r[2] for r in rows])
    if np.any(np.diff(number) <= 0) or number[0] < 1:
        raise MarinaFormatError(f"{path}: key-frame numbers are not increasing from 1 or more")
    if not (np.isfinite(begin).all() and np.isfinite(end).all() and np.all(end > begin)):
        raise MarinaFormatError(f"{path}: key-frame times must be finite with end > begin")
    return KeyframeTimes(number, begin, end)


def format_keyframe_times(times: KeyframeTimes) -> str:
    """``keyFrameTimeStamps.csv`` text in the original layout (5 decimals, LF endings)."""
    rows = ["keyFrame,keyFrameBeginning,keyFrameEnd"]
    rows += [f"{int(n)},{b:.5f},{e:.5f}" for n, b, e in zip(times.number, times.begin.tolist(), times.end.tolist())]
    return "\n".join(rows) + "\n"


@dataclass(frozen=True)
class KeyframeScans:
    """All key-frame scans as flat arrays, one slice per scan.

    Points of scan ``i`` (0-based, scan number ``number[i]``) are
    ``offsets[i]:offsets[i + 1]``, in the point order of the original file.

    Attributes:
        number: (S,) scan numbers N, 1-based.
        offsets: (S+1,) int64.
        x, y: (P,) float64 point coordinates in the sonar head frame, m; bit-for-bit the
            decimal values of the pcd files (z is 0 for every point and not stored).
        beam: (P,) uint8 beam index k, ``theta = 2*pi*k/200``.
        bin: (P,) uint16 range bin b, ``r = 0.1*b`` m.
        times: the scans' time spans.
    """

    number: np.ndarray
    offsets: np.ndarray
    x: np.ndarray
    y: np.ndarray
    beam: np.ndarray
    bin: np.ndarray
    times: KeyframeTimes

    def __len__(self) -> int:
        return int(self.number.shape[0])

    def scan(self, i: int) -> slice:
        """The point slice of scan index ``i`` (0-based)."""
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    @property
    def theta(self) -> np.ndarray:
        """(P,) beam angle 2*pi*k/200, rad, in the sonar head frame."""
        return self.beam.astype(np.float64) * (2.0 * np.pi / PINGS_PER_SCAN)

    @property
    def range(self) -> np.ndarray:
        """(P,) range b*0.1, m."""
        return self.bin.astype(np.float64) * BIN_SIZE_M

    def point_scan_numbers(self) -> np.ndarray:
        """(P,) the scan number N of every point."""
        return np.repeat(self.number, np.diff(self.offsets))


def load_keyframe_scans(folder: str | os.PathLike, *, tolerance: float = GRID_TOLERANCE) -> KeyframeScans:
    """Read ``keyFrameTimeStamps.csv`` and every ``pclKeyFrame<N>.pcd`` it lists.

    Raises:
        MarinaFormatError: a missing file, a point off the grid, a non-zero z, or pcd files
            not listed in the csv.
    """
    folder = Path(folder)
    times = load_keyframe_times(folder / "keyFrameTimeStamps.csv")
    listed = {int(n) for n in times.number}
    on_disk = {int(m.group(1)) for p in folder.iterdir()
               if (m := re.fullmatch(r"pclKeyFrame(\d+)\.pcd(?:\.gz)?", p.name))}
    if on_disk - listed:
        raise MarinaFormatError(f"{folder}: pcd files not in keyFrameTimeStamps.csv: {sorted(on_disk - listed)[:5]}")
    xs, ys, ks, bs, offsets = [], [], [], [], [0]
    for n in times.number:
        path = folder / f"pclKeyFrame{n}.pcd"
        if not path.exists() and path.with_name(path.name + ".gz").exists():
            path = path.with_name(path.name + ".gz")
        cloud = load_pcd(path)
        x, y = cloud.field("x"), cloud.field("y")
        if np.any(cloud.field("z") != 0):
            raise MarinaFormatError(f"{path}: non-zero z; these scans are planar")
        k, b = cloud_to_grid(x, y, tolerance=tolerance, where=f"{path}: ")
        xs.append(x)
        ys.append(y)
        ks.append(k)
        bs.append(b)
        offsets.append(offsets[-1] + x.shape[0])
    return KeyframeScans(times.number, np.array(offsets, dtype=np.int64), np.concatenate(xs),
                         np.concatenate(ys), np.concatenate(ks), np.concatenate(bs), times)


# --------------------------------------------------------------------------- ping times


def beam_to_ping(beam: np.ndarray, *, pings_per_scan: int = PINGS_PER_SCAN) -> np.ndarray:
    """Ping number j (1..200) within its scan of a point on beam k: ``j = 200 - k``, 200 for k = 0.

    Because the head angle goes down one step per ping from the angle-0 ping before the
    scan, ping j has ``theta = -j*2*pi/200 (mod 2*pi)``.
    """
    k = np.asarray(beam, dtype=np.int64)
    if np.any((k < 0) | (k >= pings_per_scan)):
        bad = k[(k < 0) | (k >= pings_per_scan)]
        raise MarinaFormatError(f"beam: index {int(bad[0])} outside 0..{pings_per_scan - 1} ({bad.size} such)")
    return np.where(k == 0, pings_per_scan, pings_per_scan - k)


def scan_ping_rows(scan_number, beam, *, first_ping: int = FIRST_SCAN_PING,
                   pings_per_scan: int = PINGS_PER_SCAN) -> np.ndarray:
    """Ping-table row (0-based) of points on ``beam`` in scan ``scan_number`` (1-based).

    ``row = first_ping - 1 + pings_per_scan*(N - 1) + j`` with ``j`` from :func:`beam_to_ping`.
    ``first_ping`` is 147 for the marina (:func:`scan_first_pings` finds it from a raw log).
    """
    n = np.asarray(scan_number, dtype=np.int64)
    if np.any(n < 1):
        raise MarinaFormatError(f"scan_number: scan numbers start at 1, not {int(n[n < 1].reshape(-1)[0])}")
    return first_ping - 1 + pings_per_scan * (n - 1) + beam_to_ping(beam, pings_per_scan=pings_per_scan)


def point_ping_rows(scans: KeyframeScans, *, first_ping: int = FIRST_SCAN_PING) -> np.ndarray:
    """(P,) ping-table row of every key-frame point."""
    return scan_ping_rows(scans.point_scan_numbers(), scans.beam, first_ping=first_ping)


def point_times(scans: KeyframeScans, pings: PingTimes, *, first_ping: int = FIRST_SCAN_PING) -> np.ndarray:
    """(P,) logTime (s) of the ping that produced every key-frame point.

    Raises:
        DataError: the ping table is too short for the scans (wrong or truncated table?).
    """
    rows = point_ping_rows(scans, first_ping=first_ping)
    if rows.size and rows.max() >= len(pings):
        last = int(scans.point_scan_numbers()[int(np.argmax(rows >= len(pings)))])
        raise MarinaFormatError(f"{pings.source or 'ping table'}: scan {last} on needs ping rows up to "
                                f"{int(rows.max())} but the table has {len(pings)} rows (truncated?)")
    return pings.time[rows]


def scan_ping_span(scan_number, *, first_ping: int = FIRST_SCAN_PING,
                   pings_per_scan: int = PINGS_PER_SCAN) -> tuple[np.ndarray, np.ndarray]:
    """First and last ping rows (inclusive) of scan(s) N."""
    n = np.asarray(scan_number, dtype=np.int64)
    first = first_ping + pings_per_scan * (n - 1)
    return first, first + pings_per_scan - 1
