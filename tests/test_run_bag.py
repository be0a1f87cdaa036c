"""``linegraph run`` on simulated harbour bags (ROS 1, ROS 2 sqlite3, ROS 2 MCAP) with only the
minimal vehicle config: iSAM2 at most half of dead reckoning's error against the bag's ground
truth, the whole survey estimated, about one landmark per wall; the online API driven as a
ROS node would, giving the same estimate; and every kind of bad input a one-line exit 2."""

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from linegraph.sources.bags import laser_scans, poses, read_messages, twists, write_bag
from linegraph.sources.bags.write import imus
from linegraph.apps.cli import main
from linegraph.config import from_dict, load_config_file
from linegraph.apps.jobs.run import RunConfig, run_bag
from linegraph.apps.online import OnlineSlam
from linegraph.sources.sim.harbour_bag import TOPICS, HarbourBagConfig, minimal_config_toml, write_harbour_bag

WALLS = 15  # the harbour scenario's


@pytest.fixture(scope="module")
def vehicle_toml(tmp_path_factory):
    p = tmp_path_factory.mktemp("cfg") / "vehicle.toml"
    p.write_text(minimal_config_toml())
    return p


@pytest.fixture(scope="module")
def multibeam_bag(tmp_path_factory):
    return write_harbour_bag(tmp_path_factory.mktemp("mb") / "harbour.bag", "ros1", HarbourBagConfig(seed=3))


def _run(bag, toml, out, *extra):
    assert main(["run", "--bag", str(bag), "--config", str(toml), "--out", str(out), "--quiet", "--no-plot",
                 *extra]) == 0
    return json.loads((out / "metrics.json").read_text())


def _check_survey(m, duration):
    assert m["xy_error_mean"] <= 0.5 * m["dr_xy_error_mean"], m
    assert m["duration_s"] >= duration - 12.0  # keyframes span the whole survey
    assert 0.7 * WALLS <= m["landmarks"] <= 1.5 * WALLS, m["landmarks"]
    assert m["sonar_frames_without_lines"] == 0


def test_multibeam_ros1_bag_end_to_end(multibeam_bag, vehicle_toml, tmp_path):
    m = _run(multibeam_bag, vehicle_toml, tmp_path / "out")
    _check_survey(m, 447.0)
    assert abs(m["odometry_scale"] - 1 / HarbourBagConfig.dvl_scale) < 0.01  # the DVL scale is found
    assert m["align_window_s"] == 60.0
    for f in ("trajectory.tum", "ground_truth.tum", "map.json", "config.json"):
        assert (tmp_path / "out" / f).is_file()


@pytest.mark.parametrize("fmt", ["mcap", "sqlite3"])
def test_msis_ros2_bag_end_to_end(fmt, vehicle_toml, tmp_path):
    bag = write_harbour_bag(tmp_path / "harbour", fmt, HarbourBagConfig(sonar="msis", seed=4))
    m = _run(bag, vehicle_toml, tmp_path / "out")
    _check_survey(m, 447.0)
    assert m["storage"] == {"mcap": "ROS 2 MCAP", "sqlite3": "ROS 2 sqlite3"}[fmt]


def test_online_api_as_a_ros_node_drives_it(multibeam_bag, vehicle_toml):
    """The callbacks of docs/OWN_DATA.md's node: ``slam.add_message(topic, msg)`` per message."""
    cfg = from_dict(RunConfig, load_config_file(vehicle_toml))
    slam = OnlineSlam(cfg.vehicle, "isam2", cfg.backend)
    beliefs = []
    for topic, _, msg in read_messages(multibeam_bag, list(TOPICS.values())):
        beliefs.append(slam.add_message(topic, msg))
    online = slam.finish().estimate
    offline = run_bag(cfg, multibeam_bag, plot=False, progress=False).run.estimate
    np.testing.assert_allclose(online.poses, offline.poses, atol=1e-9)
    assert len(online.landmarks) == len(offline.landmarks)
    assert beliefs[0] is None and beliefs[-1] is not None
    stats = slam.latency_stats()
    assert stats["latency_keyframe_messages"] == len(online.times)
    assert stats["latency_keyframe_ms_p95"] >= stats["latency_keyframe_ms_median"] > 0


def test_online_replay_reports_latency(multibeam_bag, vehicle_toml, tmp_path):
    m = _run(multibeam_bag, vehicle_toml, tmp_path / "out", "--online")
    assert m["online"] is True and m["latency_keyframe_ms_p95"] > 0
    assert m["xy_error_mean"] <= 0.5 * m["dr_xy_error_mean"]


