"""Typed samples from deserialized ROS messages, one converter per role and message type.

Conventions (REP-103, the same as ``docs/METHOD.md §0``): the body frame has x forward, y left,
z up; the world is ENU (x east, y north); yaw and bearings are counter-clockwise from x, rad,
wrapped to ``(-pi, pi]``. The time ``t`` of every sample is its message's header stamp, s
(the reader passes it in; nothing here reads a clock).

Covariances are taken from the message where it gives them, and ``None`` where ROS says it
does not know: element 0 of a covariance array set to -1 ("no estimate of this quantity";
for :class:`ImuSample` the value itself is then ``None`` too), an all-zero array
("covariance unknown", ``sensor_msgs/Imu``), or a zero / negative variance on a component
the sample uses (a DVL commonly leaves its angular variances at 0). ``None`` means "take it
from the vehicle config".

Roles and the message types each takes (:data:`ROLE_TYPES`):

* ``sonar`` -- ``sensor_msgs/msg/LaserScan`` gives a :class:`SonarFrame` (a multibeam frame)
  or, when ``angle_min == angle_max``, a :class:`SonarPing` (one MSIS ping, see there);
  ``sensor_msgs/msg/PointCloud2`` gives :class:`SonarPoints`; a polar sonar image
  (``marine_acoustic_msgs/msg/ProjectedSonarImage``, its older name ``acoustic_msgs``, or
  ``sensor_msgs/msg/Image`` / ``CompressedImage`` with the geometry from the vehicle config;
  :mod:`linegraph.sources.bags.images`) gives a :class:`SonarImage`, or a :class:`SonarPing` when it
  has one beam (a scanning sonar's ping).
* ``velocity`` -- ``geometry_msgs/msg/TwistWithCovarianceStamped``, ``TwistStamped`` or the
  twist of ``nav_msgs/msg/Odometry`` (expressed in its ``child_frame_id``, the body) give a
  :class:`BodyVelocity`.
* ``imu`` -- ``sensor_msgs/msg/Imu`` gives an :class:`ImuSample` (yaw and yaw rate).
* ``pan`` -- ``sensor_msgs/msg/JointState`` gives a :class:`PanSample` (one joint, by name).
* ``ground_truth`` -- ``geometry_msgs/msg/PoseStamped``, the pose of ``nav_msgs/msg/Odometry``
  or ``sensor_msgs/msg/NavSatFix`` (east / north metres about the first fix, no heading) give
  a :class:`TruthSample`.
* ``plan`` -- ``nav_msgs/msg/Path``, an autopilot's planned poses each stamped with the time it
  plans to be there, gives a :class:`PlanSample` (read only by the PTU's lookahead).

The converters read message attributes only (no rosbags import), so the same code serves the
ROS 1 and ROS 2 type stores and a live ROS node's messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

from linegraph.sources.bags.images import (FRAMES, SonarImageGeometry, compressed_arrays, detect_frame, image_arrays,
                                   projected_arrays)
from linegraph.sources.datasets.geo import latlon_to_local
from linegraph.errors import DataError
from linegraph.geometry import wrap_angle
from linegraph.limits import LIMITS, MAX_PLAN_POSES, MAX_SCAN_BEAMS

LASER_SCAN = "sensor_msgs/msg/LaserScan"
POINT_CLOUD2 = "sensor_msgs/msg/PointCloud2"
TWIST_COV = "geometry_msgs/msg/TwistWithCovarianceStamped"
TWIST = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
POSE = "geometry_msgs/msg/PoseStamped"
NAV_SAT_FIX = "sensor_msgs/msg/NavSatFix"
PATH = "nav_msgs/msg/Path"
PROJECTED_SONAR_IMAGE = "marine_acoustic_msgs/msg/ProjectedSonarImage"
#: the same message under the package's name before its 2.0 rename
ACOUSTIC_SONAR_IMAGE = "acoustic_msgs/msg/ProjectedSonarImage"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
#: the sonar image types; the last two carry no geometry (the vehicle config's [sonar.image])
SONAR_IMAGE_TYPES = (PROJECTED_SONAR_IMAGE, ACOUSTIC_SONAR_IMAGE, IMAGE, COMPRESSED_IMAGE)

#: role -> the message types it takes, in the order the docs list them.
ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "sonar": (LASER_SCAN, POINT_CLOUD2, *SONAR_IMAGE_TYPES),
    "velocity": (TWIST_COV, TWIST, ODOMETRY),
    "imu": (IMU,),
    "pan": (JOINT_STATE,),
    "ground_truth": (POSE, ODOMETRY, NAV_SAT_FIX),
    "plan": (PATH,),
}

#: symmetric to this fraction of the largest entry, and no eigenvalue below minus this
#: fraction of it: float64 round-off in a driver's matrix passes, a wrong matrix does not.
COV_TOLERANCE = 1e-9


def ros_type(name: str) -> str:
    """A message type in the ROS 2 spelling ``pkg/msg/Name`` (ROS 1 writes ``pkg/Name``)."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _finite(what: str, *values) -> None:
    for v in values:
        if v is None:
            continue
        # scalars take the math path: the IMU stream runs at 100 Hz and numpy's reductions
        # cost ~10 us each
        ok = math.isfinite(v) if isinstance(v, (float, int)) else bool(np.isfinite(np.asarray(v, dtype=float)).all())
        if not ok:
            raise DataError(f"{what}: non-finite value {v!r}")


