"""Write ROS 1 bags and ROS 2 bags (sqlite3 or MCAP storage) from numpy arrays.

The tests, and simulated vehicles, make their bags here. A :class:`Topic` is one topic's
messages: a ROS message type, the header stamps, and one record of fields per message, made
by the array constructors below (one per message type :mod:`linegraph.sources.bags.messages` reads)::

    write_bag("run.bag", "ros1", {
        "/sonar/scan": laser_scans(t_sonar, ranges, angle_min=-0.8, angle_increment=0.01, range_max=30.0),
        "/dvl/twist": twists(t_dvl, v, cov=np.diag([1e-4, 1e-4, 1e-2])),
        "/imu/data": imus(t_imu, yaw=psi, yaw_var=0.0003, yaw_rate=omega, yaw_rate_var=1e-6),
        "/gt/pose": poses(t_gt, x, y, psi),
    })

``fmt`` is ``"ros1"`` (a ``.bag`` file), ``"sqlite3"`` or ``"mcap"`` (a ROS 2 bag folder with
``metadata.yaml``; its single ``.mcap`` file can also be read on its own). Messages are
written in the order of their record ("receive") times, by default their header stamps;
``dataclasses.replace(topic, receive=...)`` gives other record times (a driver's latency, or
header stamps that go back, for tests). Stamps are stored to the nanosecond
(:func:`split_stamp`). Where a value is not given the constructors write ROS's "unknown"
markers: -1 in element 0 of a covariance that is None (for an IMU quantity that is None
too), all zeros for an IMU covariance of a value that is given without one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from linegraph.sources.bags._rosbags import typestore, writer
from linegraph.sources.bags.errors import BagError
from linegraph.sources.bags.images import DTYPE_NAMES, IMAGE_ENCODINGS, SONAR_DTYPES
from linegraph.sources.bags.messages import (ACOUSTIC_SONAR_IMAGE, COMPRESSED_IMAGE, IMAGE, IMU, JOINT_STATE, LASER_SCAN,
                                     NAV_SAT_FIX, ODOMETRY, PATH, POINT_CLOUD2, POSE, PROJECTED_SONAR_IMAGE, TWIST,
                                     TWIST_COV)

#: ``fmt`` values of :func:`write_bag`.
FORMATS = ("ros1", "sqlite3", "mcap")


def split_stamp(t: float) -> tuple[int, int]:
    """Seconds as ``(sec, nanosec)``, rounded to the nanosecond: ``sec = floor(t)``,
    ``nanosec = round((t - sec) 1e9)`` (``t - sec`` is exact in float64, so no digit is lost
    to the size of ``t`` as in ``round(t * 1e9)``)."""
    t = float(t)
    if not np.isfinite(t) or t < 0:
        raise BagError(f"stamp {t} s: a ROS time is finite and >= 0")
    sec = int(np.floor(t))
    nsec = int(round((t - sec) * 1e9))
    return (sec + 1, 0) if nsec >= 1_000_000_000 else (sec, nsec)


@dataclass(frozen=True)
class Topic:
    """One topic's messages: ``msgtype``, header ``stamps`` (N,) s, per-message ``records``
    (the fields its constructor sets), the header ``frame_id`` and the record times
    ``receive`` (N,) s (None: the stamps)."""

    msgtype: str
    stamps: np.ndarray
    records: tuple
    frame_id: str = ""
    receive: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        if self.msgtype not in _BUILDERS:
            raise BagError(f"cannot write {self.msgtype}; write.py writes {', '.join(_BUILDERS)}")
        n = len(self.records)
        for name, a in (("stamps", self.stamps), ("receive", self.receive)):
            if a is not None and np.shape(a) != (n,):
                raise BagError(f"{self.msgtype}: {name} has shape {np.shape(a)} for {n} messages")

    def record_times(self) -> np.ndarray:
        return np.asarray(self.stamps if self.receive is None else self.receive, dtype=float)


def _per_message(name: str, value, n: int, shape: tuple = ()) -> np.ndarray:
    """``value`` as ``(n,) + shape`` floats: one value per message, or one for all."""
    a = np.asarray(value, dtype=float)
    if a.shape == shape:
        return np.broadcast_to(a, (n,) + shape)
    if a.shape == (n,) + shape:
        return a
    raise BagError(f"{name}: shape {a.shape}, expected {shape} or {(n,) + shape}")


def _scan_record(a0: float, inc: float, ranges, intensities, range_min: float, range_max: float,
                 ping: bool) -> dict:
    r = np.asarray(ranges, dtype=np.float32).ravel()
    inten = np.zeros(0, np.float32) if intensities is None else np.asarray(intensities, np.float32).ravel()
    a1 = a0 if ping else a0 + max(r.size - 1, 0) * inc
    return dict(angle_min=float(a0), angle_max=float(a1), angle_increment=0.0 if ping else float(inc),
                range_min=float(range_min), range_max=float(range_max), ranges=r, intensities=inten)


def laser_scans(t, ranges, *, angle_min, angle_increment, intensities=None, range_min: float = 0.0,
                range_max: float = float("inf"), frame_id: str = "sonar") -> Topic:
    """Multibeam frames as ``LaserScan``: message ``i`` has beams at
    ``angle_min[i] + j * angle_increment[i]`` with ``ranges[i][j]`` (NaN / inf for "no return")
    and ``intensities[i][j]``; ``ranges`` an (N, B) array or N arrays of their own lengths;
    ``angle_max`` is written as ``angle_min + (B - 1) * angle_increment``."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    a0, inc = _per_message("angle_min", angle_min, n), _per_message("angle_increment", angle_increment, n)
    if len(ranges) != n or (intensities is not None and len(intensities) != n):
        raise BagError(f"laser_scans: {len(ranges)} range rows for {n} stamps")
    return Topic(LASER_SCAN, t, tuple(
        _scan_record(a0[i], inc[i], ranges[i], None if intensities is None else intensities[i],
                     range_min, range_max, False) for i in range(n)), frame_id)


