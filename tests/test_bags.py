"""ROS bags in (linegraph.sources.bags): every message type written to ROS 1, ROS 2 sqlite3 and ROS 2
MCAP bags reads back as the arrays it was written from; what a bag holds is summarised; and
every kind of bad bag is a one-line BagError that names the bag and what is wrong."""

import shutil
import subprocess
import sys
from dataclasses import replace
from types import SimpleNamespace as NS

import numpy as np
import pytest

from linegraph.sources.bags import (FORMATS, BagError, BodyVelocity, ImuSample, SonarFrame, SonarPing, bag_info, imus,
                            joint_states, laser_scans, nav_sat_fixes, odometry, point_clouds, poses, read_samples,
                            read_topic, sonar_pings, twists, write_bag)
from linegraph.sources.bags.messages import (Converter, imu_sample, points_from_pointcloud2, sonar_from_laserscan,
                                     velocity_from_twist, yaw_from_quaternion)
from linegraph.sources.bags.write import split_stamp
from linegraph.sources.datasets.geo import latlon_to_local
from linegraph.errors import DataError

F32 = 2.0 ** -23  # relative precision of a float32 field
T0 = 1_700_000_000.0
N = 12
RANGE_MIN, RANGE_MAX = 0.5, 30.0


def _arrays():
    """The survey every bag holds: one stream per message type, with awkward values in it."""
    rng = np.random.default_rng(7)
    t = T0 + 0.1 * np.arange(N)  # 10 Hz on the nanosecond grid
    ranges = rng.uniform(1.0, 29.0, (N, 40))
    ranges[0, :6] = [np.nan, np.inf, -np.inf, 0.0, 0.2, 31.0]  # none of these is a return
    ranges[1, 10] = RANGE_MAX  # the limits themselves are returns
    ranges[1, 11] = RANGE_MIN
    clouds = [rng.normal(0, 10, (k, 3)) for k in (0, 1, 5, 9, 3, 4, 2, 8, 6, 7, 5, 1)]
    clouds[3][2] = np.nan  # a non-dense cloud: that point is dropped
    return {
        "t": t, "ranges": ranges, "intensities": rng.uniform(0, 100, (N, 40)), "angle_min": -0.75,
        "angle_increment": 0.0375, "ping_bearing": np.linspace(-3.0, 3.0, N), "bins": 0.1 * np.arange(1, 51),
        "echo": rng.uniform(0, 80, (N, 50)), "clouds": clouds, "v": rng.normal(0, 0.5, (N, 3)),
        "v_cov": np.diag([1e-4, 2e-4, 3e-3]) + 1e-5, "pose": rng.normal(0, 20, (N, 3)),
        "yaw": rng.uniform(-np.pi, np.pi, N), "rate": rng.normal(0, 0.1, N), "pan": rng.uniform(-1, 1, N),
        "lat": 42.1 + 1e-5 * np.arange(N), "lon": 3.1 - 2e-5 * np.arange(N),
    }


def _topics(a):
    t = a["t"]
    status = np.zeros(N)
    status[0] = -1  # no fix yet: skipped, and not the origin
    return {
        "/sonar/scan": laser_scans(t, a["ranges"], angle_min=a["angle_min"], angle_increment=a["angle_increment"],
                                   intensities=a["intensities"], range_min=RANGE_MIN, range_max=RANGE_MAX),
        "/sonar/msis": sonar_pings(t, a["ping_bearing"], a["bins"], a["echo"], range_max=10.0),
        "/sonar/cloud": point_clouds(t, a["clouds"]),
        "/sonar/cloud_be": point_clouds(t, a["clouds"], point_step=12, big_endian=True),
        "/dvl/twist": twists(t, a["v"], cov=a["v_cov"]),
        "/dvl/twist_nocov": twists(t, a["v"]),
        "/dvl/twist_plain": twists(t, a["v"], msgtype="geometry_msgs/msg/TwistStamped"),
        "/odom": odometry(t, a["pose"][:, 0], a["pose"][:, 1], a["pose"][:, 2], a["v"], twist_cov=a["v_cov"]),
        "/imu/data": imus(t, yaw=a["yaw"], yaw_var=3e-4, yaw_rate=a["rate"], yaw_rate_var=1e-6),
        "/imu/compass": imus(t, yaw=a["yaw"]),
        "/ptu/joints": joint_states(t, np.stack([0.1 * a["pan"], a["pan"]], axis=1), names=("tilt", "pan")),
        "/gt/pose": poses(t, a["pose"][:, 0], a["pose"][:, 1], a["pose"][:, 2]),
        "/gps/fix": nav_sat_fixes(t, a["lat"], a["lon"], status=status),
    }


