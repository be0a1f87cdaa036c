"""OnlineSlam with a [ptu]: the PTU's JointState comes in like any message, and ptu_command()
gives the policy's command within the limits and rate; no [ptu], no command."""

from __future__ import annotations

import numpy as np
import pytest

from linegraph.attention.director import PtuCommand
from linegraph.sources.bags.messages import BodyVelocity, SonarFrame
from linegraph.sources.bags.write import joint_state_message
from linegraph.errors import DataError
from linegraph.geometry import compose
from linegraph.apps.online import OnlineSlam, message_time
from linegraph.sources.vehicle import TopicsConfig, VehicleConfig
from linegraph.sources.vehicle.config import PanTiltConfig

TOPICS = TopicsConfig(sonar="/sonar", velocity="/dvl")
#: a corridor: walls at y = +-6 m and an end wall at x = 40 m
WALLS = np.array([[[-10.0, 6.0], [50.0, 6.0]], [[-10.0, -6.0], [50.0, -6.0]], [[40.0, -6.0], [40.0, 6.0]]])


def _vehicle(**ptu) -> VehicleConfig:
    return VehicleConfig(topics=TOPICS, ptu=PanTiltConfig(**ptu))


def _scan(pose, pan, rng) -> SonarFrame:
    """A 120-deg, 20-m multibeam frame of WALLS from the sonar at ``pose`` turned by ``pan``."""
    x, y, psi = compose(pose, (0.0, 0.0, pan))
    bearings = np.deg2rad(np.arange(-60.0, 60.01, 1.0))
    ranges = np.full(bearings.size, np.inf)
    for (a, b) in WALLS:
        d = np.stack([np.cos(psi + bearings), np.sin(psi + bearings)], axis=1)
        e = b - a
        den = d[:, 0] * e[1] - d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = ((a[0] - x) * e[1] - (a[1] - y) * e[0]) / den
            s = ((a[0] - x) * d[:, 1] - (a[1] - y) * d[:, 0]) / den
        ok = (r > 0) & (s >= 0) & (s <= 1)
        ranges = np.where(ok & (r < ranges), r, ranges)
    keep = ranges < 20.0
    ranges = ranges[keep] + rng.normal(0.0, 0.01, keep.sum())
    return SonarFrame(float(pose[3]) if len(pose) > 3 else 0.0, bearings[keep], ranges, None,
                      float(np.deg2rad(1.0)), 20.0)


def _drive(slam: OnlineSlam, seconds: float = 30.0, pan_topic: str = "/ptu", joint: str = "pan", seed: int = 0):
    """Drive along the corridor at 0.5 m/s, a frame every second at the pan the simulated PTU
    reached (it obeys each command at once within its rate); the commands taken."""
    rng = np.random.default_rng(seed)
    pan, commands = 0.0, []
    for k in range(1, int(seconds * 10) + 1):
        t = k * 0.1
        slam.add_sample("velocity", BodyVelocity(t, np.array([0.5, 0.0, 0.0]), np.diag([1e-4, 1e-4, 1e-6])))
        if k % 10 == 0:
            if slam.ptu is not None:
                slam.add_message(pan_topic, joint_state_message(t, [joint], [pan]))
            frame = _scan((0.5 * t, 0.0, 0.0), pan, rng)
            slam.add_sample("sonar", SonarFrame(t, frame.bearings, frame.ranges, None, frame.beam_spacing, 20.0))
        cmd = slam.ptu_command()
        if cmd is not None:
            commands.append(cmd)
            rate = cmd.rate * 0.1
            pan = float(pan + np.clip(cmd.pan - pan, -rate, rate))
    return commands


def test_no_ptu_configured_gives_no_command():
    slam = OnlineSlam(VehicleConfig(topics=TOPICS), "dr")
    assert slam.ptu is None
    assert _drive(slam, 5.0) == []
    assert slam.ptu_command() is None