def sonar_pings(t, bearings, ranges, intensities=None, *, range_min: float = 0.0,
                range_max: float = float("inf"), frame_id: str = "sonar") -> Topic:
    """MSIS pings as single-beam ``LaserScan`` (the representation of
    :class:`~linegraph.sources.bags.messages.SonarPing`): ``angle_min == angle_max == bearings[i]``,
    ``angle_increment = 0``, ``ranges`` the bins' ranges ((K,) for all pings or (N, K)) and
    ``intensities`` (N, K) their echo strengths (None: ``ranges`` are detections)."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    b = _per_message("bearings", bearings, n)
    r = np.asarray(ranges, dtype=float)
    rows = [r] * n if r.ndim == 1 else list(r)
    if len(rows) != n or (intensities is not None and len(intensities) != n):
        raise BagError(f"sonar_pings: {len(rows)} range rows for {n} stamps")
    return Topic(LASER_SCAN, t, tuple(
        _scan_record(b[i], 0.0, rows[i], None if intensities is None else intensities[i],
                     range_min, range_max, True) for i in range(n)), frame_id)


def point_clouds(t, clouds: Sequence, *, point_step: int = 16, big_endian: bool = False,
                 frame_id: str = "sonar") -> Topic:
    """Point sets (each (n_i, 3), m) as unorganised ``PointCloud2`` with FLOAT32 ``x, y, z`` at
    offsets 0, 4, 8 of each ``point_step``-byte point (drivers often pad to 16 bytes)."""
    t = np.asarray(t, dtype=float)
    if len(clouds) != len(t) or point_step < 12:
        raise BagError(f"point_clouds: {len(clouds)} clouds for {len(t)} stamps, point_step {point_step} (>= 12)")
    order = ">" if big_endian else "<"
    recs = []
    for c in clouds:
        xyz = np.asarray(c, dtype=float).reshape(-1, 3)
        buf = np.zeros((len(xyz), point_step), dtype=np.uint8)
        buf[:, :12] = xyz.astype(order + "f4").view(np.uint8).reshape(len(xyz), 12)
        recs.append(dict(width=len(xyz), point_step=point_step, is_bigendian=big_endian,
                         is_dense=bool(np.all(np.isfinite(xyz))), data=buf.ravel()))
    return Topic(POINT_CLOUD2, t, tuple(recs), frame_id)


def _rows(name: str, value, n: int, ndim: int) -> list:
    """``value`` as ``n`` per-message arrays: one array of ``ndim`` dimensions for all, or ``n`` of them."""
    if np.ndim(value) == ndim and not (isinstance(value, (list, tuple)) and len(value) == n and np.ndim(value[0]) == ndim):
        return [np.asarray(value, dtype=float)] * n
    if len(value) != n:
        raise BagError(f"{name}: {len(value)} rows for {n} stamps")
    return [np.asarray(v, dtype=float) for v in value]


def _samples(name: str, values: np.ndarray, dt: np.dtype) -> np.ndarray:
    """``values`` as ``dt``; an integer type must hold them exactly (no silent rounding or wrap-around)."""
    cast = values.astype(dt)
    if dt.kind in "iu" and not np.array_equal(cast.astype(float), values):
        raise BagError(f"{name}: values from {values.min():g} to {values.max():g} are not all {dt.name} integers")
    return cast


def _beam_directions(bearings: np.ndarray, frame: str) -> np.ndarray:
    """Unit beam vectors (n, 3) of REP-103 bearings: azimuth = -bearing (positive to starboard),
    ``(cos az, sin az, 0)`` with x forward, z down, or ``(0, -sin az, cos az)`` with z forward."""
    az = -bearings
    zero = np.zeros_like(az)
    if frame == "x_forward":
        return np.stack([np.cos(az), np.sin(az), zero], axis=1)
    if frame == "z_forward":
        return np.stack([zero, -np.sin(az), np.cos(az)], axis=1)
    raise BagError(f"beam direction frame {frame!r}; use x_forward or z_forward")


def projected_sonar_images(t, intensities, ranges, bearings, *, dtype: str = "uint8", big_endian: bool = False,
                           package: str = "marine_acoustic_msgs", frame: str = "x_forward",
                           frame_id: str = "sonar") -> Topic:
    """Polar sonar images as ``ProjectedSonarImage`` of ``package`` (``marine_acoustic_msgs`` or
    ``acoustic_msgs``).

    ``intensities[i]`` is image ``i``, (bins, beams), one row per range bin (the message's
    layout), written as ``dtype`` (a name of :data:`~linegraph.sources.bags.images.DTYPE_NAMES`) in
    the byte order ``big_endian`` says; ``ranges`` the bins' centres, m, and ``bearings`` the
    beams' REP-103 bearings, rad (each one array for all images, or one per image), written as
    unit ``beam_directions`` in ``frame`` (:func:`_beam_directions`). One beam: an MSIS ping.
    """
    t = np.asarray(t, dtype=float)
    n = len(t)
    if dtype not in DTYPE_NAMES or package not in ("marine_acoustic_msgs", "acoustic_msgs"):
        raise BagError(f"projected_sonar_images: dtype {dtype!r} (one of {', '.join(DTYPE_NAMES)}), "
                       f"package {package!r} (marine_acoustic_msgs or acoustic_msgs)")
    code = DTYPE_NAMES[dtype]
    dt = np.dtype(SONAR_DTYPES[code]).newbyteorder(">" if big_endian else "<")
    if len(intensities) != n:
        raise BagError(f"projected_sonar_images: {len(intensities)} images for {n} stamps")
    r_rows, b_rows = _rows("ranges", ranges, n, 1), _rows("bearings", bearings, n, 1)
    recs = []
    for i in range(n):
        img = np.asarray(intensities[i], dtype=float)
        if img.ndim != 2 or img.shape != (r_rows[i].size, b_rows[i].size):
            raise BagError(f"projected_sonar_images: image {i} has shape {img.shape}, its ranges and bearings "
                           f"say ({r_rows[i].size}, {b_rows[i].size})")
        data = _samples(f"projected_sonar_images image {i}", img, dt).view(np.uint8).ravel()
        recs.append(dict(package=package, directions=_beam_directions(b_rows[i], frame), ranges=r_rows[i],
                         dtype=code, is_bigendian=big_endian, beam_count=img.shape[1], data=data))
    msgtype = PROJECTED_SONAR_IMAGE if package == "marine_acoustic_msgs" else ACOUSTIC_SONAR_IMAGE
    return Topic(msgtype, t, tuple(recs), frame_id)


#: ``sonar_image_msgs`` encodings a PNG holds (8 or 16 bit grey)
_PNG_ENCODINGS = ("mono8", "8UC1", "mono16", "16UC1")


def sonar_image_msgs(t, intensities, *, encoding: str = "mono8", compressed: bool = False,
                     big_endian: bool = False, frame_id: str = "sonar") -> Topic:
    """Polar sonar images (each (bins, beams), one row per range bin) as ``sensor_msgs/Image``
    with ``encoding`` (mono8, mono16, 8UC1, 16UC1, 32FC1; ``big_endian`` for the 16 / 32-bit
    ones), or, ``compressed``, as PNG ``sensor_msgs/CompressedImage`` (8 or 16 bit)."""
    import cv2  # 0.1 s, paid only when compressed images are written

    t = np.asarray(t, dtype=float)
    if encoding not in IMAGE_ENCODINGS or (compressed and encoding not in _PNG_ENCODINGS) or len(intensities) != len(t):
        raise BagError(f"sonar_image_msgs: encoding {encoding!r} ({', '.join(_PNG_ENCODINGS if compressed else IMAGE_ENCODINGS)}"
                       f"{' for PNG' if compressed else ''}), {len(intensities)} images for {len(t)} stamps")
    dt = np.dtype(IMAGE_ENCODINGS[encoding]).newbyteorder(">" if big_endian and not compressed else "<")
    recs = []
    for i, img in enumerate(intensities):
        grid = _samples(f"sonar_image_msgs image {i}", np.asarray(img, dtype=float), dt)
        if grid.ndim != 2:
            raise BagError(f"sonar_image_msgs: image {i} has shape {grid.shape}, not (bins, beams)")
        if compressed:
            ok, png = cv2.imencode(".png", grid.astype(grid.dtype.newbyteorder("=")))
            recs.append(dict(format=f"{encoding}; png compressed", data=png.ravel()))
        else:
            recs.append(dict(height=grid.shape[0], width=grid.shape[1], encoding=encoding, is_bigendian=big_endian,
                             step=grid.shape[1] * dt.itemsize, data=grid.view(np.uint8).ravel()))
    return Topic(COMPRESSED_IMAGE if compressed else IMAGE, t, tuple(recs), frame_id)


def _cov_rows(name: str, cov, n: int, dim: int) -> list:
    """Per-message (dim, dim) covariances, or None for each message when ``cov`` is None."""
    if cov is None:
        return [None] * n
    return list(np.array(_per_message(name, cov, n, (dim, dim))))


def twists(t, v, cov=None, *, msgtype: str = TWIST_COV, frame_id: str = "base_link") -> Topic:
    """Body velocities ``v`` (N, 3) = (v_x, v_y, omega_z) as ``TwistWithCovarianceStamped``
    (``cov`` (3, 3) or (N, 3, 3) in the (x, y, rot z) block; None writes -1 "unknown") or as
    ``TwistStamped`` (``msgtype=TWIST``, no covariance)."""
    t = np.asarray(t, dtype=float)
    v = _per_message("v", v, len(t), (3,))
    if msgtype not in (TWIST, TWIST_COV) or (msgtype == TWIST and cov is not None):
        raise BagError(f"twists: msgtype {msgtype} with cov {'given' if cov is not None else 'None'}")
    covs = _cov_rows("cov", cov, len(t), 3)
    return Topic(msgtype, t, tuple(dict(v=v[i], cov=covs[i]) for i in range(len(t))), frame_id)


def odometry(t, x, y, psi, v=None, *, pose_cov=None, twist_cov=None, frame_id: str = "map",
             child_frame_id: str = "base_link") -> Topic:
    """``Odometry``: planar pose (x, y, psi) in ``frame_id``, body twist ``v`` (N, 3) in
    ``child_frame_id`` (zeros when None), covariances (3, 3) or (N, 3, 3) or None (-1)."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    pose = np.stack([_per_message(k, a, n) for k, a in (("x", x), ("y", y), ("psi", psi))], axis=1)
    v = np.zeros((n, 3)) if v is None else _per_message("v", v, n, (3,))
    pc, tc = _cov_rows("pose_cov", pose_cov, n, 3), _cov_rows("twist_cov", twist_cov, n, 3)
    recs = tuple(dict(pose=pose[i], v=v[i], pose_cov=pc[i], cov=tc[i], child=child_frame_id) for i in range(n))
    return Topic(ODOMETRY, t, recs, frame_id)


