"""Online SLAM: one message at a time, as a ROS node's callbacks deliver them.

:class:`OnlineSlam` takes a ROS message (:meth:`~OnlineSlam.add_message`, any of the types
``linegraph run`` reads, from rclpy, rospy or rosbags), a typed sample
(:meth:`~OnlineSlam.add_sample`) or a stream event (:meth:`~OnlineSlam.add_event`), and
returns the current pose belief. Messages become events through the same
:class:`~linegraph.sources.vehicle.VehicleEvents` as a bag replay, so online and offline runs of one
bag give the same estimate. Every call's wall time is summarised per role, in constant
memory (:attr:`OnlineSlam.latency`, :mod:`linegraph.apps.online.latency`), and
:meth:`~OnlineSlam.latency_stats` reports it. It is safe to call from several threads at once
(:class:`OnlineSlam`). With a ``[ptu]`` in the vehicle config it also says where to point the
sonar: the PTU's ``sensor_msgs/JointState`` comes in like any message (its pan turns the
sonar's mounting), and :meth:`~OnlineSlam.ptu_command` gives the policy's command
(:mod:`linegraph.apps.online.ptu`). ``linegraph ros`` wraps it in a ROS 1 node (``linegraph/apps/ros``);
``docs/OWN_DATA.md`` shows the ROS 2 adapter around the same core.
"""

from __future__ import annotations

import threading
import time
from typing import Optional

import numpy as np

from linegraph.estimation.backends import BackendConfig, backend_class, make_backend
from linegraph.estimation.backends.base import PoseBelief
from linegraph.estimation.backends.config import GraphConfig
from linegraph.sources.bags.messages import Converter, Sample, TruthSample, ros_type
from linegraph.errors import DataError, one_line
from linegraph.attention.director import PtuCommand
from linegraph.apps.online.latency import LatencyRecord
from linegraph.apps.online.ptu import OnlinePtu
from linegraph.estimation.loop import KeyframeRecord, RunResult
from linegraph.stream import Estimate, Event
from linegraph.sources.vehicle import VehicleConfig, VehicleEvents
from linegraph.sources.vehicle.events import check_sample


def message_type(msg) -> str:
    """``pkg/msg/Name`` of a message object: rosbags' ``__msgtype__``, rospy's ``_type``, or
    rclpy's class (module ``pkg.msg._name``, class ``Name``)."""
    name = getattr(msg, "__msgtype__", None) or getattr(msg, "_type", None)
    if name:
        return ros_type(name)
    cls = type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


def message_time(msg) -> float:
    """The header stamp, s (ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``)."""
    stamp = msg.header.stamp
    sec = getattr(stamp, "sec", None)
    if sec is None:
        return int(stamp.secs) + int(stamp.nsecs) / 1e9
    return int(sec) + int(stamp.nanosec) / 1e9