@pytest.mark.parametrize("policy", ["FWD", "P2", "P3", "A2", "IG"])
def test_commands_stay_within_the_limits_and_the_rate(policy):
    limits, rate = (-90.0, 60.0), 20.0
    slam = OnlineSlam(_vehicle(topic="/ptu", joint="pan", policy=policy, pan_limits_deg=limits, rate_deg=rate,
                               command_period=0.5), "isam2")
    commands = _drive(slam, 20.0)
    assert len(commands) >= 20  # one a keyframe at least, more at the command period
    pans = np.array([c.pan for c in commands])
    assert np.all(pans >= np.deg2rad(limits[0]) - 1e-12) and np.all(pans <= np.deg2rad(limits[1]) + 1e-12)
    assert all(c.rate <= np.deg2rad(rate) + 1e-12 and c.joint == "pan" for c in commands)
    assert all(b.t >= a.t for a, b in zip(commands, commands[1:]))
    if policy in ("FWD", "P2"):  # straight ahead along the corridor
        assert np.allclose(pans, 0.0)
    if policy == "P3":
        assert np.ptp(pans) > np.deg2rad(60.0)  # it sweeps


def test_the_newest_command_is_taken_once():
    slam = OnlineSlam(_vehicle(topic="/ptu", policy="P3", command_period=0.1), "dr")
    _drive(slam, 3.0)
    slam.add_sample("velocity", BodyVelocity(3.1, np.array([0.5, 0.0, 0.0])))
    slam.add_sample("velocity", BodyVelocity(3.2, np.array([0.5, 0.0, 0.0])))
    cmd = slam.ptu_command()
    assert cmd is not None and cmd.t == pytest.approx(3.2)
    assert slam.ptu_command() is None


def test_a_joint_state_without_the_pan_joint_names_the_topic():
    slam = OnlineSlam(_vehicle(topic="/ptu", joint="ptu_pan"), "dr")
    with pytest.raises(DataError) as err:
        slam.add_message("/ptu", joint_state_message(0.1, ["tilt"], [0.2]))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("topic '/ptu':") and "ptu_pan" in msg and "tilt" in msg


def test_the_reached_pan_turns_the_sonar_mounting():
    """A frame at pan 90 deg looks along +y: its lines lie where the walls are in the map."""
    slam = OnlineSlam(_vehicle(topic="/ptu", policy="FWD"), "dr")
    rng = np.random.default_rng(1)
    for k in range(1, 11):
        slam.add_sample("velocity", BodyVelocity(k * 0.1, np.zeros(3)))
    slam.add_message("/ptu", joint_state_message(1.0, ["pan"], [np.pi / 2]))
    f = _scan((0.0, 0.0, 0.0), np.pi / 2, rng)
    slam.add_sample("sonar", SonarFrame(1.0, f.bearings, f.ranges, None, f.beam_spacing, 20.0))
    slam.add_sample("velocity", BodyVelocity(1.1, np.zeros(3)))
    scan = [e for e in slam.events if hasattr(e, "lines")][-1]
    assert slam.source.sonar.pan == pytest.approx(np.pi / 2)
    # the wall at y = +6 m, seen by a sonar turned left, is the vehicle-frame line y = 6
    # (rho 6, theta 90 deg), not x = 6 as an unturned mounting would put it
    z = np.array([o.z for o in scan.lines])
    assert np.any((np.abs(z[:, 0] - 6.0) < 0.2) & (np.abs(z[:, 1] - np.pi / 2) < 0.05)), z


def test_a_command_is_a_joint_state_message():
    m = PtuCommand(12.25, "pan", 0.5, 0.3).to_joint_state()
    assert m.__msgtype__ == "sensor_msgs/msg/JointState" and message_time(m) == 12.25
    assert list(m.name) == ["pan"] and list(m.position) == [0.5] and list(m.velocity) == [0.3] and len(m.effort) == 0
    with pytest.raises(DataError):
        PtuCommand(0.0, "", 0.0, 0.1)


