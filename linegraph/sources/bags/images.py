"""Polar sonar images out of messages: ``ProjectedSonarImage``, ``sensor_msgs/Image`` and
``CompressedImage`` as the three arrays of ``docs/OWN_DATA.md`` (intensity ``(bins, beams)``,
one row per range bin; bin ranges, m; beam bearings, rad, REP-103).

``ProjectedSonarImage`` (``marine_acoustic_msgs`` 2.x, or ``acoustic_msgs``) carries its own
geometry: ``ranges`` (bin centres, m) and one unit vector per beam in ``beam_directions``. Two
frames are in use for those vectors: the message's current text has x forward and z down
(beams on the x-y plane, azimuth ``atan2(y, x)``), while the UW-APL drivers and
sonar_image_proc write and read z forward (beams on the y-z plane, vector
``(0, -sin az, cos az)``, azimuth ``atan2(-y, z)``). In both the azimuth is positive to
starboard; linegraph's bearing is counter-clockwise (to port), so ``bearing = -azimuth``.
``frame = "auto"`` tells the two apart by the component the beams leave out (z in the first,
x in the second), decided on a topic's first message. The elevation of a beam (its component
out of that plane) is ignored: linegraph maps in 2-D.

``sensor_msgs/Image`` / ``CompressedImage`` carry no geometry, so the vehicle config gives it
(:class:`SonarImageGeometry`, ``[sonar.image]``). Nothing here imports rosbags: the same code
reads a live node's messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.limits import MAX_RANGE, Range, check_choice, check_fields, non_negative, positive

#: ``SonarImageData.dtype`` -> numpy type (DTYPE_UINT8 = 0 .. DTYPE_FLOAT64 = 9)
SONAR_DTYPES = {0: "u1", 1: "i1", 2: "u2", 3: "i2", 4: "u4", 5: "i4", 6: "u8", 7: "i8", 8: "f4", 9: "f8"}
#: the names the writers take for them
DTYPE_NAMES = {"uint8": 0, "int8": 1, "uint16": 2, "int16": 3, "uint32": 4, "int32": 5, "uint64": 6,
               "int64": 7, "float32": 8, "float64": 9}
#: single-channel ``sensor_msgs/Image`` encodings linegraph reads, -> numpy type
IMAGE_ENCODINGS = {"mono8": "u1", "8UC1": "u1", "mono16": "u2", "16UC1": "u2", "32FC1": "f4"}
#: how the samples of an image are laid out: one row per range bin (the message's definition,
#: sonar_image_proc) or one row per beam
LAYOUTS = ("bins_rows", "beams_rows")
#: which frame ``beam_directions`` are in (module docstring)
FRAMES = ("auto", "x_forward", "z_forward")


@dataclass(frozen=True)
class SonarImageGeometry:
    """``[sonar.image]``: how a polar sonar image's samples map to ranges and bearings.

    ``ProjectedSonarImage`` needs none of it but ``layout``, ``azimuth_sign`` and ``frame``
    (a driver that differs from the message); ``sensor_msgs/Image`` / ``CompressedImage`` need
    the field of view (or ``bearings_deg``) and ``range_max``.
    """

    #: Image: the angle from the first column's beam to the last's, deg. None: not stated (no
    #: default fits another sonar: 90 to 130 deg for common FLS)
    fov_deg: Optional[float] = None
    #: Image: the bearing of every column, deg, REP-103 (counter-clockwise, to port); overrides
    #: fov_deg, for a sonar whose beams are not equally spaced in angle
    bearings_deg: Optional[tuple[float, ...]] = None
    #: Image: the near edge of the first row, m; 0: the image starts at the transducer (the
    #: common polar image); rows are equally spaced and their centres are the bin ranges
    range_min: float = 0.0
    #: Image: the far edge of the last row, m (the sonar's range setting). None: not stated
    range_max: Optional[float] = None
    #: "bins_rows": one row per range bin, one column per beam (the message's layout);
    #: "beams_rows": transposed, for a driver that writes one row per beam
    layout: str = "bins_rows"
    #: +1: azimuths (and Image columns) run positive to starboard, as the message defines
    #: (an Image's first column is at port); -1: a driver that has them positive to port
    azimuth_sign: int = 1
    #: frame of beam_directions: "x_forward" (x forward, z down: the message's text),
    #: "z_forward" (the UW-APL drivers), "auto": told apart from the first message
    frame: str = "auto"

    def __post_init__(self) -> None:
        check_choice("sonar.image", "layout", self.layout, LAYOUTS)
        check_choice("sonar.image", "frame", self.frame, FRAMES)
        check_choice("sonar.image", "azimuth_sign", self.azimuth_sign, (1, -1))
        check_fields(self, "sonar.image", {
            "fov_deg": Range(0.0, 360.0, "deg", "at most one turn between the first beam and the last", lo_open=True),
            "bearings_deg": Range(-360.0, 360.0, "deg", "one turn either way"),
            "range_min": non_negative(MAX_RANGE, "m", "within the sonar's range: linegraph.limits.MAX_RANGE"),
            "range_max": positive(MAX_RANGE, "m", "within the sonar's range: linegraph.limits.MAX_RANGE"),
        })
        if self.range_max is not None and self.range_max <= self.range_min:
            raise ConfigError(f"sonar.image.range_max = {self.range_max:g} m must be above "
                              f"sonar.image.range_min = {self.range_min:g} m")
        if self.bearings_deg is not None:
            b = np.asarray(self.bearings_deg, dtype=float)
            d = np.diff(b)
            if b.size < 2 or not (np.all(d > 0) or np.all(d < 0)):
                raise ConfigError(f"sonar.image.bearings_deg must be two or more strictly increasing or "
                                  f"decreasing bearings, got {list(self.bearings_deg)}")

    def require(self, msgtype: str) -> None:
        """Refuse an Image topic without the geometry it does not carry, naming what to set."""
        missing = ([] if self.fov_deg is not None or self.bearings_deg is not None else ["sonar.image.fov_deg"]) \
            + ([] if self.range_max is not None else ["sonar.image.range_max"])
        if missing:
            raise ConfigError(f"a {msgtype} sonar carries no geometry: set {' and '.join(missing)} in the "
                              "vehicle config ([sonar.image] fov_deg = 130.0, range_max = 30.0: the field of "
                              "view in deg and the range setting in m; docs/OWN_DATA.md)")

    def image_bearings(self, beams: int) -> np.ndarray:
        """The ``beams`` columns' bearings, rad: ``bearings_deg``, or ``fov_deg`` equally split
        with the first column at port (``azimuth_sign = 1``; at starboard for -1)."""
        if self.bearings_deg is not None:
            if len(self.bearings_deg) != beams:
                raise DataError(f"the image has {beams} columns but sonar.image.bearings_deg gives "
                                f"{len(self.bearings_deg)} bearings")
            return np.deg2rad(np.asarray(self.bearings_deg, dtype=float))
        half = math.radians(self.fov_deg) / 2
        if beams == 1:
            return np.zeros(1)
        return self.azimuth_sign * np.linspace(half, -half, beams)

    def image_ranges(self, bins: int) -> np.ndarray:
        """The ``bins`` rows' centre ranges, m: ``[range_min, range_max]`` split equally."""
        step = (self.range_max - self.range_min) / bins
        return self.range_min + (np.arange(bins) + 0.5) * step