def imus(t, *, yaw=None, yaw_rate=None, yaw_var=None, yaw_rate_var=None, frame_id: str = "imu") -> Topic:
    """``Imu`` with orientation = a rotation by ``yaw`` about z and angular velocity
    (0, 0, ``yaw_rate``); a value None writes -1 in element 0 of its covariance ("no estimate"),
    a variance None writes an all-zero covariance ("unknown")."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    cols = {k: None if a is None else _per_message(k, a, n)
            for k, a in (("yaw", yaw), ("yaw_rate", yaw_rate), ("yaw_var", yaw_var), ("yaw_rate_var", yaw_rate_var))}
    return Topic(IMU, t, tuple({k: None if a is None else float(a[i]) for k, a in cols.items()} for i in range(n)),
                 frame_id)


def joint_states(t, positions, *, names: Sequence[str] = ("pan",), frame_id: str = "") -> Topic:
    """``JointState`` with joints ``names`` at ``positions`` (N,) or (N, len(names)), rad."""
    t = np.asarray(t, dtype=float)
    pos = np.asarray(positions, dtype=float).reshape(len(t), -1)
    if pos.shape[1] != len(names):
        raise BagError(f"joint_states: {pos.shape[1]} positions per message for joints {list(names)}")
    return Topic(JOINT_STATE, t, tuple(dict(names=list(names), position=p) for p in pos), frame_id)


def poses(t, x, y, psi, *, frame_id: str = "map") -> Topic:
    """``PoseStamped`` planar poses (x, y, m; psi, rad) in ``frame_id``."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    p = np.stack([_per_message(k, a, n) for k, a in (("x", x), ("y", y), ("psi", psi))], axis=1)
    return Topic(POSE, t, tuple(dict(pose=row) for row in p), frame_id)


