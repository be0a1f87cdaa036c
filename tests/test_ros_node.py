"""``linegraph ros`` on real ROS 1 middleware: roscore, ``rosbag play`` of a simulated bag at five
times real time, the node as a subprocess of the package's own Python, a listener on
/linegraph/walls, /path and /pose, SIGINT, and the run folder against ``linegraph run --online``.

Skipped unless Debian's ROS 1 is installed (``bash scripts/install_ros.sh``). Each test run starts
its own roscore on a free port, so runs in parallel do not meet.
"""

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from linegraph.sources.bags import bag_info
from linegraph.config import from_dict
from linegraph.apps.jobs.run import RunConfig, run_bag
from linegraph.sources.sim.harbour_bag import TOPICS, HarbourBagConfig, minimal_config_toml, write_harbour_bag

DEBIAN_PYTHON = "/usr/bin/python3"
REPO = Path(__file__).resolve().parents[1]
SECONDS = 90.0  # of the harbour survey: 18 s of rosbag play at RATE
RATE = 5
#: m: the node's keyframe poses against run --online's. Each topic reaches the SLAM in its own
#: order and OnlineSlam waits for every stream to pass a sample's stamp, so message timing
#: cannot change the estimate; measured difference 0.0
TOLERANCE = 1e-6


def _ros_missing() -> str:
    for tool in ("roscore", "rosbag"):
        if shutil.which(tool) is None:
            return f"{tool} not on PATH (bash scripts/install_ros.sh installs ROS 1)"
    if not os.path.exists(DEBIAN_PYTHON) or subprocess.run(
            [DEBIAN_PYTHON, "-c", "import rospy, visualization_msgs.msg, nav_msgs.msg"],
            check=False, capture_output=True, env={"PATH": os.environ.get("PATH", "")}).returncode:
        return "Debian's rospy / message packages missing (bash scripts/install_ros.sh)"
    return ""


pytestmark = pytest.mark.skipif(bool(_ros_missing()), reason=_ros_missing() or "ROS 1 present")

#: run by Debian's python3: waits until the node subscribes, says "ready", counts what the
#: node publishes, and writes it as JSON on SIGINT
LISTENER = r"""
import json, signal, sys, time
import rosgraph, rospy
from nav_msgs.msg import Path
from visualization_msgs.msg import MarkerArray
from geometry_msgs.msg import PoseWithCovarianceStamped
got = {"walls": 0, "walls_markers": 0, "path": 0, "path_poses": 0, "pose": 0, "pose_frame": ""}
def walls(m): got.update(walls=got["walls"] + 1, walls_markers=sum(k.action == 0 for k in m.markers))
def path(m): got.update(path=got["path"] + 1, path_poses=len(m.poses))
def pose(m): got.update(pose=got["pose"] + 1, pose_frame=m.header.frame_id)
rospy.init_node("listener", disable_signals=True)
master = rosgraph.Master("/listener")
deadline = time.time() + 30
while time.time() < deadline:
    subs = dict(master.getSystemState()[1])
    if all("/linegraph" in subs.get(t, []) for t in sys.argv[2:]):
        break
    time.sleep(0.1)
rospy.Subscriber("/linegraph/walls", MarkerArray, walls)
rospy.Subscriber("/linegraph/path", Path, path)
rospy.Subscriber("/linegraph/pose", PoseWithCovarianceStamped, pose)
time.sleep(0.5)
print("ready", flush=True)
signal.signal(signal.SIGINT, lambda *_: (open(sys.argv[1], "w").write(json.dumps(got)), rospy.signal_shutdown("done"), sys.exit(0)))
while True:
    time.sleep(0.1)
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for_port(port: int, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"roscore did not listen on {port} within {timeout} s")


def _stop(proc: subprocess.Popen, timeout: float = 20) -> None:
    """SIGINT the process group this test started, then wait (kill it after ``timeout``)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.fixture
def roscore(tmp_path):
    port = _free_port()
    env = {**os.environ, "ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_IP": "127.0.0.1",
           "ROS_HOME": str(tmp_path / "ros_home"), "ROS_LOG_DIR": str(tmp_path / "ros_log")}
    core = subprocess.Popen(["roscore", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for_port(port, 20)
        yield env
    finally:
        _stop(core)


def test_node_on_roscore_matches_run_online(roscore, tmp_path):
    cut = tuple((role, SECONDS, math.inf) for role in TOPICS)
    bag = write_harbour_bag(tmp_path / "harbour.bag", "ros1", HarbourBagConfig(seed=3, outages=cut))
    toml = tmp_path / "vehicle.toml"
    toml.write_text(minimal_config_toml())
    out, heard = tmp_path / "node", tmp_path / "heard.json"
    node_env = {**roscore, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    # a huge sonar bound: this test checks the message path, not the drop rule (test_ros_core)
    node = subprocess.Popen([sys.executable, "-m", "linegraph.apps.cli", "ros", "--config", str(toml), "--out", str(out),
                             "--no-plot", "--set", "ros.sonar_queue=1000000"], env=node_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    listener = subprocess.Popen([DEBIAN_PYTHON, "-c", LISTENER, str(heard), *TOPICS.values()],
                                env={**roscore, "PYTHONPATH": ""}, stdout=subprocess.PIPE, text=True,
                                start_new_session=True)
    try:
        assert listener.stdout.readline().strip() == "ready", "the node never subscribed"
        # -d 1: wait after advertising, so the node's subscriptions connect before the first message
        subprocess.run(["rosbag", "play", "-q", "-d", "1", "-r", str(RATE), str(bag)], env=roscore, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=SECONDS / RATE + 30)
        time.sleep(1.0)
    finally:
        _stop(node, 60)
        time.sleep(0.5)  # the final latched path and walls reach the listener
        _stop(listener)
    stdout, stderr = node.communicate()
    assert node.returncode == 0, stderr[-2000:]
    assert "results written to" in stdout

    m = json.loads((out / "metrics.json").read_text())
    info = bag_info(bag)
    counts = {t: info.topic(t).count for t in TOPICS.values()}
    assert m["messages_received"] == counts  # rosbag play to the SLAM: nothing lost
    assert m["sonar_frames_dropped"] == 0 and m["storage"].startswith("ROS 1 live")

    cfg = from_dict(RunConfig, tomllib.loads(minimal_config_toml()))
    ref = run_bag(cfg, bag, tmp_path / "run", plot=False, progress=False, online=True)
    node_traj = np.loadtxt(out / "trajectory.tum")
    ref_traj = np.loadtxt(tmp_path / "run" / "trajectory.tum")
    assert node_traj.shape == ref_traj.shape
    np.testing.assert_allclose(node_traj[:, 0], ref_traj[:, 0], atol=1e-6)  # keyframe stamps: the messages'
    difference = np.abs(node_traj[:, 1:3] - ref_traj[:, 1:3]).max()
    print(f"node vs run --online: {len(node_traj)} keyframes, max |dx|, |dy| = {difference:.3g} m")
    assert difference <= TOLERANCE
    assert m["xy_error_mean"] < 0.5 * m["dr_xy_error_mean"]

    got = json.loads(heard.read_text())
    assert got["walls"] >= 1 and got["walls_markers"] == len(ref.run.estimate.landmarks) > 0
    assert got["path"] >= 1 and got["path_poses"] == len(ref_traj)
    assert got["pose"] == m["keyframes"] and got["pose_frame"] == "map"