def _vector(what: str, a, n: Optional[int] = None) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 1 or (n is not None and a.shape != (n,)):
        raise DataError(f"{what}: expected a ({'n' if n is None else n},) array, got shape {a.shape}")
    return a


@dataclass(frozen=True)
class SonarFrame:
    """One forward-looking multibeam frame: the valid returns, one per beam at most.

    Attributes:
        t: header stamp, s.
        bearings: (n,) beam bearings in the sonar frame, rad, CCW from its x axis,
            ``angle_min + i * angle_increment`` for the kept beams ``i``.
        ranges: (n,) m, each finite, > 0 and within the scan's ``[range_min, range_max]``.
        intensities: (n,) echo strengths, or None when the message has none.
        beam_spacing: ``angle_increment``, rad (the spacing before any beam was dropped).
        range_max: the scan's ``range_max``, m (inf when the driver gives none).
        fan: ``angle_max - angle_min``, rad: the field of view, beams without a return
            included (NaN when not known); the kept bearings may span far less.
    """

    t: float
    bearings: np.ndarray
    ranges: np.ndarray
    intensities: Optional[np.ndarray] = None
    beam_spacing: float = float("nan")
    range_max: float = float("inf")
    fan: float = float("nan")

    def __post_init__(self) -> None:
        _finite("SonarFrame", self.t, self.bearings, self.ranges, self.intensities)
        n = _vector("SonarFrame bearings", self.bearings).size
        _vector("SonarFrame ranges", self.ranges, n)
        if self.intensities is not None:
            _vector("SonarFrame intensities", self.intensities, n)
        if np.any(np.asarray(self.ranges) <= 0):
            raise DataError(f"SonarFrame at t={self.t}: ranges must be > 0")


@dataclass(frozen=True)
class SonarPing:
    """One MSIS ping: a single beam at ``bearing`` and the echo profile along it.

    The bag representation (what :func:`sonar_from_laserscan` reads and
    :func:`linegraph.sources.bags.write.sonar_pings` writes) is one ``LaserScan`` per ping with
    ``angle_min == angle_max`` = the head angle and ``angle_increment = 0``; its ``ranges[k]``
    is the range of bin ``k`` and ``intensities[k]`` that bin's echo strength. A driver that
    publishes only detections (one range per ping, no intensities) fits the same shape:
    ``ranges`` is then the detected returns and ``intensities`` None.

    Attributes:
        t: header stamp, s.
        bearing: the beam's bearing in the sonar frame, rad, CCW.
        ranges: (k,) m, the kept bins (finite, > 0, within ``[range_min, range_max]``).
        intensities: (k,) the bins' echo strengths, or None.
        range_max: the scan's ``range_max``, m.
    """

    t: float
    bearing: float
    ranges: np.ndarray
    intensities: Optional[np.ndarray] = None
    range_max: float = float("inf")
    #: the ping came from a sonar image message: every bin of the beam, in the sensor's own
    #: intensity scale, with its artefacts (ringing, seabed, speckle), so its returns are found
    #: by the image chain over the sector, not by a fixed fraction of the ping's strongest bin
    image: bool = False

    def __post_init__(self) -> None:
        _finite("SonarPing", self.t, self.bearing, self.ranges, self.intensities)
        k = _vector("SonarPing ranges", self.ranges).size
        if self.intensities is not None:
            _vector("SonarPing intensities", self.intensities, k)
        if np.any(np.asarray(self.ranges) <= 0):
            raise DataError(f"SonarPing at t={self.t}: ranges must be > 0")