def paths(t, plans: Sequence, *, frame_id: str = "odom") -> Topic:
    """``nav_msgs/Path`` messages, one per ``t``: ``plans[i] = (times (m,), poses (m, 3))``, each
    pose a ``PoseStamped`` at its planned time (x, y m; psi rad) in ``frame_id``."""
    t = np.asarray(t, dtype=float)
    if len(plans) != len(t):
        raise BagError(f"paths: {len(plans)} plans for {len(t)} stamps")
    recs = []
    for times, poses in plans:
        times, poses = np.asarray(times, dtype=float).ravel(), np.asarray(poses, dtype=float)
        if poses.shape != (len(times), 3):
            raise BagError(f"paths: a plan of {len(times)} times needs ({len(times)}, 3) poses, got {poses.shape}")
        recs.append(dict(times=times, poses=poses, frame_id=frame_id))
    return Topic(PATH, t, tuple(recs), frame_id)


def nav_sat_fixes(t, lat, lon, *, alt=0.0, status=0, frame_id: str = "gps") -> Topic:
    """``NavSatFix`` (lat, lon deg; alt m; ``status`` -1 for no fix, 0 a fix), covariance unknown."""
    t = np.asarray(t, dtype=float)
    n = len(t)
    cols = [_per_message(k, a, n) for k, a in (("lat", lat), ("lon", lon), ("alt", alt), ("status", status))]
    return Topic(NAV_SAT_FIX, t, tuple(dict(lla=(cols[0][i], cols[1][i], cols[2][i]), status=int(cols[3][i]))
                                       for i in range(n)), frame_id)