@pytest.fixture(scope="module")
def survey():
    return _arrays()


@pytest.fixture(scope="module")
def bags(survey, tmp_path_factory):
    """One bag of every format, all of the same survey."""
    d = tmp_path_factory.mktemp("bags")
    return {fmt: write_bag(d / ("survey.bag" if fmt == "ros1" else fmt), fmt, _topics(survey)) for fmt in FORMATS}


def _samples(bag, role, topic, **kw):
    pairs = list(read_samples(bag, {role: topic}, **kw))
    assert pairs and {r for r, _ in pairs} == {role}
    return [s for _, s in pairs]


def _single_file(bag, fmt):
    """The bag itself, or for ROS 2 its one storage file read on its own."""
    return bag if fmt == "ros1" else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))


@pytest.mark.parametrize(("fmt", "single"), [(f, False) for f in FORMATS] + [("sqlite3", True), ("mcap", True)],
                         ids=["ros1", "sqlite3", "mcap", "db3-file", "mcap-file"])
def test_sonar_round_trip(bags, survey, fmt, single):
    bag, a = _single_file(bags[fmt], fmt) if single else bags[fmt], survey
    frames = _samples(bag, "sonar", "/sonar/scan")
    assert [f.t for f in frames] == list(a["t"])  # stamps exact
    a0, inc = float(np.float32(a["angle_min"])), float(np.float32(a["angle_increment"]))
    for i, f in enumerate(frames):
        assert isinstance(f, SonarFrame) and f.range_max == RANGE_MAX
        r = a["ranges"][i]
        keep = np.isfinite(r) & (r >= RANGE_MIN) & (r <= RANGE_MAX)
        np.testing.assert_allclose(f.ranges, r[keep], rtol=F32)
        np.testing.assert_allclose(f.intensities, a["intensities"][i][keep], rtol=F32)
        np.testing.assert_allclose(f.bearings, (a0 + inc * np.arange(40))[keep], rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.bearings, (a["angle_min"] + a["angle_increment"] * np.arange(40))[keep],
                                   atol=1e-6)
    assert frames[0].ranges.size == 34 and frames[1].ranges.size == 40
    pings = _samples(bag, "sonar", "/sonar/msis")
    for i, p in enumerate(pings):
        assert isinstance(p, SonarPing) and p.t == a["t"][i] and p.range_max == 10.0
        assert p.bearing == pytest.approx(a["ping_bearing"][i], abs=1e-6)
        np.testing.assert_allclose(p.ranges, a["bins"], rtol=F32)
        np.testing.assert_allclose(p.intensities, a["echo"][i], rtol=F32)
    for topic in ("/sonar/cloud", "/sonar/cloud_be"):
        clouds = _samples(bag, "sonar", topic)
        for i, c in enumerate(clouds):
            want = a["clouds"][i][np.all(np.isfinite(a["clouds"][i]), axis=1)]
            assert c.t == a["t"][i] and c.xyz.shape == want.shape
            np.testing.assert_allclose(c.xyz, want, rtol=F32, atol=1e-30)
        assert clouds[3].xyz.shape == (8, 3)


