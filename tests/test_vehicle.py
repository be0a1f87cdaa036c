"""The vehicle layer on constructed samples: thresholds measured on a frame, the mounting, the
controls and compass headings, MSIS sectors with motion compensation, point clouds, and the
stamp-ordering buffer."""

import math

import numpy as np
import pytest

from linegraph.sources.bags.messages import BodyVelocity, ImuSample, PanSample, SonarFrame, SonarPing, SonarPoints
from linegraph.errors import DataError
from linegraph.frontend.scan import frame_thresholds, frame_to_scan
from linegraph.geometry import wrap_angle
from linegraph.stream import Control, Heading, LineScan
from linegraph.sources.vehicle import NavigationConfig, SonarConfig, VehicleConfig, VehicleEvents
from linegraph.sources.vehicle.navigation import Navigator
from linegraph.sources.vehicle.sonar import SonarFrontend


def _wall_frame(distance=20.0, sigma=0.05, beams=256, fov=np.deg2rad(130), seed=0):
    """A frame of a straight wall ``x = distance`` in the sonar frame: bearings and noisy ranges."""
    rng = np.random.default_rng(seed)
    b = np.linspace(-fov / 2, fov / 2, beams)
    keep = np.abs(b) < np.deg2rad(50)  # the wall subtends +-50 deg
    r = distance / np.cos(b[keep]) + rng.normal(0, sigma, keep.sum())
    return b[keep], r


@pytest.mark.parametrize("sigma", [0.01, 0.05, 0.10])
def test_frame_thresholds_measure_the_noise(sigma):
    b, r = _wall_frame(sigma=sigma)
    th = frame_thresholds(b, r)
    # the noise across the wall is sigma cos(incidence); the median over +-50 deg is ~0.9 sigma
    assert 0.6 * sigma < th.noise < 1.2 * sigma
    assert th.split_threshold == pytest.approx(max(0.05, 4 * th.noise))
    assert th.max_gap >= 3 * th.spacing


def test_a_30m_frame_gives_its_wall_with_measured_thresholds_and_not_with_the_10m_defaults():
    b, r = _wall_frame(distance=25.0, sigma=0.05)
    wall = 2 * 25.0 * np.tan(np.deg2rad(50))  # 59.6 m seen
    auto = frame_to_scan(0.0, b, r, **frame_thresholds(b, r).params())
    assert sum(ln.segment.length for ln in auto.lines) > 0.8 * wall
    for ln in auto.lines:
        assert ln.z == pytest.approx([25.0, 0.0], abs=0.2)
    fixed = frame_to_scan(0.0, b, r)  # the 10-m, 1-cm defaults break the wall into nothing usable
    assert sum(ln.segment.length for ln in fixed.lines) < 0.2 * wall


def test_frame_to_scan_applies_the_mounting():
    b, r = _wall_frame(distance=10.0, sigma=0.0)
    scan = frame_to_scan(1.0, b, r, mount=(0.5, 0.2, np.pi / 2), **frame_thresholds(b, r).params())
    (line,) = scan.lines
    # the wall x_s = 10 of a sonar looking to port from (0.5, 0.2) is y_v = 10.2
    assert line.z == pytest.approx([10.2, np.pi / 2], abs=1e-6)


def _imu(t, yaw=None, rate=None, yaw_var=None, rate_var=None):
    return ImuSample(t, yaw, yaw_var, rate, rate_var)


