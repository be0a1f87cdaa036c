"""The ROS node's middleware-free parts: the intake's drop rule, the output messages, the core
fed a bag's raw ROS 1 messages as the rospy adapter feeds them, and the one-line error without rospy."""

import json
import math
import os
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from linegraph.estimation.backends.base import PoseBelief
from linegraph.sources.bags._rosbags import typestore
from linegraph.apps.cli import main
from linegraph.config import from_dict
from linegraph.errors import ConfigError
from linegraph.apps.jobs.run import RunConfig, run_bag
from linegraph.apps.ros import rospy_node
from linegraph.apps.ros.config import RosConfig
from linegraph.apps.ros.core import NodeCore, RejectedMessageWarning, SilentTopicWarning
from linegraph.apps.ros.intake import Intake, SonarDropWarning
from linegraph.apps.ros.messages import WallMarkers, make, pose_message
from linegraph.sources.sim.harbour_bag import TOPICS, HarbourBagConfig, minimal_config_toml, write_harbour_bag
from linegraph.stream import Estimate, Landmark

SECONDS = 30.0  # of the harbour survey: 150 sonar frames, about ten keyframes


@pytest.fixture(scope="module")
def short_bag(tmp_path_factory):
    cut = tuple((role, SECONDS, math.inf) for role in TOPICS)
    return write_harbour_bag(tmp_path_factory.mktemp("bag") / "h.bag", "ros1", HarbourBagConfig(seed=3, outages=cut))


def _raw_messages(bag):
    """(topic, (type, ROS 1 bytes)) in bag order: what rospy's AnyMsg subscriptions deliver."""
    from rosbags.rosbag1 import Reader

    with Reader(bag) as r:
        return [(c.topic, (c.msgtype, bytes(raw))) for c, _, raw in r.messages()]


def _core(out: list, ptu: dict | None = None, **ros):
    store = typestore(True)
    cfg = from_dict(RosConfig, {**tomllib.loads(minimal_config_toml()), "ros": ros, **({"ptu": ptu} if ptu else {})})
    return NodeCore(cfg, store, lambda topic, raw: (store.deserialize_ros1(raw[1], raw[0]), raw[0]),
                    lambda name, msg: out.append((name, msg)))


def test_intake_drops_the_oldest_sonar_frames_only_and_warns_once():
    q = Intake({"/sonar"}, sonar_queue=3)
    with pytest.warns(SonarDropWarning, match="ros.sonar_queue = 3") as caught:
        for k in range(6):
            q.put("/sonar", ("s", k))
            q.put("/dvl", ("d", k))
    assert len(caught) == 1
    assert q.dropped == {"/sonar": 3} and q.waiting == 9
    q.close()
    q.put("/dvl", ("d", 99))  # after close: ignored
    got = []
    while (item := q.get()) is not None:
        got.append(item[1])
    # every DVL message, the three newest sonar frames, in arrival order
    assert got == [("d", 0), ("d", 1), ("d", 2), ("s", 3), ("d", 3), ("s", 4), ("d", 4), ("s", 5), ("d", 5)]


def test_pose_covariance_sits_at_rep103_indices():
    cov = np.array([[1.0, 0.1, 0.2], [0.1, 2.0, 0.3], [0.2, 0.3, 3.0]])
    m = pose_message(typestore(True), 1700000000.25, PoseBelief(np.array([1.0, 2.0, 0.5]), cov))
    c = np.asarray(m.pose.covariance).reshape(6, 6)
    assert c[0, 0] == 1 and c[1, 1] == 2 and c[5, 5] == 3 and c[0, 5] == 0.2 and c[1, 5] == 0.3
    assert c[2, 2] == c[3, 3] == c[4, 4] == 0
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (1700000000, 250_000_000, "map")
    assert math.isclose(2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w), 0.5)