@pytest.mark.parametrize("fmt", FORMATS)
def test_navigation_round_trip(bags, survey, fmt):
    bag, a = bags[fmt], survey
    for topic, cov in (("/dvl/twist", a["v_cov"]), ("/dvl/twist_nocov", None), ("/dvl/twist_plain", None),
                       ("/odom", a["v_cov"])):
        vel = _samples(bag, "velocity", topic)
        assert [s.t for s in vel] == list(a["t"])
        assert all(isinstance(s, BodyVelocity) for s in vel)
        np.testing.assert_array_equal(np.array([s.v for s in vel]), a["v"])  # float64 fields: exact
        for s in vel:
            assert (s.cov is None) if cov is None else np.array_equal(s.cov, cov)
    imu = _samples(bag, "imu", "/imu/data")
    np.testing.assert_allclose([s.yaw for s in imu], a["yaw"], atol=1e-12)
    np.testing.assert_array_equal([s.yaw_rate for s in imu], a["rate"])
    assert {s.yaw_var for s in imu} == {3e-4} and {s.yaw_rate_var for s in imu} == {1e-6}
    compass = _samples(bag, "imu", "/imu/compass")  # no variance (all zeros), no rate (-1)
    assert all(s.yaw_var is None and s.yaw_rate is None and s.yaw_rate_var is None for s in compass)
    pan = _samples(bag, "pan", "/ptu/joints", joint="pan")
    np.testing.assert_array_equal([s.pan for s in pan], a["pan"])
    tilt = _samples(bag, "pan", "/ptu/joints")  # the first joint by default
    np.testing.assert_array_equal([s.pan for s in tilt], 0.1 * a["pan"])
    for topic in ("/gt/pose", "/odom"):
        gt = _samples(bag, "ground_truth", topic)
        np.testing.assert_array_equal([[s.x, s.y] for s in gt], a["pose"][:, :2])
        np.testing.assert_allclose([s.psi for s in gt], np.angle(np.exp(1j * a["pose"][:, 2])), atol=1e-12)
    fixes = _samples(bag, "ground_truth", "/gps/fix")
    east, north = latlon_to_local(a["lat"][1:], a["lon"][1:], a["lat"][1], a["lon"][1])
    assert [s.t for s in fixes] == list(a["t"][1:]) and all(s.psi is None for s in fixes)
    np.testing.assert_allclose([[s.x, s.y] for s in fixes], np.stack([east, north], axis=1), atol=1e-9)
    assert fixes[0].x == 0 and fixes[0].y == 0 and fixes[-1].y > 10  # 11e-5 deg of latitude ~ 12 m


def test_read_samples_merges_roles_in_bag_order(bags, survey):
    roles = {"sonar": "/sonar/scan", "velocity": "/odom", "ground_truth": "/odom", "imu": "/imu/data"}
    out = list(read_samples(bags["mcap"], roles))
    assert len(out) == 4 * N
    times = [s.t for _, s in out]
    assert times == sorted(times)
    assert {r for r, _ in out[:4]} == set(roles)  # one topic (odometry) serves two roles


@pytest.mark.parametrize("fmt", FORMATS)
def test_bag_info(bags, fmt):
    info = bag_info(bags[fmt])
    assert info.storage == {"ros1": "ROS 1", "sqlite3": "ROS 2 sqlite3", "mcap": "ROS 2 MCAP"}[fmt]
    assert len(info.topics) == 13 and info.message_count == 13 * N
    assert info.start == T0 and info.duration == pytest.approx(0.1 * (N - 1), abs=1e-6)
    scan = info.topic("/sonar/scan")
    assert (scan.msgtype, scan.count, scan.frame_id, scan.roles) == ("sensor_msgs/msg/LaserScan", N, "sonar",
                                                                        ("sonar",))
    assert scan.first == T0 and scan.last == T0 + 0.1 * (N - 1)
    assert scan.rate_hz == pytest.approx(10.0, rel=1e-6)  # stamps on the float64 grid of 2e-7 s
    assert info.topic("/odom").roles == ("velocity", "ground_truth")
    text = info.format()
    assert text.splitlines()[0].startswith(f"{bags[fmt]} ({info.storage}): 13 topics, {13 * N} messages")
    row = next(line for line in text.splitlines() if "/dvl/twist_plain" in line).split()
    assert row == ["/dvl/twist_plain", "geometry_msgs/msg/TwistStamped", str(N), "10.00", f"{T0:.3f}",
                   f"{T0 + 1.1:.3f}", "base_link", "velocity"]
    with pytest.raises(BagError, match=r"no topic '/nope'; the bag has /dvl/twist \("):
        info.topic("/nope")


