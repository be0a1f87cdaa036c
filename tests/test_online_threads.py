"""OnlineSlam as a rospy node drives it: one thread per topic, each feeding its topic's messages
in order, paced by stamp like ``rosbag play`` at 50x; the estimate is the single-threaded one.
Polling the estimate from another thread while feeding never raises. After ``finish()`` every
feeding call is one clear DataError, and so is what is no ROS message or changes type."""

import itertools
import sys
import threading
import time
import warnings

import numpy as np
import pytest

from linegraph.sources.bags import read_messages
from linegraph.sources.bags.messages import BodyVelocity, ImuSample, PanSample, SonarFrame
from linegraph.config import from_dict, load_config_file
from linegraph.errors import DataError
from linegraph.apps.jobs.run import RunConfig
from linegraph.apps.online import OnlineSlam
from linegraph.sources.sim.harbour_bag import TOPICS
from linegraph.stream import Control
from linegraph.sources.vehicle import TopicsConfig, VehicleConfig
from linegraph.sources.vehicle.events import LateSampleWarning
from tests.test_run_bag import multibeam_bag, vehicle_toml  # noqa: F401 (fixtures)

#: s of the harbour survey fed: about 100 keyframes and five landmarks, two seconds at 50x
SPAN = 100.0
#: rosbag play's rate: stamps run 50 times faster than real time
RATE = 50.0
FINISHED = "OnlineSlam: the run has finished; make a new OnlineSlam"


@pytest.fixture(scope="module")
def run_config(vehicle_toml):  # noqa: F811
    return from_dict(RunConfig, load_config_file(vehicle_toml))


@pytest.fixture(scope="module")
def messages(multibeam_bag):  # noqa: F811
    """``(topic, t, msg)`` of the survey's first SPAN seconds, in bag order."""
    stream = read_messages(multibeam_bag, list(TOPICS.values()))
    first = next(stream)
    return [first, *itertools.takewhile(lambda m: m[1] - first[1] <= SPAN, stream)]


@pytest.fixture
def fast_switching():
    """Threads handed the interpreter every 10 us instead of 5 ms: without the lock the calls
    then interleave inside each other often enough to fail (a singular graph, an IndexError from
    GTSAM, a different estimate); with it they never do."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)
    yield
    sys.setswitchinterval(before)


def _slam(cfg, **kw) -> OnlineSlam:
    return OnlineSlam(cfg.vehicle, cfg.backend_name, cfg.backend, **kw)


@pytest.fixture(scope="module")
def single_threaded(run_config, messages):
    slam = _slam(run_config)
    for topic, _, msg in messages:
        slam.add_message(topic, msg)
    return slam.finish().estimate


def _play_on_threads(slam: OnlineSlam, messages) -> list[BaseException]:
    """One thread per topic, each feeding its own messages in order at their stamps / RATE, as
    rospy's subscriber threads would under ``rosbag play -r 50``; the errors they raised."""
    t0, start, errors = messages[0][1], time.perf_counter(), []

    def play(topic):
        try:
            for tp, t, msg in messages:
                if tp == topic:
                    time.sleep(max(0.0, start + (t - t0) / RATE - time.perf_counter()))
                    slam.add_message(topic, msg)
        except BaseException as err:  # noqa: BLE001 (handed to the test)
            errors.append(err)

    threads = [threading.Thread(target=play, args=(topic,)) for topic in TOPICS.values()]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return errors


def _assert_same(a, b, landmarks=5):
    """Poses at every keyframe and landmark lines within 1e-9 (and at least ``landmarks`` of them)."""
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_allclose(a.poses, b.poses, atol=1e-9, rtol=0)
    assert len(a.landmarks) == len(b.landmarks) >= landmarks
    np.testing.assert_allclose([lm.line for lm in a.landmarks], [lm.line for lm in b.landmarks], atol=1e-9, rtol=0)


def test_one_thread_per_topic_gives_the_single_threaded_estimate(run_config, messages, single_threaded,
                                                                  fast_switching):
    slam = _slam(run_config)
    assert _play_on_threads(slam, messages) == []
    est = slam.finish().estimate
    assert len(est.times) > 20
    _assert_same(est, single_threaded)
    assert slam.source.late == {}  # the watermark waits for velocity, imu and sonar: none is late


def test_polling_the_estimate_while_feeding_never_raises(run_config, messages, single_threaded, fast_switching):
    slam, stop, polls, errors = _slam(run_config, keep_history=False), threading.Event(), [], []

    def poll():
        try:
            while not stop.is_set():
                polls.append((len(slam.estimate().times), slam.pose() is None))
                time.sleep(0.002)  # a viewer's rate, not a busy loop that starves the callbacks
        except BaseException as err:  # noqa: BLE001
            errors.append(err)

    # before the first keyframe: an empty estimate and no pose
    assert len(slam.estimate().times) == 0 and slam.pose() is None
    poller = threading.Thread(target=poll)
    poller.start()
    for topic, _, msg in messages:
        slam.add_message(topic, msg)
    est = slam.finish().estimate
    stop.set()
    poller.join()
    assert errors == []
    keyframes = [k for k, _ in polls]
    assert keyframes == sorted(keyframes)  # the estimate only grows
    assert max(keyframes) > 0 and all(k == 0 for k, none in polls if none)
    _assert_same(est, single_threaded)  # keep_history=False estimates the same
    assert slam.events == [] and slam.truth == []