def _layout(samples: np.ndarray, rows: int, cols: int, layout: str, what: str) -> np.ndarray:
    """``samples`` (flat) as ``(bins, beams)``: ``rows x cols`` read row-major, transposed for beams_rows."""
    if samples.size != rows * cols:
        raise DataError(f"{what}: {samples.size} samples for {rows} x {cols}")
    grid = samples.reshape(rows, cols)
    return grid if layout == "bins_rows" else grid.T


def decode_samples(data, dtype: int, big_endian: bool, bins: int, beams: int, layout: str,
                   what: str = "SonarImageData") -> np.ndarray:
    """The raw bytes of a ``SonarImageData`` as a float64 ``(bins, beams)`` intensity array.

    ``data`` holds ``bins x beams`` samples of type ``dtype`` (``SONAR_DTYPES``) in the byte
    order ``big_endian`` says, row-major with one row per bin (``layout = "bins_rows"``) or
    one row per beam (``"beams_rows"``); a byte count that is not exactly that is refused.
    """
    if int(dtype) not in SONAR_DTYPES:
        raise DataError(f"{what}: unknown dtype {dtype}; the message defines 0 (uint8) .. 9 (float64)")
    dt = np.dtype(SONAR_DTYPES[int(dtype)]).newbyteorder(">" if big_endian else "<")
    raw = np.asarray(data, dtype=np.uint8).ravel()
    need = bins * beams * dt.itemsize
    if raw.size != need:
        raise DataError(f"{what}: {raw.size} data bytes, but {bins} ranges x {beams} beams x "
                        f"{dt.itemsize} bytes ({dt.name}) is {need}")
    samples = np.frombuffer(raw.tobytes(), dtype=dt).astype(np.float64)
    rows, cols = (bins, beams) if layout == "bins_rows" else (beams, bins)
    return _layout(samples, rows, cols, layout, what)


def detect_frame(directions: np.ndarray) -> str:
    """``"x_forward"`` when the beams leave out z (they lie on the x-y plane), ``"z_forward"``
    when they leave out x (the y-z plane); a tie (a single beam along y) is ``"x_forward"``."""
    return "x_forward" if np.sum(directions[:, 2] ** 2) <= np.sum(directions[:, 0] ** 2) else "z_forward"