# --- records -> message objects of one type store ----------------------------------------


def _quaternion(T, psi: float):
    """The rotation by ``psi`` about z: ``(0, 0, sin(psi/2), cos(psi/2))``."""
    return T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(psi / 2)), w=float(np.cos(psi / 2)))


def _cov6(cov3) -> np.ndarray:
    """A 3x3 (x, y, rot z) covariance in a row-major 6x6 (other entries 0); None -> -1 in element 0."""
    c = np.zeros((6, 6))
    if cov3 is None:
        c[0, 0] = -1.0
    else:
        c[np.ix_([0, 1, 5], [0, 1, 5])] = cov3
    return c.ravel()


def _twist(T, v):
    vec = T["geometry_msgs/msg/Vector3"]
    return T["geometry_msgs/msg/Twist"](linear=vec(x=float(v[0]), y=float(v[1]), z=0.0),
                                       angular=vec(x=0.0, y=0.0, z=float(v[2])))


def _pose(T, p):
    point = T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=0.0)
    return T["geometry_msgs/msg/Pose"](position=point, orientation=_quaternion(T, float(p[2])))


def _build_laserscan(T, header, rec):
    return T[LASER_SCAN](header=header, time_increment=0.0, scan_time=0.0, **rec)


def _build_pointcloud2(T, header, rec):
    field = T["sensor_msgs/msg/PointField"]
    fields = [field(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")]
    return T[POINT_CLOUD2](header=header, height=1, width=rec["width"], fields=fields,
                           is_bigendian=rec["is_bigendian"], point_step=rec["point_step"],
                           row_step=rec["width"] * rec["point_step"], data=rec["data"], is_dense=rec["is_dense"])


def _build_twist(T, header, rec):
    return T[TWIST](header=header, twist=_twist(T, rec["v"]))


def _build_twist_cov(T, header, rec):
    twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=_twist(T, rec["v"]), covariance=_cov6(rec["cov"]))
    return T[TWIST_COV](header=header, twist=twc)


def _build_odometry(T, header, rec):
    pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(T, rec["pose"]), covariance=_cov6(rec["pose_cov"]))
    twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=_twist(T, rec["v"]), covariance=_cov6(rec["cov"]))
    return T[ODOMETRY](header=header, child_frame_id=rec["child"], pose=pwc, twist=twc)