def _one_line(excinfo, *parts):
    msg = str(excinfo.value)
    assert "\n" not in msg, msg
    for p in parts:
        assert str(p) in msg, (p, msg)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("damage", ["half", "garbled", "garbled-middle"])
def test_damaged_bags(bags, fmt, damage, tmp_path):
    src = bags[fmt]
    bad = tmp_path / src.name
    if fmt == "ros1":
        shutil.copy(src, bad)
        f = bad
    else:
        shutil.copytree(src, bad)
        f = _single_file(bad, fmt)
    data = f.read_bytes()
    rng = np.random.default_rng(3)
    if damage == "half":
        data = data[: len(data) // 2]
    else:
        lo = 16 if damage == "garbled" else len(data) // 2
        data = data[:lo] + rng.integers(0, 256, 1000, dtype=np.uint8).tobytes() + data[lo + 1000:]
    f.write_bytes(data)
    with pytest.raises(BagError) as e:
        bag_info(bad)
    _one_line(e, bad)
    with pytest.raises(BagError) as e:
        list(read_samples(bad, {"sonar": "/sonar/scan", "velocity": "/dvl/twist", "imu": "/imu/data"}))
    _one_line(e, bad)


def test_a_message_record_rosbags_skips_is_caught_by_the_count(tmp_path):
    """An MCAP message record whose opcode is damaged is skipped by rosbags without an error
    (MCAP readers skip unknown records); the bag's own message count shows the loss."""
    t = T0 + 0.1 * np.arange(10)
    yaw = 0.123456789 + 0.01 * np.arange(10)
    bag = write_bag(tmp_path / "m", "mcap", {"/imu": imus(t, yaw=yaw)})
    f = next(bag.glob("*.mcap"))
    data = bytearray(f.read_bytes())
    at = bytes(data).find(np.float64(np.sin(yaw[5] / 2)).tobytes())  # inside message 5
    # its record: opcode 0x05, u64 length, then 30 bytes of ids and times before the data
    start = next(o for o in range(at - 31, at - 300, -1)
                 if data[o] == 5 and o + 9 + int.from_bytes(data[o + 1:o + 9], "little") > at)
    data[start] = 0x7F
    f.write_bytes(bytes(data))
    with pytest.raises(BagError) as e:
        list(read_topic(bag, "/imu"))
    _one_line(e, bag, "/imu: the bag lists 10 messages but only 9 could be read")
    with pytest.raises(BagError, match="only 9 could be read"):
        bag_info(bag)


def test_not_a_bag(tmp_path, bags):
    (tmp_path / "notes.bag").write_text("hello\n" * 100)
    (tmp_path / "notes.txt").write_text("hello\n")
    (tmp_path / "folder").mkdir()
    shutil.copy(bags["ros1"], tmp_path / "survey.dat")
    shutil.copy(_single_file(bags["mcap"], "mcap"), tmp_path / "survey_mcap.bag")
    for path, what in (("missing.bag", "no such file"), ("notes.bag", "cannot read the bag"),
                       ("notes.txt", "not a ROS bag"), ("folder", "without metadata.yaml"),
                       ("survey.dat", "looks like a ROS 1 bag (name it *.bag)"),
                       ("survey_mcap.bag", "looks like an MCAP file (name it *.mcap)")):
        with pytest.raises(BagError) as e:
            bag_info(tmp_path / path)
        _one_line(e, tmp_path / path, what)


def test_missing_topic_lists_the_topics(bags):
    with pytest.raises(BagError) as e:
        list(read_samples(bags["sqlite3"], {"sonar": "/sonar/scan", "imu": "/imu"}))
    _one_line(e, bags["sqlite3"], "no topic '/imu'", "/imu/data (sensor_msgs/msg/Imu)",
              "/sonar/scan (sensor_msgs/msg/LaserScan)", "/odom (nav_msgs/msg/Odometry)")


def test_unsupported_type_names_type_topic_and_supported_types(bags):
    with pytest.raises(BagError) as e:
        list(read_samples(bags["ros1"], {"imu": "/dvl/twist"}))
    _one_line(e, "/dvl/twist", "geometry_msgs/msg/TwistWithCovarianceStamped", "imu takes sensor_msgs/msg/Imu")
    with pytest.raises(BagError) as e:
        next(read_topic(bags["ros1"], "/imu/data", role="sonar"))
    _one_line(e, "/imu/data", "sensor_msgs/msg/Imu", "sensor_msgs/msg/LaserScan, sensor_msgs/msg/PointCloud2")
    with pytest.raises(BagError, match="unknown role 'compass'"):
        next(read_topic(bags["ros1"], "/imu/data", role="compass"))


@pytest.mark.parametrize("fmt", FORMATS)
def test_stamps_going_back_and_zero_stamps(tmp_path, fmt):
    t = T0 + 0.1 * np.arange(6)
    back = t.copy()
    back[3] = t[1] - 0.05  # header stamp goes back while the record times go forward
    zero = t.copy()
    zero[2] = 0.0
    topics = {"/back": replace(imus(back, yaw=0.1), receive=t), "/zero": replace(imus(zero, yaw=0.1), receive=t)}
    bag = write_bag(tmp_path / ("b.bag" if fmt == "ros1" else "b"), fmt, topics)
    with pytest.raises(BagError) as e:
        list(read_topic(bag, "/back"))
    _one_line(e, bag, "/back", "message 3", f"{back[3]:.9f}", "message 2", f"{t[2]:.9f}")
    with pytest.raises(BagError) as e:
        list(read_samples(bag, {"imu": "/zero"}))
    _one_line(e, bag, "/zero", "message 2", "zero header stamp")
    assert "0 (unset)" not in bag_info(bag).format()  # the first and last stamps are fine
    stamps = [t_ for t_, _ in read_topic(bag, "/zero", stamp="receive")]  # the record times serve instead
    assert stamps == list(t)


def test_a_message_that_does_not_convert_names_topic_and_index(bags):
    with pytest.raises(BagError) as e:
        list(read_samples(bags["mcap"], {"pan": "/ptu/joints"}, joint="yaw"))
    _one_line(e, "/ptu/joints message 0", "no joint 'yaw'", "['tilt', 'pan']")


# --- converters on hand-made messages ----------------------------------------------------


def _scan(ranges, intensities=(), a0=-0.5, a1=None, inc=0.25, lo=0.5, hi=20.0):
    # angle_max as the message defines it: the last beam's bearing
    a1 = a0 + (len(ranges) - 1) * inc if a1 is None else a1
    return NS(ranges=np.asarray(ranges, np.float32), intensities=np.asarray(intensities, np.float32),
              angle_min=a0, angle_max=a1, angle_increment=inc, range_min=lo, range_max=hi)


def test_laserscan_drops_what_is_not_a_return():
    f = sonar_from_laserscan(1.0, _scan([np.nan, np.inf, -np.inf, 0.4, 25.0, 3.0, 0.0, -2.0, 20.0]))
    np.testing.assert_allclose(f.bearings, [0.75, 1.5])
    np.testing.assert_allclose(f.ranges, [3.0, 20.0])
    assert f.intensities is None and f.beam_spacing == 0.25
    # a range_max of 0 is a driver that gives none: the upper limit is not applied
    f = sonar_from_laserscan(1.0, _scan([3.0, 25.0, np.inf], [5, 6, 7], hi=0.0))
    np.testing.assert_allclose(f.ranges, [3.0, 25.0])
    np.testing.assert_allclose(f.intensities, [5, 6])
    f = sonar_from_laserscan(1.0, _scan([3.0, 4.0], [5, np.nan]))  # a NaN intensity is no return either
    np.testing.assert_allclose(f.ranges, [3.0])
    p = sonar_from_laserscan(2.0, _scan([1.0, np.nan, 2.0], [9, 8, 7], a0=4.0, a1=4.0, inc=0.0))
    assert isinstance(p, SonarPing) and p.bearing == pytest.approx(4.0 - 2 * np.pi)
    np.testing.assert_allclose(p.intensities, [9, 7])
    with pytest.raises(DataError, match="2 intensities for 3 ranges"):
        sonar_from_laserscan(1.0, _scan([1, 2, 3], [1, 2]))
    with pytest.raises(DataError, match="angle_increment 0"):
        sonar_from_laserscan(1.0, _scan([1, 2, 3], a1=0.5, inc=0.0))


def _twist_msg(cov):
    vec = NS(x=0.5, y=-0.1, z=0.0)
    return NS(twist=NS(twist=NS(linear=vec, angular=NS(x=0.0, y=0.0, z=0.02)), covariance=np.asarray(cov, float)))


def test_unknown_covariances_are_none():
    msgtype = "geometry_msgs/msg/TwistWithCovarianceStamped"
    unknown = np.zeros(36)
    unknown[0] = -1
    no_yaw_var = np.diag([1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 0.0]).ravel()  # a DVL measures no rotation
    for cov in (unknown, np.zeros(36), no_yaw_var):
        s = velocity_from_twist(3.0, _twist_msg(cov), msgtype)
        assert s.cov is None and np.array_equal(s.v, [0.5, -0.1, 0.02])
    full = np.diag([1e-4, 2e-4, 9.0, 9.0, 9.0, 3e-3])
    full[0, 5] = full[5, 0] = 1e-5
    assert np.array_equal(velocity_from_twist(3.0, _twist_msg(full.ravel()), msgtype).cov,
                          [[1e-4, 0, 1e-5], [0, 2e-4, 0], [1e-5, 0, 3e-3]])
    asym = full.copy()
    asym[0, 1] = 1e-5
    with pytest.raises(DataError, match="not symmetric"):
        velocity_from_twist(3.0, _twist_msg(asym.ravel()), msgtype)
    q = NS(x=0.0, y=0.0, z=np.sin(0.3), w=np.cos(0.3))
    imu = NS(orientation=q, orientation_covariance=np.r_[-1.0, np.zeros(8)],
             angular_velocity=NS(x=0, y=0, z=0.1), angular_velocity_covariance=np.r_[np.zeros(8), 4e-6])
    s = imu_sample(1.0, imu)
    assert (s.yaw, s.yaw_var, s.yaw_rate, s.yaw_rate_var) == (None, None, 0.1, 4e-6)
    imu.orientation_covariance = np.r_[1e-3, np.zeros(7), 2e-3]
    assert imu_sample(1.0, imu).yaw == pytest.approx(0.6) and imu_sample(1.0, imu).yaw_var == 2e-3
    imu.angular_velocity_covariance = np.r_[-1.0, np.zeros(8)]
    imu.orientation_covariance = np.r_[-1.0, np.zeros(8)]
    with pytest.raises(DataError, match="neither an orientation nor an angular velocity"):
        imu_sample(1.0, imu)


def test_quaternion_yaw():
    rng = np.random.default_rng(0)
    for yaw in rng.uniform(-np.pi, np.pi, 20):
        s = rng.uniform(0.2, 3.0)  # any scale: the quaternion is normalised first
        q = NS(x=0.0, y=0.0, z=s * np.sin(yaw / 2), w=s * np.cos(yaw / 2))
        assert yaw_from_quaternion(q) == pytest.approx(yaw, abs=1e-12)
    # roll and pitch do not change the yaw of a z-y-x rotation
    r, p, y = 0.2, -0.3, 1.1
    cr, sr, cp, sp, cy, sy = np.cos(r / 2), np.sin(r / 2), np.cos(p / 2), np.sin(p / 2), np.cos(y / 2), np.sin(y / 2)
    q = NS(x=sr * cp * cy - cr * sp * sy, y=cr * sp * cy + sr * cp * sy, z=cr * cp * sy - sr * sp * cy,
           w=cr * cp * cy + sr * sp * sy)
    assert yaw_from_quaternion(q) == pytest.approx(y, abs=1e-12)
    with pytest.raises(DataError, match="no direction"):
        yaw_from_quaternion(NS(x=0, y=0, z=0, w=0))


def test_pointcloud2_layouts():
    pts = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, np.nan, 9.0], [10.0, 11.0, 12.0]])
    # an organised 2x2 cloud of float64 z-y-x fields behind an intensity, rows padded by 5 bytes
    dtype = np.dtype({"names": ["i", "z", "y", "x"], "formats": ["<f4", "<f8", "<f8", "<f8"],
                      "offsets": [0, 4, 12, 20], "itemsize": 32})
    rec = np.zeros(4, dtype)
    rec["x"], rec["y"], rec["z"] = pts.T
    rows = rec.view(np.uint8).reshape(2, 64)
    data = np.concatenate([rows, np.full((2, 5), 255, np.uint8)], axis=1).ravel()
    fields = [NS(name=n, offset=o, datatype=d, count=1) for n, o, d in
              (("intensity", 0, 7), ("z", 4, 8), ("y", 12, 8), ("x", 20, 8))]
    msg = NS(fields=fields, is_bigendian=False, width=2, height=2, point_step=32, row_step=69, data=data)
    np.testing.assert_array_equal(points_from_pointcloud2(1.0, msg).xyz, pts[[0, 1, 3]])
    with pytest.raises(DataError, match=r"lacks field\(s\) z"):
        points_from_pointcloud2(1.0, NS(**{**vars(msg), "fields": fields[:1] + fields[2:]}))
    with pytest.raises(DataError, match="layout does not fit"):
        points_from_pointcloud2(1.0, NS(**{**vars(msg), "data": data[:-10]}))