def beam_azimuths(directions: np.ndarray, frame: str) -> np.ndarray:
    """Azimuths (rad, positive to starboard) of unit beam vectors ``(n, 3)`` in ``frame``:
    ``atan2(y, x)`` for x forward / z down, ``atan2(-y, z)`` for z forward. A vector of zero
    length, or one along the plane's normal (no azimuth), is refused."""
    if directions.shape[0] == 0:
        raise DataError("ProjectedSonarImage has no beam directions (0 beams)")
    if not np.all(np.isfinite(directions)):
        raise DataError("ProjectedSonarImage beam_directions hold a non-finite value")
    a, b = (directions[:, 1], directions[:, 0]) if frame == "x_forward" else (-directions[:, 1], directions[:, 2])
    norm = np.linalg.norm(directions, axis=1)
    bad = np.flatnonzero((norm == 0) | (np.hypot(a, b) <= 1e-6 * norm))
    if bad.size:
        k = int(bad[0])
        why = "zero length" if norm[k] == 0 else f"normal to the beams' plane in frame {frame}"
        raise DataError(f"ProjectedSonarImage beam direction {k} {directions[k].tolist()} has no azimuth ({why})")
    return np.arctan2(a, b)


def check_ranges(ranges: np.ndarray, what: str) -> np.ndarray:
    """Bin ranges finite, > 0 and strictly increasing, else a DataError naming the first bad bin."""
    bad = np.flatnonzero(~np.isfinite(ranges) | (ranges <= 0))
    if bad.size:
        raise DataError(f"{what}: range of bin {int(bad[0])} is {float(ranges[bad[0]])!r} (bin ranges are finite and > 0 m)")
    back = np.flatnonzero(np.diff(ranges) <= 0)
    if back.size:
        k = int(back[0])
        raise DataError(f"{what}: ranges not increasing: bin {k + 1} at {ranges[k + 1]:.6g} m after "
                        f"bin {k} at {ranges[k]:.6g} m")
    return ranges


def projected_arrays(msg, geometry: SonarImageGeometry, frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(intensity (bins, beams), ranges, bearings)`` of a ``ProjectedSonarImage`` whose beam
    vectors are in ``frame`` ("x_forward" or "z_forward"); ``bearing = -azimuth_sign * azimuth``,
    unwrapped so a sector across +-180 deg stays monotonic."""
    img = msg.image
    dirs = np.array([[d.x, d.y, d.z] for d in msg.beam_directions], dtype=float).reshape(-1, 3)
    az = beam_azimuths(dirs, frame)
    beams = dirs.shape[0]
    if int(img.beam_count) != beams:
        raise DataError(f"ProjectedSonarImage: image.beam_count {int(img.beam_count)} but {beams} beam directions")
    ranges = check_ranges(np.asarray(msg.ranges, dtype=float).ravel(), "ProjectedSonarImage")
    if ranges.size == 0:
        raise DataError("ProjectedSonarImage has no ranges (0 bins)")
    intensity = decode_samples(img.data, img.dtype, bool(img.is_bigendian), ranges.size, beams, geometry.layout,
                               "ProjectedSonarImage image")
    return intensity, ranges, np.unwrap(-geometry.azimuth_sign * az)


def image_arrays(msg, geometry: SonarImageGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(intensity, ranges, bearings)`` of a single-channel polar ``sensor_msgs/Image``
    (``IMAGE_ENCODINGS``); rows padded to ``step`` bytes are read without the padding."""
    enc = str(msg.encoding)
    if enc not in IMAGE_ENCODINGS:
        raise DataError(f"Image encoding {enc!r}; linegraph reads {', '.join(IMAGE_ENCODINGS)}")
    dt = np.dtype(IMAGE_ENCODINGS[enc]).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    raw = np.asarray(msg.data, dtype=np.uint8).ravel()
    if h == 0 or w == 0 or step < w * dt.itemsize or raw.size != h * step:
        raise DataError(f"Image layout does not fit: {w}x{h} {enc}, step {step}, {raw.size} data bytes "
                        f"(expected height x step = {h * step} with step >= {w * dt.itemsize})")
    rows = raw.reshape(h, step)[:, :w * dt.itemsize]
    grid = np.frombuffer(np.ascontiguousarray(rows).tobytes(), dtype=dt).astype(np.float64).reshape(h, w)
    return _polar(grid, geometry)


def compressed_arrays(msg, geometry: SonarImageGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(intensity, ranges, bearings)`` of a PNG / JPEG ``CompressedImage`` (decoded with
    ``cv2.imdecode``, its bit depth kept); a colour image whose channels differ is refused."""
    import cv2  # 0.1 s, paid only by a bag with compressed images

    raw = np.asarray(msg.data, dtype=np.uint8).ravel()
    grid = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED) if raw.size else None
    if grid is None:
        raise DataError(f"CompressedImage ({str(msg.format)!r}, {raw.size} bytes) does not decode as PNG or JPEG")
    if grid.ndim == 3:
        if not all(np.array_equal(grid[..., 0], grid[..., c]) for c in range(1, grid.shape[2])):
            raise DataError(f"CompressedImage is a {grid.shape[2]}-channel colour image; linegraph reads "
                            "single-channel (grey) polar sonar images")
        grid = grid[..., 0]
    return _polar(grid.astype(np.float64), geometry)


def _polar(grid: np.ndarray, geometry: SonarImageGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    intensity = grid if geometry.layout == "bins_rows" else grid.T
    bins, beams = intensity.shape
    return intensity, geometry.image_ranges(bins), geometry.image_bearings(beams)