def _imu_cov(value, var) -> np.ndarray:
    """Row-major 3x3 with ``var`` at (z, z); -1 in element 0 when ``value`` is None; zeros when ``var`` is."""
    c = np.zeros(9)
    if value is None:
        c[0] = -1.0
    elif var is not None:
        c[8] = var
    return c


def _build_imu(T, header, rec):
    vec = T["geometry_msgs/msg/Vector3"]
    yaw, rate = rec["yaw"], rec["yaw_rate"]
    return T[IMU](header=header, orientation=_quaternion(T, 0.0 if yaw is None else yaw),
                  orientation_covariance=_imu_cov(yaw, rec["yaw_var"]),
                  angular_velocity=vec(x=0.0, y=0.0, z=0.0 if rate is None else rate),
                  angular_velocity_covariance=_imu_cov(rate, rec["yaw_rate_var"]),
                  linear_acceleration=vec(x=0.0, y=0.0, z=0.0),
                  linear_acceleration_covariance=_imu_cov(None, None))


def _build_joint_state(T, header, rec):
    return _joint_state(T, header, rec["names"], rec["position"])


def _joint_state(T, header, names, position, velocity=(), effort=()):
    return T[JOINT_STATE](header=header, name=[str(n) for n in names],
                          position=np.asarray(position, dtype=float).ravel(),
                          velocity=np.asarray(velocity, dtype=float).ravel(),
                          effort=np.asarray(effort, dtype=float).ravel())


def _build_pose(T, header, rec):
    return T[POSE](header=header, pose=_pose(T, rec["pose"]))


def _build_path(T, header, rec):
    stamped = [T[POSE](header=_header(T, float(ti), rec["frame_id"], 0), pose=_pose(T, p))
               for ti, p in zip(rec["times"], rec["poses"])]
    return T[PATH](header=header, poses=stamped)


def _build_nav_sat_fix(T, header, rec):
    status = T["sensor_msgs/msg/NavSatStatus"](status=rec["status"], service=1)
    lat, lon, alt = rec["lla"]
    return T[NAV_SAT_FIX](header=header, status=status, latitude=float(lat), longitude=float(lon),
                          altitude=float(alt), position_covariance=np.zeros(9), position_covariance_type=0)


def _build_projected_sonar_image(T, header, rec):
    pkg = rec["package"]
    vec = T["geometry_msgs/msg/Vector3"]
    info = T[f"{pkg}/msg/PingInfo"](frequency=0.0, sound_speed=0.0, tx_beamwidths=np.zeros(0, np.float32),
                                    rx_beamwidths=np.zeros(0, np.float32))
    image = T[f"{pkg}/msg/SonarImageData"](is_bigendian=bool(rec["is_bigendian"]), dtype=int(rec["dtype"]),
                                           beam_count=int(rec["beam_count"]),
                                           data=np.asarray(rec["data"], dtype=np.uint8))
    dirs = [vec(x=float(d[0]), y=float(d[1]), z=float(d[2])) for d in rec["directions"]]
    return T[f"{pkg}/msg/ProjectedSonarImage"](header=header, ping_info=info, beam_directions=dirs,
                                               ranges=np.asarray(rec["ranges"], dtype=np.float32), image=image)


def _build_image(T, header, rec):
    return T[IMAGE](header=header, **rec)