@pytest.mark.parametrize("ros1", [True, False])
def test_walls_keep_their_id_and_removed_ones_are_deleted(ros1):
    store = typestore(ros1)
    walls = WallMarkers(store)

    def est(ids):
        return Estimate(np.array([0.0]), np.zeros((1, 3)), np.eye(3),
                        [Landmark(i, np.array([1.0 + i, 0.1]), np.eye(2) * 0.01, np.array([[0.0, i], [2.0, i]]))
                         for i in ids])

    first = walls.message(est([3, 7]), 5.0)
    marker = store.types["visualization_msgs/msg/Marker"]
    assert [(m.ns, m.id, m.type, m.action) for m in first.markers] == [("walls", 3, marker.LINE_LIST, marker.ADD),
                                                                        ("walls", 7, marker.LINE_LIST, marker.ADD)]
    assert [(p.x, p.y) for p in first.markers[1].points] == [(0.0, 7.0), (2.0, 7.0)]
    second = walls.message(est([3]), 6.0)  # landmark 7 merged away
    assert [(m.id, m.action) for m in second.markers] == [(3, marker.ADD), (7, marker.DELETE)]
    # the messages serialise in the store's own wire format, as an adapter sends them
    (store.serialize_ros1 if ros1 else store.serialize_cdr)(second, second.__msgtype__)


def test_make_fills_each_store_own_fields():
    assert make(typestore(True), "std_msgs/msg/Header").seq == 0  # ROS 1's Header has seq
    assert not hasattr(make(typestore(False), "std_msgs/msg/Header"), "seq")


def test_core_gives_run_online_trajectory_and_publishes_each_keyframe(short_bag, tmp_path):
    out = []
    core = _core(out)
    for topic, raw in _raw_messages(short_bag):
        core.step(topic, raw)  # the worker's step, in arrival order
    job = core.finish(tmp_path / "node", plot=False)
    cfg = from_dict(RunConfig, tomllib.loads(minimal_config_toml()))
    ref = run_bag(cfg, short_bag, tmp_path / "run", plot=False, progress=False, online=True)
    np.testing.assert_array_equal(job.run.estimate.poses, ref.run.estimate.poses)
    poses = [m for name, m in out if name == "pose"]
    assert len(poses) == len(job.run.online_times) > 5
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in poses]
    np.testing.assert_allclose(stamps, job.run.online_times, atol=1e-6)  # the keyframes' own times
    walls = [m for name, m in out if name == "walls"]
    assert walls and len(walls[-1].markers) == len(job.run.estimate.landmarks) > 0
    m = json.loads((tmp_path / "node" / "metrics.json").read_text())
    assert m["sonar_frames_dropped"] == 0 and m["storage"] == "ROS live" and m["messages_rejected"] == {}


def test_a_configured_ptu_gets_joint_state_commands_within_its_limits(short_bag, tmp_path):
    out = []
    core = _core(out, ptu={"topic": "/ptu/joint_states", "joint": "pan", "pan_limits_deg": [-60.0, 60.0],
                           "rate_deg": 20.0, "policy": "IG"})
    with pytest.warns(SilentTopicWarning, match="/ptu/joint_states"):  # the bag has no joint states
        for topic, raw in _raw_messages(short_bag):
            core.step(topic, raw)
    core.finish(tmp_path / "node", plot=False)
    cmds = [m for name, m in out if name == "ptu_command"]
    assert len(cmds) >= 5  # after keyframes and every command period
    for m in cmds:
        assert list(m.name) == ["pan"] and len(m.position) == 1 and len(m.velocity) == 1 and len(m.effort) == 0
        assert abs(m.position[0]) <= math.radians(60.0) + 1e-12 and m.velocity[0] == pytest.approx(math.radians(20.0))
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in cmds]
    assert stamps == sorted(stamps) and not any(name == "ptu_command" for name, _ in _no_ptu_run(short_bag))


def test_the_node_subscribes_to_the_autopilot_plan_and_feeds_it_to_the_lookahead():
    from linegraph.sources.bags.write import messages, paths

    core = _core([], ptu={"topic": "/ptu/joint_states", "policy": "P1", "plan_topic": "/autopilot/plan"})
    assert "/autopilot/plan" in core.topics and "/ptu/joint_states" in core.topics
    assert "/autopilot/plan" not in _core([], ptu={"topic": "/ptu/joint_states"}).topics
    plan = messages(paths([5.0], [(5.0 + np.arange(4.0), np.zeros((4, 3)))]), ros1=True)[0]
    raw = (plan.__msgtype__, bytes(typestore(True).serialize_ros1(plan, plan.__msgtype__)))
    core.step("/autopilot/plan", raw)
    assert core.slam.ptu.plan is not None and core.slam.ptu.plan.times[0] == 5.0