class OnlineSlam:
    """A backend fed message by message (module docstring).

    Args:
        vehicle: the vehicle config (its ``[topics]`` map topics to roles).
        backend_name: ``dr``, ``isam2``, ``batch``, ``ekf`` or ``ukf``.
        backend: the backend's settings (default: :func:`vehicle_backend_config`).
        keep_history: keep every event fed to the backend (:attr:`events`) and every
            ground-truth sample (:attr:`truth`), as a replay needs for its dead-reckoning
            baseline and its scoring (``linegraph run --online``). A live node that runs for
            hours passes False: then memory grows with the keyframes (the backend's graph) and
            not with the messages (the navigation keeps only the track the waiting MSIS pings
            need, and the compass spread as running sums: the same estimate to rounding).

    Threads: every call takes one lock (a :class:`threading.RLock`), so the callbacks of
    rospy, which runs each subscriber in a thread of its own, or of a multi-threaded rclpy
    executor, may call it at once; the calls run one after the other. A sample is buffered
    until every stream the events wait for has passed its stamp
    (:class:`~linegraph.sources.vehicle.VehicleEvents`), so as long as each topic's messages come in
    their own order, the estimate does not depend on how the topics interleave. A pan sample
    (the one stream not waited for) that arrives after later events were made is left out,
    counted and warned about once (``late="drop"``), not an error.

    Before the first keyframe :meth:`pose` is None and :meth:`estimate` an empty
    :class:`~linegraph.stream.Estimate` (no times, no poses, no landmarks). After
    :meth:`finish` the run is over: every call that feeds it is a :class:`DataError`, while
    :meth:`pose`, :meth:`estimate` and :meth:`latency_stats` give the final ones.
    """

    def __init__(self, vehicle: VehicleConfig = VehicleConfig(), backend_name: str = "isam2",
                 backend: Optional[BackendConfig] = None, keep_history: bool = True):
        self.vehicle = vehicle
        self.backend_name = backend_name
        # the solver's import belongs to start-up, not to the first keyframe's latency
        backend_class(backend_name).load_solver()
        self.backend_config = backend if backend is not None else vehicle_backend_config()
        self.keep_history = keep_history
        self._topics: dict[str, list[str]] = {}
        for role, topic in vehicle.require_topics().items():
            self._topics.setdefault(topic, []).append(role)
        if vehicle.ptu.plan_topic:
            self._topics.setdefault(vehicle.ptu.plan_topic, []).append("plan")
        self._types: dict[str, str] = {}  # the first message type seen on each topic
        self._converters: dict[tuple[str, str], Converter] = {}
        self.source = VehicleEvents(vehicle, late="drop", bounded=not keep_history)
        self.backend = None
        #: every event fed to the backend, in order (a replay's recording; empty without keep_history)
        self.events: list[Event] = []
        #: ground-truth samples seen, never fed to the backend (empty without keep_history)
        self.truth: list[TruthSample] = []
        #: wall time of every add_sample call by role, and of the calls that made a keyframe
        #: (a sonar sample waits until the odometry has reached its stamp, so its keyframe is
        #: made in a later call), summarised in constant memory
        self.latency = LatencyRecord()
        self.record = KeyframeRecord()
        self._lock = threading.RLock()
        self._finished = False
        self._result: Optional[RunResult] = None
        self._final_pose: Optional[PoseBelief] = None
        self._t0 = time.perf_counter()
        #: the PTU's commands ([ptu] in the vehicle config; None: no PTU, no commands)
        self.ptu = OnlinePtu(vehicle) if vehicle.ptu.present else None

    @property
    def topics(self) -> list[str]:
        """Every topic :meth:`add_message` takes (the config's roles, and ``[ptu] plan_topic``)."""
        return sorted(self._topics)

    def _check_open(self) -> None:
        if self._finished:
            raise DataError("OnlineSlam: the run has finished; make a new OnlineSlam")

    def add_message(self, topic: str, msg, msgtype: Optional[str] = None) -> Optional[PoseBelief]:
        """One ROS message on ``topic`` (timed by its header stamp); the pose belief after it."""
        with self._lock:
            self._check_open()
            roles = self._topics.get(topic)
            if roles is None:
                raise DataError(f"topic {topic!r} is not in the vehicle config's [topics] "
                                f"({', '.join(sorted(self._topics))})")
            mt, t = self._check_message(topic, msg, msgtype)
            belief = None
            for role in roles:
                sample = self._convert(topic, role, mt, t, msg)
                if sample is not None:
                    belief = self.add_sample(role, sample)
            return belief

    def _check_message(self, topic: str, msg, msgtype: Optional[str]) -> tuple[str, float]:
        """The message's type and stamp; a DataError for what is no ROS message or changed type."""
        if msg is None or isinstance(msg, (dict, list, tuple, str, bytes, int, float)):
            what = "None" if msg is None else f"a {type(msg).__name__}"
            raise DataError(f"topic {topic!r}: got {what}, not a ROS message")
        try:
            t = message_time(msg)
        except (AttributeError, TypeError, ValueError):
            raise DataError(f"topic {topic!r}: a {type(msg).__name__} without a header stamp "
                            "(header.stamp sec/nanosec or secs/nsecs) is not a ROS message linegraph reads") from None
        mt = ros_type(msgtype) if msgtype else message_type(msg)
        first = self._types.get(topic, mt)
        if mt != first:
            raise DataError(f"topic {topic!r} changed type from {first} to {mt}")
        return mt, t

    def _convert(self, topic: str, role: str, mt: str, t: float, msg) -> Optional[Sample]:
        conv = self._converters.get((topic, role))
        try:
            if conv is None:
                conv = self._converters[(topic, role)] = Converter(
                    role, mt, joint=self.vehicle.pan_joint, origin=self.vehicle.origin,
                    image=self.vehicle.sonar.image)
                self._types[topic] = mt  # a type the role takes: the topic's from here on
            return conv(t, msg)
        except DataError as err:
            raise DataError(f"topic {topic!r}: {err}") from None
        except (AttributeError, TypeError, KeyError, IndexError) as err:
            raise DataError(f"topic {topic!r}: a {mt} that cannot be read as {role} ({one_line(err)})") from None

    def add_sample(self, role: str, sample: Sample) -> Optional[PoseBelief]:
        """One typed sample of ``role``; the pose belief after it (None before the first keyframe)."""
        with self._lock:
            self._check_open()
            start = time.perf_counter()
            keyframes = len(self.record.times)
            if role == "ground_truth":
                check_sample(role, sample)
                if self.keep_history:
                    self.truth.append(sample)
            elif role == "plan":
                check_sample(role, sample)
                if self.ptu is not None:
                    self.ptu.observe(role, sample)
            else:
                if self.ptu is not None:
                    self.ptu.observe(role, sample)
                for ev in self.source.push(role, sample):
                    self._feed(ev)
                if self.ptu is not None and self.backend is not None and self.ptu.due(sample.t):
                    self.ptu.decide(self.backend, sample.t, sampled=False)
            self.latency.add(role, time.perf_counter() - start, len(self.record.times) - keyframes)
            return self.pose()

    def add_event(self, event: Event) -> None:
        """One stream event, straight to the backend (made at the first event)."""
        with self._lock:
            self._check_open()
            self._feed(event)

    def _feed(self, event: Event) -> None:
        if self.backend is None:
            self.backend = make_backend(self.backend_name, self.backend_config, (0.0, 0.0, self.source.initial_yaw))
        if self.keep_history:
            self.events.append(event)
        if self.record.step(self.backend, event) is not None and self.ptu is not None:
            self.ptu.decide(self.backend, event.t, sampled=True)  # after each keyframe

    def warm_up(self) -> None:
        """Run the vehicle's multibeam line extractor (``sonar.method``) once on a made-up wall,
        before any message: its first call loads numba's compiled kernels (about 0.6 s, with
        numba's and scipy's imports about 1-1.5 s), which would otherwise be the first keyframe's
        latency. A live node calls it before it subscribes; ``linegraph run --online`` before it
        feeds the bag."""
        from linegraph.frontend import extract_lines

        bearings = np.linspace(-1.0, 1.0, 256)
        extract_lines(bearings, 10.0 / np.cos(bearings), method=self.vehicle.sonar.method)

    def ptu_command(self) -> Optional[PtuCommand]:
        """The newest PTU command not yet taken (``PtuCommand.to_joint_state()`` is the message
        to publish); None if none is pending or no PTU is configured ([ptu] topic)."""
        with self._lock:
            return None if self.ptu is None else self.ptu.take()

    def pose(self) -> Optional[PoseBelief]:
        """The latest keyframe's pose belief, or None before the first keyframe."""
        with self._lock:
            if self._finished:
                return self._final_pose
            return self.backend.pose_belief() if self.backend is not None and self.record.times else None

    def estimate(self) -> Estimate:
        """The current estimate (poses at every keyframe, the map); empty before the first keyframe."""
        with self._lock:
            if self._result is not None:
                return self._result.estimate
            if self.backend is None or not self.record.times:
                return Estimate(np.zeros(0), np.zeros((0, 3)), np.zeros((3, 3)))
            return self.backend.estimate()

    def finish(self) -> RunResult:
        """Process what still waits, end the run and return it as the offline loop would; the
        run is over even when this raises (no event was made)."""
        with self._lock:
            self._check_open()
            self._finished = True  # closed from here on, whatever happens below
            for ev in self.source.finish():
                self._feed(ev)
            if self.backend is None:
                raise DataError("the run ended before any event was made (no velocity and sonar messages?)")
            self._result = self.record.result(self.backend.finish(), time.perf_counter() - self._t0)
            self._final_pose = self.backend.pose_belief() if self.record.times else None
            return self._result

    def latency_stats(self, per_role: bool = False) -> dict[str, float]:
        """Median, p95, p99 and max wall time per call, ms (:mod:`linegraph.apps.online.latency`): of
        the calls that made a keyframe (the latency of a sonar frame that is used, from the
        message that completes its odometry to the estimate that includes it), of all calls,
        and with ``per_role`` of each role's calls."""
        with self._lock:
            return self.latency.stats(per_role)


def vehicle_backend_config() -> BackendConfig:
    """Backend defaults for a vehicle nobody tuned them for (reasons in docs/OWN_DATA.md):

    * a line starts a landmark only when a second sighting associates with it, so one-off
      clutter and half-seen corners never constrain a pose (graph.confirm_observations = 2);
    * the DVL's scale is estimated with the map (a few per cent is usual; sigma 0.05), since
      revisited walls observe the distance travelled (graph.odometry_scale_sigma = 0.05);
    * a landmark is reported in the map after two observations, like the marina's;
    * two landmarks that a joint-covariance test at 99.9 % cannot tell apart, with overlapping
      or adjacent extents, are one wall seen twice (a revisit after the pose drifted past the
      gate) and are merged, which restores the loop closure (graph.merge_alpha = 0.999).
    """
    return BackendConfig(min_observations=2, graph=GraphConfig(confirm_observations=2, odometry_scale_sigma=0.05,
                                                               merge_alpha=0.999))