def test_controls_take_the_gyros_mean_rate_over_the_interval():
    nav = Navigator()  # samples in time order, as VehicleEvents hands them over
    nav.imu(_imu(0.0, rate=0.0, rate_var=1e-6))
    assert nav.velocity(BodyVelocity(0.0, np.array([1.0, 0.0, 0.0]))) is None
    for k in range(1, 11):  # the rate ramps from 0 to 0.1 rad/s over 1 s
        nav.imu(_imu(0.1 * k, rate=0.01 * k, rate_var=1e-6))
    ctrl = nav.velocity(BodyVelocity(1.0, np.array([1.0, 0.0, 0.0]), np.diag([1e-6, 1e-6, 1.0])))
    assert isinstance(ctrl, Control) and ctrl.dt == pytest.approx(1.0)
    assert ctrl.u[2] == pytest.approx(0.05, abs=1e-12)  # the trapezoid mean of the ramp
    # the stated 1 mm/s is floored; the yaw rate's sigma is the gyro's (floored), not the DVL's 1 rad/s
    assert np.sqrt(np.diag(ctrl.Q)) == pytest.approx([0.02, 0.02, 0.002])


def test_an_optimistic_compass_is_widened_by_its_disagreement_with_the_gyro():
    cfg = NavigationConfig(heading_interval=10.0, compass_bias_deg=1.0)
    nav = Navigator(cfg)
    t = np.arange(0, 300, 0.5)
    bias = np.deg2rad(6.0) * np.sin(2 * np.pi * t / 300)  # wanders +-6 deg, claims 1 deg
    for ti, b in zip(t, bias):
        nav.imu(_imu(ti, yaw=float(wrap_angle(0.3 + b)), rate=0.0, yaw_var=np.deg2rad(1.0) ** 2, rate_var=1e-8))
    h = nav.heading(300.0)
    assert isinstance(h, Heading)
    assert h.sigma > np.deg2rad(4.0)  # ~ sqrt(1 + 4.2^2) deg: the spread of a 6-deg sinusoid
    assert nav.heading(305.0) is None  # at most one per heading_interval
    nav.imu(_imu(310.0, yaw=0.3, rate=0.0, yaw_var=np.deg2rad(1.0) ** 2))
    assert nav.heading(310.0) is not None


def test_a_quiet_compass_gives_no_heading():
    nav = Navigator()
    nav.imu(_imu(0.0, yaw=0.1, rate=0.0))
    nav.imu(_imu(20.0, rate=0.0))
    assert nav.heading(20.0) is None  # the last yaw is older than navigation.max_gap


def _ping(t, bearing, wall_range):
    bins = np.arange(0.1, 30.0, 0.1)
    echo = 0.05 + np.exp(-0.5 * ((bins - wall_range) / 0.15) ** 2)
    return SonarPing(t, bearing, bins, echo, 30.0)


def test_msis_sector_is_motion_compensated_to_its_last_ping():
    """A vehicle moving at 1 m/s along x past a wall y = 10 (parallel to its track): the pings'
    points, compensated to the last ping, lie on one line y = 10 in that ping's frame."""
    v = 1.0
    frontend = SonarFrontend(SonarConfig(sector_deg=150.0), lambda t: np.column_stack([v * t, 0 * t, 0 * t]))
    scan = None
    bearings = np.deg2rad(np.arange(10.0, 171.0, 1.8))
    for k, b in enumerate(bearings):
        t = 0.05 * k
        scan = frontend.ping(_ping(t, b, 10.0 / np.sin(b))) or scan
    assert isinstance(scan, LineScan) and len(scan.lines) >= 1
    z = scan.lines[0].z
    assert z == pytest.approx([10.0, np.pi / 2], abs=0.05)
    params = frontend.msis_params()
    assert params.sigma_rho_min == pytest.approx(0.1) and params.sigma_theta_min_deg == pytest.approx(1.8)


def test_a_ping_into_open_water_gives_no_return():
    frontend = SonarFrontend(SonarConfig(), lambda t: np.zeros((len(t), 3)))
    rng = np.random.default_rng(0)
    bins = np.arange(0.1, 30.0, 0.1)
    assert len(frontend._ping_points(SonarPing(0.0, 0.0, bins, rng.uniform(0, 0.2, bins.size), 30.0))) == 0
    assert len(frontend._ping_points(_ping(0.0, 0.0, 12.0))) >= 1