def test_the_held_motion_turns_with_the_gyro_when_the_dvl_reports_no_rotation():
    """A vehicle turning in place at 0.2 rad/s whose DVL publishes 0 as the twist's angular z (a
    DVL measures translation): P1 holds the map's +x, so each keyframe's command is the heading
    expected at the next frame, -0.2 (t + 1), which only the IMU's yaw rate gives."""
    from linegraph.sources.bags.messages import ImuSample

    rate = 0.2
    vehicle = VehicleConfig(topics=TopicsConfig(sonar="/sonar", velocity="/dvl", imu="/imu"),
                            ptu=PanTiltConfig(topic="/ptu", policy="P1", resolution_deg=0.5, command_period=100.0))
    slam = OnlineSlam(vehicle, "dr")
    rng = np.random.default_rng(3)
    commands = []
    for k in range(0, 61):
        t = round(k * 0.1, 9)
        slam.add_sample("imu", ImuSample(t, None, None, rate, 1e-6))
        if k and k % 10 == 0:
            f = _scan((0.0, 0.0, rate * t), 0.0, rng)
            slam.add_sample("sonar", SonarFrame(t, f.bearings, f.ranges, None, f.beam_spacing, 30.0))
        slam.add_sample("velocity", BodyVelocity(t, np.zeros(3), np.diag([1e-4, 1e-4, 1e-6])))
        cmd = slam.ptu_command()
        if cmd is not None:
            commands.append(cmd)
    assert len(commands) >= 4
    for c in commands:
        assert c.pan == pytest.approx(-rate * (c.t + 1.0), abs=np.deg2rad(1.0)), (c.t, c.pan)


def _plan_message(t: float, rate: float, start_turn: float):
    """A plan from ``t``: 3 s ahead at 0.5-s stamps, still until ``start_turn`` and then turning in
    place at ``rate`` (a planner's own frame: only the relative motion counts)."""
    from linegraph.sources.bags.write import messages, paths

    times = t + 0.5 * np.arange(7)
    psi = rate * np.clip(times - start_turn, 0.0, None) + 1.0
    return messages(paths([t], [(times, np.column_stack([np.full(7, 20.0), np.full(7, -5.0), psi]))]))[0]


@pytest.mark.parametrize("with_plan", [True, False])
def test_the_lookahead_follows_the_autopilot_plan(with_plan):
    """A vehicle at rest whose autopilot is about to turn it in place at 0.3 rad/s from t = 3 s.
    P1 holds the map's +x, so the command at each keyframe is minus the heading expected at the
    next frame: along the plan the keyframe at 3 s commands -0.3 (the turn not begun yet),
    while the held velocity (at rest) commands 0 there. Topics outside [topics]: the plan's."""
    vehicle = VehicleConfig(topics=TOPICS, ptu=PanTiltConfig(topic="/ptu", policy="P1", command_period=100.0,
                                                            plan_topic="/plan" if with_plan else ""))
    slam = OnlineSlam(vehicle, "dr")
    assert ("/plan" in slam.topics) == with_plan
    rng, commands = np.random.default_rng(4), {}
    for k in range(0, 41):
        t = round(k * 0.1, 9)
        if with_plan and k % 5 == 0:
            slam.add_message("/plan", _plan_message(t, 0.3, 3.0))
        if k and k % 10 == 0:
            f = _scan((0.0, 0.0, 0.0), 0.0, rng)
            slam.add_sample("sonar", SonarFrame(t, f.bearings, f.ranges, None, f.beam_spacing, 30.0))
        slam.add_sample("velocity", BodyVelocity(t, np.zeros(3), np.diag([1e-4, 1e-4, 1e-6])))
        cmd = slam.ptu_command()
        if cmd is not None:
            commands[round(cmd.t, 6)] = cmd.pan
    # P1 points on its own 2-deg grid
    assert commands[3.0] == pytest.approx(-0.3 if with_plan else 0.0, abs=np.deg2rad(1.0))
    assert commands[2.0] == pytest.approx(0.0, abs=np.deg2rad(1.0))


def test_a_plan_without_times_is_refused_naming_the_topic():
    from linegraph.sources.bags.write import messages, paths

    slam = OnlineSlam(VehicleConfig(topics=TOPICS, ptu=PanTiltConfig(topic="/ptu", plan_topic="/plan")), "dr")
    unstamped = messages(paths([1.0], [(np.zeros(3), np.zeros((3, 3)))]))[0]
    with pytest.raises(DataError, match="'/plan'.*strictly increasing"):
        slam.add_message("/plan", unstamped)
    with pytest.raises(DataError, match="plan sample must be a PlanSample"):
        slam.add_sample("plan", BodyVelocity(1.0, np.zeros(3), None))