def _no_ptu_run(bag) -> list:
    out = []
    core = _core(out)
    for topic, raw in _raw_messages(bag)[:400]:
        core.step(topic, raw)
    return out


def test_core_counts_dropped_frames_and_survives_a_repeated_message(short_bag, tmp_path):
    out = []
    core = _core(out, sonar_queue=20)
    msgs = _raw_messages(short_bag)
    imu = [raw for topic, raw in msgs if topic == TOPICS["imu"]]
    sonar = sum(topic == TOPICS["sonar"] for topic, _ in msgs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for k, (topic, raw) in enumerate(msgs):  # all queued before the worker starts: it is "behind"
            core.put(topic, raw)
            if k in (600, 900):
                core.put(TOPICS["imu"], imu[3])  # an old IMU message, repeated
        core.start()
        job = core.finish(tmp_path / "node", plot=False)
    kinds = [type(w.message) for w in caught]
    assert kinds.count(SonarDropWarning) == 1 and kinds.count(RejectedMessageWarning) == 1
    m = json.loads((tmp_path / "node" / "metrics.json").read_text())
    assert m["sonar_frames_dropped"] == sonar - 20 and m["messages_rejected"] == {TOPICS["imu"]: 2}
    assert m["messages_received"][TOPICS["imu"]] == len(imu) + 2  # no navigation message dropped
    assert job.metrics["keyframes"] >= 1


def test_a_topic_that_falls_silent_is_warned_once_and_listed_in_diagnostics(short_bag, tmp_path):
    out = []
    core = _core(out)
    t_stop = 1_700_000_010.0  # the DVL dies 10 s in; IMU, sonar and truth go on
    msgs = [(topic, raw) for topic, raw in _raw_messages(short_bag)
            if not (topic == TOPICS["velocity"] and _stamp(raw) >= t_stop)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for topic, raw in msgs:
            core.step(topic, raw)
    silent = [str(w.message) for w in caught if isinstance(w.message, SilentTopicWarning)]
    assert len(silent) == 1 and TOPICS["velocity"] in silent[0]
    last = [m for name, m in out if name == "diagnostics"][-1]
    values = {kv.key: kv.value for kv in last.status[0].values}
    assert values["silent_topics"] == TOPICS["velocity"] and last.status[0].level == 1


def _stamp(raw) -> float:
    msg = typestore(True).deserialize_ros1(raw[1], raw[0])
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def test_ros_settings_are_checked():
    with pytest.raises(ConfigError, match="ros.sonar_queue"):
        from_dict(RosConfig, {"ros": {"sonar_queue": 0}})
    with pytest.raises(ConfigError, match="header stamps"):
        RosConfig(stamp="receive")


def test_without_rospy_one_line_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rospy", None)  # import rospy raises ImportError
    monkeypatch.setattr(rospy_node, "DIST_PACKAGES", str(tmp_path / "no-such-folder"))
    toml = tmp_path / "vehicle.toml"
    toml.write_text(minimal_config_toml())
    assert main(["ros", "--config", str(toml), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "apt-get install ros-core python3-rospy" in err


def test_rospy_is_imported_only_by_the_ros_command():
    code = ("import sys, linegraph.apps.cli, linegraph.apps.ros.core, linegraph.apps.ros.rospy_node, linegraph.apps.jobs.run\n"
            "assert 'rospy' not in sys.modules and '/usr/lib/python3/dist-packages' not in sys.path")
    env = {"PYTHONPATH": str(Path(__file__).resolve().parents[1]), "PATH": "/usr/bin:/bin"}
    assert subprocess.run([sys.executable, "-c", code], env=env, check=False).returncode == 0


def test_ros_is_installed_where_ci_requires_it():
    """.ci/run installs ROS 1 and sets LINEGRAPH_REQUIRE_ROS=1, so the real-roscore test cannot
    pass there by being skipped."""
    if os.environ.get("LINEGRAPH_REQUIRE_ROS") != "1":
        pytest.skip("LINEGRAPH_REQUIRE_ROS is not 1 (set by .ci/run after scripts/install_ros.sh)")
    from tests.test_ros_node import _ros_missing

    assert _ros_missing() == ""