def test_after_finish_every_feeding_call_is_refused_and_the_final_results_stay(run_config, messages):
    slam = _slam(run_config)
    for topic, _, msg in messages[: len(messages) // 4]:
        slam.add_message(topic, msg)
    result = slam.finish()
    topic, _, msg = messages[-1]
    for call in (lambda: slam.add_message(topic, msg),
                 lambda: slam.add_sample("velocity", BodyVelocity(1e10, np.zeros(3))),
                 lambda: slam.add_event(Control(1e9, 0.2, np.zeros(3), np.eye(3) * 1e-4)), slam.finish):
        with pytest.raises(DataError) as err:
            call()
        assert str(err.value) == FINISHED
    assert slam.estimate() is result.estimate
    np.testing.assert_allclose(slam.pose().pose, result.estimate.poses[-1], atol=1e-9)
    assert slam.latency_stats()["latency_keyframe_messages"] == len(result.online_times)


def test_a_run_that_fails_to_finish_is_over_too(run_config):
    slam = _slam(run_config)
    with pytest.raises(DataError, match="before any event"):
        slam.finish()
    with pytest.raises(DataError, match="the run has finished"):
        slam.finish()
    assert slam.pose() is None and len(slam.estimate().times) == 0


class _NoHeader:
    ranges = [1.0]


def test_what_is_no_ros_message_is_a_one_line_error_naming_the_topic(run_config, messages):
    first = {tp: msg for tp, _, msg in reversed(messages)}
    slam = _slam(run_config)
    dvl, sonar = TOPICS["velocity"], TOPICS["sonar"]
    for msg, what in ((None, "got None, not a ROS message"), ({"twist": 1}, "got a dict, not a ROS message"),
                      (_NoHeader(), "a _NoHeader without a header stamp")):
        with pytest.raises(DataError, match=f"topic '{dvl}': {what}"):
            slam.add_message(dvl, msg)
    slam.add_message(sonar, first[sonar])
    with pytest.raises(DataError) as err:
        slam.add_message(sonar, first[dvl])
    assert str(err.value) == (f"topic '{sonar}' changed type from sensor_msgs/msg/LaserScan to "
                              "geometry_msgs/msg/TwistWithCovarianceStamped")
    with pytest.raises(DataError, match=f"topic '{dvl}': velocity cannot be a sensor_msgs/msg/LaserScan"):
        slam.add_message(dvl, first[sonar])  # the first message of a topic, of a type its role does not take
    slam.add_message(sonar, first[sonar])  # nothing of the refused calls was kept
    slam.add_message(dvl, first[dvl])


def test_a_sample_of_the_wrong_type_is_a_one_line_error_naming_role_and_type(run_config):
    slam = _slam(run_config)
    with pytest.raises(DataError, match="a velocity sample must be a BodyVelocity, got ImuSample"):
        slam.add_sample("velocity", ImuSample(0.0, 0.1, None, None, None))
    with pytest.raises(DataError, match="a sonar sample must be a SonarFrame or SonarImage or SonarPing or SonarPoints, got dict"):
        slam.add_sample("sonar", {"t": 0.0})
    with pytest.raises(DataError, match="a ground_truth sample must be a TruthSample, got PanSample"):
        slam.add_sample("ground_truth", PanSample(0.0, 0.0))


def test_a_late_pan_sample_is_left_out_counted_and_warned_about_once():
    """The pan is the one stream the watermark does not wait for: its thread can run behind."""
    cfg = VehicleConfig(topics=TopicsConfig(sonar="/s", velocity="/v", pan="/ptu"))
    slam = OnlineSlam(cfg, "dr")
    b = np.linspace(-1.0, 1.0, 64)
    for t in (0.0, 1.0, 2.0):
        slam.add_sample("velocity", BodyVelocity(t, np.array([0.5, 0.0, 0.0])))
        slam.add_sample("sonar", SonarFrame(t, b, 5.0 / np.cos(b)))
    late = r"pan sample at 0.500000 s arrived after events up to 2.000000 s.*'/ptu'"
    with pytest.warns(LateSampleWarning, match=late):
        slam.add_sample("pan", PanSample(0.5, 0.1))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # one warning, not one per sample
        slam.add_sample("pan", PanSample(0.6, 0.1))
    assert slam.source.late == {"pan": 2}
    assert slam.source.sonar.pan == 0.0