@dataclass(frozen=True, eq=False)
class SonarImage:
    """One polar sonar image (a forward-looking multibeam's frame), as the sensor gave it.

    Attributes:
        t: header stamp, s.
        intensity: (bins, beams) float64, one ROW PER RANGE BIN, one column per beam: the
            sensor's values (uint8 counts, uint16, float dB, ...) as floats, not normalised.
        ranges: (bins,) m, the bins' centres: finite, > 0, strictly increasing (not
            necessarily equally spaced, nor starting at 0).
        bearings: (beams,) rad, REP-103 (x forward, counter-clockwise to port): finite and
            strictly monotonic, either way (``runs_to_port`` says which).
    """

    t: float
    intensity: np.ndarray
    ranges: np.ndarray
    bearings: np.ndarray

    def __post_init__(self) -> None:
        for name in ("intensity", "ranges", "bearings"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        _finite("SonarImage", self.t, self.ranges, self.bearings)
        if self.intensity.ndim != 2 or self.intensity.size == 0:
            raise DataError(f"SonarImage at t={self.t}: intensity must be (bins, beams), got shape {self.intensity.shape}")
        bins, beams = self.intensity.shape
        _vector("SonarImage ranges", self.ranges, bins)
        _vector("SonarImage bearings", self.bearings, beams)
        if not np.all(np.isfinite(self.intensity)):
            k = int(np.flatnonzero(~np.isfinite(self.intensity.ravel()))[0])
            raise DataError(f"SonarImage at t={self.t}: non-finite intensity {self.intensity.ravel()[k]!r} "
                            f"at bin {k // beams}, beam {k % beams}")
        if self.ranges[0] <= 0 or np.any(np.diff(self.ranges) <= 0):
            raise DataError(f"SonarImage at t={self.t}: ranges must be > 0 and strictly increasing")
        d = np.diff(self.bearings)
        if not (np.all(d > 0) or np.all(d < 0)):
            raise DataError(f"SonarImage at t={self.t}: bearings must be strictly monotonic")

    @property
    def bins(self) -> int:
        return int(self.intensity.shape[0])

    @property
    def beams(self) -> int:
        return int(self.intensity.shape[1])

    @property
    def runs_to_port(self) -> bool:
        """True when the columns run from starboard to port (bearings increasing)."""
        return self.beams > 1 and bool(self.bearings[-1] > self.bearings[0])


@dataclass(frozen=True)
class SonarPoints:
    """Sonar returns as points: ``xyz`` (n, 3), m, in the cloud's frame; non-finite points dropped."""

    t: float
    xyz: np.ndarray

    def __post_init__(self) -> None:
        _finite("SonarPoints", self.t, self.xyz)
        if np.ndim(self.xyz) != 2 or np.shape(self.xyz)[1] != 3:
            raise DataError(f"SonarPoints: xyz must be (n, 3), got shape {np.shape(self.xyz)}")


def _check_cov(what: str, cov, n: int) -> None:
    c = np.asarray(cov, dtype=float)
    if c.shape != (n, n):
        raise DataError(f"{what}: covariance must be {n}x{n}, got shape {c.shape}")
    scale = max(float(np.max(np.abs(c))), np.finfo(float).tiny)
    if np.any(np.abs(c - c.T) > COV_TOLERANCE * scale):
        raise DataError(f"{what}: covariance is not symmetric: {c.tolist()}")
    if np.any(np.diag(c) <= 0) or np.linalg.eigvalsh(0.5 * (c + c.T))[0] < -COV_TOLERANCE * scale:
        raise DataError(f"{what}: covariance is not positive semi-definite with positive variances: {c.tolist()}")


@dataclass(frozen=True)
class BodyVelocity:
    """Body-frame velocity ``v = (v_x, v_y, omega_z)`` (m/s, m/s, rad/s) and its 3x3 covariance or None."""

    t: float
    v: np.ndarray
    cov: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        _finite("BodyVelocity", self.t, self.v, self.cov)
        _vector("BodyVelocity v", self.v, 3)
        if self.cov is not None:
            _check_cov(f"BodyVelocity at t={self.t}", self.cov, 3)


@dataclass(frozen=True)
class ImuSample:
    """Heading and yaw rate from an IMU: ``yaw`` (rad, ENU, CCW from east) from the orientation
    quaternion, ``yaw_rate`` (rad/s) the angular velocity about body z; each with its variance
    or None, and each None itself when the message says it has no such estimate."""

    t: float
    yaw: Optional[float]
    yaw_var: Optional[float]
    yaw_rate: Optional[float]
    yaw_rate_var: Optional[float]

    def __post_init__(self) -> None:
        _finite("ImuSample", self.t, self.yaw, self.yaw_var, self.yaw_rate, self.yaw_rate_var)
        if self.yaw is None and self.yaw_rate is None:
            raise DataError(f"ImuSample at t={self.t}: neither an orientation nor an angular velocity")
        for value, var, name in ((self.yaw, self.yaw_var, "yaw"), (self.yaw_rate, self.yaw_rate_var, "yaw_rate")):
            if var is not None and (value is None or var <= 0):
                raise DataError(f"ImuSample at t={self.t}: {name}_var {var} needs a {name} and must be > 0")


@dataclass(frozen=True)
class PanSample:
    """The pan angle (rad, CCW about body z) of a pan-tilt unit's joint."""

    t: float
    pan: float

    def __post_init__(self) -> None:
        _finite("PanSample", self.t, self.pan)


@dataclass(frozen=True)
class TruthSample:
    """A ground-truth position (m, ENU) and heading ``psi`` (rad), None when not measured (GNSS)."""

    t: float
    x: float
    y: float
    psi: Optional[float] = None
    #: for a GNSS fix, the (lat, lon) deg that ``x`` / ``y`` are east / north of; None for a pose
    origin: Optional[tuple[float, float]] = None

    def __post_init__(self) -> None:
        _finite("TruthSample", self.t, self.x, self.y, self.psi)


@dataclass(frozen=True)
class PlanSample:
    """An autopilot's planned path: ``poses`` (n, 3) ``(x, y, psi)`` (m, rad; its own frame, of
    which only the relative motion is used) at ``times`` (n,, s, strictly increasing), n >= 2."""

    t: float
    times: np.ndarray
    poses: np.ndarray

    def __post_init__(self) -> None:
        _finite("PlanSample", self.t, self.times, self.poses)
        if np.shape(self.poses) != (len(self.times), 3) or len(self.times) < 2:
            raise DataError(f"PlanSample: need n >= 2 times and (n, 3) poses, got {len(self.times)} and "
                            f"{np.shape(self.poses)}")
        if np.any(np.diff(self.times) <= 0):
            raise DataError("Path: the poses' header stamps must be strictly increasing (each the time the "
                            "vehicle plans to be there); a path without times gives no motion to look ahead with")


Sample = Union[SonarFrame, SonarPing, SonarImage, SonarPoints, BodyVelocity, ImuSample, PanSample, TruthSample,
               PlanSample]


# --- converters: deserialized message -> sample ------------------------------------------


def stamp_seconds(stamp) -> float:
    """A ``builtin_interfaces/Time`` (``sec``, ``nanosec``) as s: ``sec + nanosec / 1e9``.

    The division is rounded once, so a stamp written from a float of s on the nanosecond grid
    (:func:`linegraph.sources.bags.write.split_stamp`) reads back as the same float.
    """
    return int(stamp.sec) + int(stamp.nanosec) / 1e9


def _cov_given(cov) -> bool:
    """False when ROS marks the covariance array unknown: element 0 is -1 or every element is 0."""
    c = np.asarray(cov, dtype=float).ravel()
    return c.size > 0 and c[0] != -1 and bool(c.any())


def sonar_from_laserscan(t: float, msg) -> Union[SonarFrame, SonarPing]:
    """A ``LaserScan`` as a :class:`SonarFrame`, or as a :class:`SonarPing` when ``angle_min == angle_max``.

    Beam ``i`` is at bearing ``angle_min + i * angle_increment`` (REP-117). A return is kept
    when its range is finite, > 0 and inside ``[range_min, range_max]`` (a limit that is not
    finite, or a ``range_max <= 0``, is taken as not given) and its intensity, if any, is
    finite; NaN, +-inf and out-of-limit values are how drivers say "no return".
    """
    r = np.asarray(msg.ranges, dtype=float).ravel()
    inten = np.asarray(msg.intensities, dtype=float).ravel()
    if inten.size not in (0, r.size):
        raise DataError(f"LaserScan has {inten.size} intensities for {r.size} ranges")
    lo, hi = float(msg.range_min), float(msg.range_max)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(r) & (r > 0)
        if np.isfinite(lo):
            keep &= r >= lo
        if np.isfinite(hi) and hi > 0:
            keep &= r <= hi
        if inten.size:
            keep &= np.isfinite(inten)
    intensities = inten[keep] if inten.size else None
    range_max = hi if np.isfinite(hi) and hi > 0 else float("inf")
    a0, a1, inc = float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment)
    _finite("LaserScan angles", a0, a1, inc)
    if a0 == a1:
        return SonarPing(t, wrap_angle(a0), r[keep], intensities, range_max)
    check_scan_angles(a0, a1, inc, r.size)
    bearings = wrap_angle(a0 + np.arange(r.size) * inc)
    if r.size > MAX_SCAN_BEAMS:
        # every k-th beam: a frame of any size costs linear time (limits.MAX_SCAN_BEAMS)
        k = -(-r.size // MAX_SCAN_BEAMS)
        thin = np.zeros(r.size, dtype=bool)
        thin[::k] = True
        keep, inc = keep & thin, inc * k
        intensities = inten[keep] if inten.size else None
    return SonarFrame(t, np.atleast_1d(bearings)[keep], r[keep], intensities, inc, range_max, abs(a1 - a0))


def check_scan_angles(a0: float, a1: float, inc: float, n: int) -> None:
    """Refuse a ``LaserScan`` whose ``angle_max`` does not follow from ``angle_min``, the beam
    count and ``angle_increment``: its definition has beam ``i`` at ``angle_min + i inc`` and
    the last at ``angle_max``, so ``|angle_min + (n - 1) inc - angle_max|`` must be within one
    increment (drivers that write ``angle_min + n inc`` are off by exactly one). A negated or
    mis-scaled increment would put every return at a wrong bearing."""
    if n > 1 and inc == 0:
        raise DataError(f"LaserScan of {n} beams from {a0} to {a1} rad has angle_increment 0")
    if n > 1 and abs(a0 + (n - 1) * inc - a1) > abs(inc) * (1 + 1e-6) + 1e-9:
        raise DataError(f"LaserScan angles disagree: angle_min {a0:.6g} + ({n} - 1) beams x angle_increment "
                        f"{inc:.6g} = {a0 + (n - 1) * inc:.6g} rad, but angle_max is {a1:.6g} rad")


#: PointField datatypes linegraph reads for x, y, z: FLOAT32 = 7, FLOAT64 = 8.
_POINT_FIELD_FLOATS = {7: "f4", 8: "f8"}


def points_from_pointcloud2(t: float, msg) -> SonarPoints:
    """The ``x``, ``y``, ``z`` fields of a ``PointCloud2`` as (n, 3) points; non-finite points dropped.

    Any ``point_step`` / ``row_step`` layout, either byte order, and dense or not: the three
    fields are read at their offsets from each point's ``point_step`` bytes.
    """
    fields = {f.name: f for f in msg.fields}
    missing = [n for n in "xyz" if n not in fields]
    if missing:
        raise DataError(f"PointCloud2 lacks field(s) {', '.join(missing)}; it has {sorted(fields)}")
    order = ">" if msg.is_bigendian else "<"
    formats = []
    for n in "xyz":
        f = fields[n]
        if f.datatype not in _POINT_FIELD_FLOATS or int(f.count) != 1:
            raise DataError(f"PointCloud2 field {n}: datatype {f.datatype} count {f.count}, "
                            "linegraph reads one FLOAT32 (7) or FLOAT64 (8)")
        formats.append(order + _POINT_FIELD_FLOATS[f.datatype])
    width, height, step, row = int(msg.width), int(msg.height), int(msg.point_step), int(msg.row_step)
    ends = [fields[n].offset + np.dtype(fmt).itemsize for n, fmt in zip("xyz", formats, strict=True)]
    data = np.asarray(msg.data, dtype=np.uint8).ravel()
    if max(ends) > step or row < width * step or data.size < height * row:
        raise DataError(f"PointCloud2 layout does not fit: fields end at byte {max(ends)}, point_step {step}, "
                        f"row_step {row}, {width}x{height} points, {data.size} data bytes")
    dtype = np.dtype({"names": list("xyz"), "formats": formats,
                      "offsets": [fields[n].offset for n in "xyz"], "itemsize": step})
    body = np.ascontiguousarray(data[:height * row].reshape(height, row)[:, :width * step])
    pts = np.frombuffer(body.tobytes(), dtype=dtype)
    xyz = np.stack([pts[n].astype(float) for n in "xyz"], axis=1).reshape(-1, 3)
    return SonarPoints(t, xyz[np.all(np.isfinite(xyz), axis=1)])


#: (v_x, v_y, omega_z) in the row-major 6x6 twist / pose covariance (x, y, z, rot x, rot y, rot z).
_PLANAR = np.array([0, 1, 5])


def velocity_from_twist(t: float, msg, msgtype: str) -> BodyVelocity:
    """Body velocity from a ``TwistWithCovarianceStamped``, ``TwistStamped`` or ``Odometry`` (its twist).

    ``v = (linear.x, linear.y, angular.z)``; the covariance is the (x, y, rot z) block of the
    message's 6x6 (None for ``TwistStamped``, and where ROS marks it unknown or a variance of
    the block is <= 0).
    """
    if msgtype == TWIST:
        twist, cov6 = msg.twist, None
    elif msgtype in (TWIST_COV, ODOMETRY):
        twist, cov6 = msg.twist.twist, msg.twist.covariance
    else:
        raise DataError(f"{msgtype} is not a velocity message; velocity takes {', '.join(ROLE_TYPES['velocity'])}")
    v = np.array([twist.linear.x, twist.linear.y, twist.angular.z], dtype=float)
    cov = None
    if cov6 is not None and _cov_given(cov6):
        block = np.asarray(cov6, dtype=float).reshape(6, 6)[np.ix_(_PLANAR, _PLANAR)]
        cov = block if np.all(np.diag(block) > 0) else None
    return BodyVelocity(t, v, cov)


def yaw_from_quaternion(q) -> float:
    """Yaw (rad, about z, CCW) of a quaternion ``(x, y, z, w)``, normalised first:
    ``psi = atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))`` (the z of a z-y-x Euler decomposition)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n2 = x * x + y * y + z * z + w * w
    if not np.isfinite(n2) or n2 == 0:
        raise DataError(f"orientation quaternion ({x}, {y}, {z}, {w}) has no direction")
    return wrap_angle(float(np.arctan2(2.0 * (w * z + x * y), n2 - 2.0 * (y * y + z * z))))


def _variance(cov9, index: int) -> Optional[float]:
    """Entry ``index`` of a row-major 3x3 covariance, or None when unknown (ROS -1 / all zero / <= 0)."""
    if not _cov_given(cov9):
        return None
    var = float(np.asarray(cov9, dtype=float).ravel()[index])
    return var if var > 0 else None


def imu_sample(t: float, msg) -> ImuSample:
    """Yaw from ``orientation``, yaw rate from ``angular_velocity.z``, variances the (z, z) entries.

    ``orientation_covariance[0] == -1`` (REP-145: no orientation estimate) makes ``yaw`` None,
    and the same on ``angular_velocity_covariance`` makes ``yaw_rate`` None.
    """
    has_yaw = float(np.asarray(msg.orientation_covariance, dtype=float).ravel()[0]) != -1
    has_rate = float(np.asarray(msg.angular_velocity_covariance, dtype=float).ravel()[0]) != -1
    yaw = yaw_from_quaternion(msg.orientation) if has_yaw else None
    rate = float(msg.angular_velocity.z) if has_rate else None
    return ImuSample(t, yaw, _variance(msg.orientation_covariance, 8) if has_yaw else None,
                     rate, _variance(msg.angular_velocity_covariance, 8) if has_rate else None)


def pan_sample(t: float, msg, joint: Optional[str] = None) -> PanSample:
    """The ``position`` of joint ``joint`` (default: the message's first joint) as a :class:`PanSample`."""
    names = list(msg.name)
    pos = np.asarray(msg.position, dtype=float).ravel()
    if joint is None:
        k = 0
    elif joint in names:
        k = names.index(joint)
    else:
        raise DataError(f"JointState has no joint {joint!r}; it has {names}")
    if k >= pos.size:
        raise DataError(f"JointState gives {pos.size} position(s) for joints {names}")
    return PanSample(t, float(pos[k]))


def _stamp(header) -> float:
    """A header's stamp, s (ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``)."""
    st = header.stamp
    sec = getattr(st, "sec", None)
    return int(st.secs) + int(st.nsecs) / 1e9 if sec is None else int(sec) + int(st.nanosec) / 1e9


def plan_from_path(t: float, msg) -> PlanSample:
    """A ``nav_msgs/Path``'s poses (position x, y and yaw) at their header stamps."""
    n = len(msg.poses)
    if n > MAX_PLAN_POSES:
        raise DataError(f"Path of {n} poses: more than MAX_PLAN_POSES = {MAX_PLAN_POSES} (linegraph.limits)")
    times = np.array([_stamp(p.header) for p in msg.poses], dtype=float)
    poses = np.array([(p.pose.position.x, p.pose.position.y, yaw_from_quaternion(p.pose.orientation))
                      for p in msg.poses], dtype=float).reshape(n, 3)
    return PlanSample(t, times, poses)


def truth_from_pose(t: float, msg, msgtype: str) -> TruthSample:
    """Position and yaw of a ``PoseStamped`` or of an ``Odometry``'s pose (in its header frame)."""
    if msgtype == POSE:
        pose = msg.pose
    elif msgtype == ODOMETRY:
        pose = msg.pose.pose
    else:
        raise DataError(f"{msgtype} is not a pose message")
    return TruthSample(t, float(pose.position.x), float(pose.position.y), yaw_from_quaternion(pose.orientation))


#: ``sensor_msgs/NavSatStatus.status`` below this is STATUS_NO_FIX: the fix is not a position.
NAV_SAT_STATUS_FIX = 0


def fix_latlon(msg) -> Optional[tuple[float, float]]:
    """``(latitude, longitude)`` deg of a ``NavSatFix``, or None when the message flags itself as
    no fix: ``status.status`` STATUS_NO_FIX (-1) or a NaN coordinate (the receiver's "no value").

    Raises:
        DataError: a latitude outside [-90, 90] or a longitude outside [-180, 180] deg (an
            infinity included) in a message that claims a fix: a corrupt or mis-scaled value
            (radians x 1e7, say), which as truth would be kilometres of error.
    """
    lat, lon = float(msg.latitude), float(msg.longitude)
    if int(msg.status.status) < NAV_SAT_STATUS_FIX or math.isnan(lat) or math.isnan(lon):
        return None
    for name, value, (lo, hi) in (("latitude", lat, LIMITS.latitude_deg), ("longitude", lon, LIMITS.longitude_deg)):
        if not lo <= value <= hi:
            raise DataError(f"NavSatFix {name} {value!r} deg outside [{lo:g}, {hi:g}] (WGS84)")
    return lat, lon


def truth_from_fix(t: float, msg, origin: tuple[float, float]) -> Optional[TruthSample]:
    """A ``NavSatFix`` as east / north metres about ``origin`` (lat, lon deg); None for a no-fix message.

    The local plane is :func:`linegraph.sources.datasets.geo.latlon_to_local` (transverse Mercator
    about ``origin``, by PROJ); GNSS gives no heading, so ``psi`` is None.
    """
    fix = fix_latlon(msg)
    if fix is None:
        return None
    east, north = latlon_to_local(fix[0], fix[1], origin[0], origin[1])
    return TruthSample(t, float(east), float(north), None, (float(origin[0]), float(origin[1])))


#: how far two messages' bin ranges (m, relative) or bearings (rad) may differ and still be one geometry:
#: float32 rounding of the same values, not a change of the sonar's settings
GEOMETRY_TOLERANCE = 1e-6


class SonarImageConverter:
    """A polar sonar image topic's messages as :class:`SonarImage` (or :class:`SonarPing` for a
    one-beam message), every one of the first message's geometry.

    Args:
        msgtype: one of :data:`SONAR_IMAGE_TYPES` (ROS 2 spelling).
        geometry: the vehicle config's ``[sonar.image]``; an ``Image`` / ``CompressedImage``
            without a field of view or range is a :class:`~linegraph.errors.ConfigError`.

    A message whose beam count, bin count, bin ranges or (for more than one beam) bearings
    differ from the first's is a :class:`~linegraph.errors.DataError`: the frontend's
    thresholds and the image chain are set up for one geometry.
    """

    def __init__(self, msgtype: str, geometry: Optional[SonarImageGeometry] = None) -> None:
        self.msgtype, self.geometry = msgtype, geometry or SonarImageGeometry()
        if msgtype in (IMAGE, COMPRESSED_IMAGE):
            self.geometry.require(msgtype)
        #: the frame of the beam directions, decided on the first message when "auto"
        self.frame: Optional[str] = None if self.geometry.frame == FRAMES[0] else self.geometry.frame
        self._first: Optional[tuple[np.ndarray, np.ndarray]] = None  # (ranges, bearings)

    def arrays(self, msg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(intensity (bins, beams), ranges, bearings)`` of one message, not yet checked against the first."""
        if self.msgtype == IMAGE:
            return image_arrays(msg, self.geometry)
        if self.msgtype == COMPRESSED_IMAGE:
            return compressed_arrays(msg, self.geometry)
        if self.frame is None:
            dirs = np.array([[d.x, d.y, d.z] for d in msg.beam_directions], dtype=float).reshape(-1, 3)
            self.frame = detect_frame(dirs)
        return projected_arrays(msg, self.geometry, self.frame)

    def _check_geometry(self, ranges: np.ndarray, bearings: np.ndarray) -> None:
        if self._first is None:
            self._first = (ranges, bearings)
            return
        r0, b0 = self._first
        if bearings.size != b0.size or ranges.size != r0.size:
            raise DataError(f"the sonar's geometry changed: {bearings.size} beams x {ranges.size} bins where the "
                            f"first message had {b0.size} x {r0.size} (linegraph reads one geometry per topic)")
        dr = float(np.max(np.abs(ranges - r0) / r0))
        if dr > GEOMETRY_TOLERANCE:
            raise DataError(f"the sonar's geometry changed: bin ranges {ranges[0]:.6g} .. {ranges[-1]:.6g} m where the "
                            f"first message had {r0[0]:.6g} .. {r0[-1]:.6g} m (linegraph reads one geometry per topic)")
        if b0.size > 1 and float(np.max(np.abs(bearings - b0))) > GEOMETRY_TOLERANCE:
            raise DataError(f"the sonar's geometry changed: beam bearings {np.rad2deg(bearings[0]):.6g} .. "
                            f"{np.rad2deg(bearings[-1]):.6g} deg where the first message had "
                            f"{np.rad2deg(b0[0]):.6g} .. {np.rad2deg(b0[-1]):.6g} deg (linegraph reads one geometry per topic)")

    def __call__(self, t: float, msg) -> Union[SonarImage, SonarPing]:
        intensity, ranges, bearings = self.arrays(msg)
        self._check_geometry(ranges, bearings)
        if bearings.size == 1:  # a scanning sonar's ping: gathered into sectors as LaserScan pings are
            return SonarPing(t, wrap_angle(float(bearings[0])), ranges, intensity[:, 0], float(ranges[-1]), image=True)
        return SonarImage(t, intensity, ranges, bearings)


class Converter:
    """Turns one role's messages of one type into samples; holds a ``NavSatFix`` origin.

    Args:
        role: a key of :data:`ROLE_TYPES`.
        msgtype: the topic's message type (ROS 1 or ROS 2 spelling).
        joint: for ``pan``, the ``JointState`` joint to read (default: the first).
        origin: for ``NavSatFix`` truth, the local plane's origin (lat, lon deg); by default the
            first fix converted.
        image: for a sonar image topic, the vehicle config's ``[sonar.image]`` (default: none
            stated, which a ``ProjectedSonarImage`` needs not and an ``Image`` refuses).

    Calling it with ``(t, msg)`` returns a sample, or None for a message that carries none
    (a ``NavSatFix`` without a fix, counted in ``no_fix``). An unknown role or a type the role does not take is a
    :class:`~linegraph.errors.DataError` naming the types it takes.
    """

    def __init__(self, role: str, msgtype: str, *, joint: Optional[str] = None,
                 origin: Optional[tuple[float, float]] = None,
                 image: Optional[SonarImageGeometry] = None) -> None:
        if role not in ROLE_TYPES:
            raise DataError(f"unknown role {role!r}; roles are {', '.join(ROLE_TYPES)}")
        self.role, self.msgtype = role, ros_type(msgtype)
        if self.msgtype not in ROLE_TYPES[role]:
            raise DataError(f"{role} cannot be a {self.msgtype}; {role} takes {', '.join(ROLE_TYPES[role])}")
        self.joint, self.origin = joint, origin
        self.images = SonarImageConverter(self.msgtype, image) if self.msgtype in SONAR_IMAGE_TYPES else None
        #: NavSatFix messages dropped as no fix (STATUS_NO_FIX or NaN)
        self.no_fix = 0

    def __call__(self, t: float, msg) -> Optional[Sample]:
        role, mt = self.role, self.msgtype
        if role == "sonar" and self.images is not None:
            return self.images(t, msg)
        if role == "sonar":
            return sonar_from_laserscan(t, msg) if mt == LASER_SCAN else points_from_pointcloud2(t, msg)
        if role == "velocity":
            return velocity_from_twist(t, msg, mt)
        if role == "imu":
            return imu_sample(t, msg)
        if role == "pan":
            return pan_sample(t, msg, self.joint)
        if role == "plan":
            return plan_from_path(t, msg)
        if mt != NAV_SAT_FIX:
            return truth_from_pose(t, msg, mt)
        fix = fix_latlon(msg)
        if fix is None:
            self.no_fix += 1
            return None
        if self.origin is None:
            self.origin = fix
        return truth_from_fix(t, msg, self.origin)