def test_dry_run_lists_the_topics_the_config_uses(multibeam_bag, vehicle_toml, capsys):
    assert main(["run", "--bag", str(multibeam_bag), "--config", str(vehicle_toml), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "/dvl/twist (geometry_msgs/msg/TwistWithCovarianceStamped" in out
    assert "sonar         /sonar/scan (sensor_msgs/msg/LaserScan" in out


def _error(capsys, *argv):
    assert main(list(argv)) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("linegraph: error: ") and "\n" not in err and "Traceback" not in err
    return err


def test_a_topic_the_bag_lacks_is_named_with_what_it_has(multibeam_bag, tmp_path, capsys):
    toml = tmp_path / "v.toml"
    toml.write_text(minimal_config_toml().replace("/dvl/twist", "/dvl/velocity"))
    err = _error(capsys, "run", "--bag", str(multibeam_bag), "--config", str(toml), "--out", str(tmp_path / "o"))
    assert "no topic '/dvl/velocity'" in err and "/dvl/twist (geometry_msgs/msg/TwistWithCovarianceStamped)" in err
    assert not (tmp_path / "o").exists()


def test_a_type_the_reader_does_not_take(multibeam_bag, tmp_path, capsys):
    toml = tmp_path / "v.toml"
    toml.write_text(minimal_config_toml().replace('velocity = "/dvl/twist"', 'velocity = "/imu/data"'))
    err = _error(capsys, "run", "--bag", str(multibeam_bag), "--config", str(toml), "--out", str(tmp_path / "o"))
    assert "/imu/data is sensor_msgs/msg/Imu, which linegraph does not read as velocity" in err


def test_a_truncated_bag(multibeam_bag, vehicle_toml, tmp_path, capsys):
    cut = tmp_path / "cut.bag"
    data = multibeam_bag.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    err = _error(capsys, "run", "--bag", str(cut), "--config", str(vehicle_toml), "--out", str(tmp_path / "o"))
    assert str(cut) in err and ("truncated or corrupt" in err)
    assert not (tmp_path / "o").exists()


def test_stamps_out_of_order(vehicle_toml, tmp_path, capsys):
    t = 1_700_000_000.0 + 0.2 * np.arange(60)
    stamps = t.copy()
    stamps[30] = stamps[10]  # a velocity stamp that goes back
    bag = write_bag(tmp_path / "back.bag", "ros1", {
        TOPICS["sonar"]: laser_scans(t, np.full((60, 20), 10.0), angle_min=-0.5, angle_increment=0.05, range_max=30.0),
        # recorded in order, stamped out of order (a driver whose clock stepped back)
        TOPICS["velocity"]: replace(twists(stamps, np.tile([0.5, 0.0, 0.0], (60, 1))), receive=t),
        TOPICS["imu"]: imus(t, yaw=np.zeros(60), yaw_rate=np.zeros(60)),
        TOPICS["ground_truth"]: poses(t, 0.1 * t, 0 * t, 0 * t)})
    err = _error(capsys, "run", "--bag", str(bag), "--config", str(vehicle_toml), "--out", str(tmp_path / "o"))
    assert "/dvl/twist stamps go back" in err


def test_a_config_without_a_sonar_topic(multibeam_bag, tmp_path, capsys):
    toml = tmp_path / "v.toml"
    toml.write_text('[topics]\nvelocity = "/dvl/twist"\n')
    err = _error(capsys, "run", "--bag", str(multibeam_bag), "--config", str(toml), "--out", str(tmp_path / "o"))
    assert "names no sonar topic" in err and "topics.sonar" in err


def test_not_a_bag(vehicle_toml, tmp_path, capsys):
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"\x00" * 100)
    err = _error(capsys, "run", "--bag", str(junk), "--config", str(vehicle_toml), "--out", str(tmp_path / "o"))
    assert "junk.bag" in err
    shutil.rmtree(tmp_path / "o", ignore_errors=True)


def test_harbour_bag_experiment_prints_the_table(tmp_path, capsys):
    assert main(["experiment", "harbour-bag", "--laps", "1", "--sonars", "msis", "--fmt", "mcap",
                 "--seed", "5", "--out", str(tmp_path / "hb")]) == 0
    table = capsys.readouterr().out
    assert table.startswith("| sonar | survey [s]") and "| msis | 4" in table
    r = json.loads((tmp_path / "hb" / "results.json").read_text())["msis"]
    assert r["ratio_to_dr_mean"] <= 0.5 and r["latency_keyframe_ms_p95"] > 0
    assert (tmp_path / "hb" / "vehicle.toml").read_text() == minimal_config_toml()