def test_converter_refuses_a_type_its_role_does_not_take():
    assert Converter("velocity", "nav_msgs/Odometry").msgtype == "nav_msgs/msg/Odometry"  # ROS 1 spelling
    with pytest.raises(DataError, match="imu takes sensor_msgs/msg/Imu"):
        Converter("imu", "sensor_msgs/msg/LaserScan")
    with pytest.raises(DataError, match="ImuSample at t=1.0: yaw_var -1.0"):
        ImuSample(1.0, 0.1, -1.0, None, None)


# --- the writer --------------------------------------------------------------------------


def test_split_stamp():
    assert split_stamp(0.1) == (0, 100_000_000)
    assert split_stamp(T0 + 0.1) == (1_700_000_000, 99_999_905)  # that float's value, to the nanosecond
    assert split_stamp(12.9999999999) == (13, 0)
    for bad in (-1.0, np.nan, np.inf):
        with pytest.raises(BagError, match="finite and >= 0"):
            split_stamp(bad)


def test_write_bag_refuses_bad_targets(tmp_path, bags):
    topics = {"/imu": imus([T0], yaw=[0.0])}
    for path, fmt, what in ((bags["ros1"], "ros1", "exists already"), (tmp_path / "x.db3", "ros1", r"named \*\.bag"),
                            (tmp_path / "x", "zip", "unknown bag format 'zip'"),
                            (tmp_path / "no" / "x.bag", "ros1", "no folder")):
        with pytest.raises(BagError, match=what):
            write_bag(path, fmt, topics)
    with pytest.raises(BagError, match=r"shape \(2,\), expected \(\) or \(1,\)"):
        imus([T0], yaw=[0.0, 1.0])
    assert not (tmp_path / "x").exists()


def test_importing_the_package_does_not_import_rosbags():
    code = "import sys, linegraph.sources.bags; print(any(m.startswith('rosbags') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_bag_info_command(bags, tmp_path, capsys):
    from linegraph.apps.cli import main

    assert main(["bag-info", str(bags["mcap"])]) == 0
    out = capsys.readouterr().out
    assert "/sonar/scan" in out and "sensor_msgs/msg/LaserScan" in out
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 40)
    assert main(["bag-info", str(broken)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "broken.bag" in err and "Traceback" not in err