def test_a_point_cloud_of_a_wall_gives_its_line():
    frontend = SonarFrontend(SonarConfig(x=1.0), lambda t: np.zeros((len(t), 3)))
    y = np.linspace(-10, 10, 400)
    xyz = np.column_stack([np.full_like(y, 8.0), y, np.zeros_like(y)])
    (line,) = frontend.points(SonarPoints(0.0, xyz)).lines
    assert line.z == pytest.approx([9.0, 0.0], abs=0.02)


def _events(roles=("velocity", "imu", "sonar")):
    cfg = VehicleConfig(navigation=NavigationConfig(use_compass=False), sonar=SonarConfig(keyframe_interval=0.0))
    return VehicleEvents(cfg, roles=roles)


def test_samples_arriving_out_of_stamp_order_come_out_in_time_order():
    ev = _events()
    b, r = _wall_frame(distance=5.0, sigma=0.0)
    out = []
    out += ev.push("imu", _imu(0.0, rate=0.0))
    out += ev.push("velocity", BodyVelocity(0.0, np.array([0.5, 0, 0])))
    out += ev.push("velocity", BodyVelocity(0.2, np.array([0.5, 0, 0])))
    out += ev.push("imu", _imu(0.3, rate=0.0))
    out += ev.push("velocity", BodyVelocity(0.4, np.array([0.5, 0, 0])))
    assert out == []  # no sonar yet: the watermark waits for it
    out += ev.push("sonar", SonarFrame(0.1, b, r))  # stamped before velocity samples already in
    out += ev.finish()
    times = [e.t for e in out]
    # the first velocity sample opens the odometry; the frame at 0.1 s waited for the IMU and the
    # velocity to pass its stamp, and comes out between the controls ending at 0.0 and 0.2 s
    assert times == sorted(times) == [0.1, 0.2, 0.4]
    assert [type(e).__name__ for e in out] == ["LineScan", "Control", "Control"]


def test_stamps_that_go_back_or_arrive_too_late_are_refused():
    ev = _events()
    ev.push("velocity", BodyVelocity(1.0, np.array([0.5, 0, 0])))
    with pytest.raises(DataError, match="velocity stamps go back"):
        ev.push("velocity", BodyVelocity(0.5, np.array([0.5, 0, 0])))
    ev.push("imu", _imu(2.0, rate=0.0))
    ev.push("sonar", SonarFrame(2.0, *_wall_frame(distance=5.0, sigma=0.0)))
    ev.push("velocity", BodyVelocity(3.0, np.array([0.5, 0, 0])))  # releases up to 2.0
    with pytest.raises(DataError, match="pan sample at 1.500000 s arrived after events up to 2.000000 s"):
        ev.push("pan", PanSample(1.5, 0.2))


def test_sonar_before_any_odometry_is_counted_and_left_out():
    ev = _events()
    ev.push("imu", _imu(0.0, rate=0.0))
    ev.push("sonar", SonarFrame(0.0, *_wall_frame(distance=5.0, sigma=0.0)))
    ev.push("velocity", BodyVelocity(0.1, np.array([0.5, 0, 0])))
    assert ev.finish() == [] and ev.early_sonar == 1
    assert math.isclose(ev.initial_yaw, 0.0)


def test_the_pan_of_a_pan_tilt_unit_turns_the_sonar_about_its_mounting():
    ev = _events(roles=("velocity", "imu", "sonar", "pan"))
    b, r = _wall_frame(distance=6.0, sigma=0.0)
    ev.push("imu", _imu(0.0, rate=0.0))
    ev.push("velocity", BodyVelocity(0.0, np.array([0.0, 0, 0])))
    ev.push("pan", PanSample(0.0, np.pi / 2))  # the head looks to port
    ev.push("sonar", SonarFrame(0.5, b, r))
    ev.push("velocity", BodyVelocity(1.0, np.array([0.0, 0, 0])))
    scans = [e for e in ev.finish() if isinstance(e, LineScan)]
    assert scans[0].lines[0].z == pytest.approx([6.0, np.pi / 2], abs=1e-6)