def _build_compressed_image(T, header, rec):
    return T[COMPRESSED_IMAGE](header=header, format=rec["format"], data=np.asarray(rec["data"], dtype=np.uint8))


_BUILDERS = {LASER_SCAN: _build_laserscan, POINT_CLOUD2: _build_pointcloud2, TWIST: _build_twist,
             TWIST_COV: _build_twist_cov, ODOMETRY: _build_odometry, IMU: _build_imu,
             JOINT_STATE: _build_joint_state, POSE: _build_pose, NAV_SAT_FIX: _build_nav_sat_fix, PATH: _build_path,
             PROJECTED_SONAR_IMAGE: _build_projected_sonar_image, ACOUSTIC_SONAR_IMAGE: _build_projected_sonar_image,
             IMAGE: _build_image, COMPRESSED_IMAGE: _build_compressed_image}


def _header(T, stamp: float, frame_id: str, seq: int):
    sec, nsec = split_stamp(stamp)
    cls = T["std_msgs/msg/Header"]
    extra = {"seq": seq} if "seq" in cls.__dataclass_fields__ else {}  # ROS 1 headers count messages
    return cls(stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id, **extra)


def _check_target(path: Path, fmt: str) -> None:
    if fmt not in FORMATS:
        raise BagError(f"{path}: unknown bag format {fmt!r}; formats are {', '.join(FORMATS)}")
    if fmt == "ros1" and path.suffix != ".bag":
        raise BagError(f"{path}: a ROS 1 bag is a file named *.bag")
    if path.exists():
        raise BagError(f"{path}: exists already; write_bag makes new bags only")
    if not path.parent.is_dir():
        raise BagError(f"{path}: no folder {path.parent}")


def joint_state_message(t: float, names: Sequence[str], position, velocity=(), effort=(), *, ros1: bool = False,
                        frame_id: str = ""):
    """One rosbags ``sensor_msgs/msg/JointState`` (ROS 2 Humble's type, or ROS 1 Noetic's),
    stamped ``t``: what a live node publishes (a PTU command), built as :func:`write_bag` builds
    its messages."""
    T = typestore(ros1).types
    return _joint_state(T, _header(T, float(t), frame_id, 0), names, position, velocity, effort)


def messages(topic: Topic, *, ros1: bool = False) -> list:
    """``topic``'s messages as rosbags message objects (ROS 2 Humble's types, or ROS 1 Noetic's),
    built as :func:`write_bag` builds them: what a simulated vehicle hands a live node message
    by message (``OnlineSlam.add_message``) instead of writing a bag."""
    T = typestore(ros1).types
    build = _BUILDERS[topic.msgtype]
    return [build(T, _header(T, stamp, topic.frame_id, i), rec)
            for i, (stamp, rec) in enumerate(zip(np.asarray(topic.stamps, dtype=float), topic.records, strict=True))]


def write_bag(path, fmt: str, topics: Mapping[str, Topic]) -> Path:
    """Write ``topics`` (name -> :class:`Topic`) to a new bag at ``path`` and return the path.

    ``fmt`` is one of :data:`FORMATS`. Messages go in the order of their record times
    (ties: the order of ``topics``, then of the messages). All messages are built before the
    bag is created, so bad input leaves no file behind.
    """
    path = Path(path)
    _check_target(path, fmt)
    store = typestore(fmt == "ros1")
    T, serialize = store.types, (store.serialize_ros1 if fmt == "ros1" else store.serialize_cdr)
    names = list(topics)
    queue = []  # (record time, topic index, message index, serialized bytes)
    for k, name in enumerate(names):
        topic = topics[name]
        build, times = _BUILDERS[topic.msgtype], topic.record_times()
        for i, (stamp, rec) in enumerate(zip(np.asarray(topic.stamps, dtype=float), topic.records, strict=True)):
            msg = build(T, _header(T, stamp, topic.frame_id, i), rec)
            queue.append((split_stamp(times[i]), k, i, serialize(msg, topic.msgtype)))
    queue.sort(key=lambda q: q[:3])
    with writer(path, fmt) as bag:
        conns = [bag.add_connection(n, topics[n].msgtype, typestore=store) for n in names]
        for (sec, nsec), k, _, data in queue:
            bag.write(conns[k], sec * 1_000_000_000 + nsec, data)
    return path
