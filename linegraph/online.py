"""Online SLAM: one message at a time, as a ROS node's callbacks deliver them.

:class:`OnlineSlam` takes a ROS message (:meth:`~OnlineSlam.add_message`, any of the types
``linegraph run`` reads, from rclpy, rospy or rosbags), a typed sample
(:meth:`~OnlineSlam.add_sample`) or a stream event (:meth:`~OnlineSlam.add_event`), and
returns the current pose belief. Messages become events through the same
:class:`~linegraph.vehicle.VehicleEvents` as a bag replay, so online and offline runs of one
bag give the same estimate. Every call's wall time is recorded (:attr:`OnlineSlam.latency`),
and :meth:`~OnlineSlam.latency_stats` summarises it per role. ``docs/OWN_DATA.md`` has a
ROS 2 node that wraps it.
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np

from linegraph.backends import BackendConfig, make_backend
from linegraph.backends.base import PoseBelief
from linegraph.backends.config import GraphConfig
from linegraph.bags.messages import Converter, Sample, TruthSample, ros_type
from linegraph.errors import DataError
from linegraph.pipeline.loop import KeyframeRecord, RunResult
from linegraph.stream import Estimate, Event
from linegraph.vehicle import VehicleConfig, VehicleEvents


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
    """

    def __init__(self, vehicle: VehicleConfig = VehicleConfig(), backend_name: str = "isam2",
                 backend: Optional[BackendConfig] = None):
        self.vehicle = vehicle
        self.backend_name = backend_name
        self.backend_config = backend if backend is not None else vehicle_backend_config()
        self._topics: dict[str, list[str]] = {}
        for role, topic in vehicle.require_topics().items():
            self._topics.setdefault(topic, []).append(role)
        self._converters: dict[tuple[str, str], Converter] = {}
        self.source = VehicleEvents(vehicle)
        self.backend = None
        #: every event fed to the backend, in order (a replay's recording)
        self.events: list[Event] = []
        #: ground-truth samples seen (never fed to the backend)
        self.truth: list[TruthSample] = []
        #: ``(role, seconds, keyframes made)`` of every add_sample call: a sonar sample waits until
        #: the odometry has reached its stamp, so its keyframe is made in a later call
        self.latency: list[tuple[str, float, int]] = []
        self.record = KeyframeRecord()
        self._t0 = time.perf_counter()

    def add_message(self, topic: str, msg, msgtype: Optional[str] = None) -> Optional[PoseBelief]:
        """One ROS message on ``topic`` (timed by its header stamp); the pose belief after it."""
        roles = self._topics.get(topic)
        if roles is None:
            raise DataError(f"topic {topic!r} is not in the vehicle config's [topics] "
                            f"({', '.join(sorted(self._topics))})")
        mt = msgtype or message_type(msg)
        t = message_time(msg)
        belief = None
        for role in roles:
            conv = self._converters.get((topic, role))
            if conv is None:
                conv = self._converters[(topic, role)] = Converter(
                    role, mt, joint=self.vehicle.sonar.pan_joint or None, origin=self.vehicle.origin)
            sample = conv(t, msg)
            if sample is not None:
                belief = self.add_sample(role, sample)
        return belief

    def add_sample(self, role: str, sample: Sample) -> Optional[PoseBelief]:
        """One typed sample of ``role``; the pose belief after it (None before the first keyframe)."""
        start = time.perf_counter()
        keyframes = len(self.record.times)
        if role == "ground_truth":
            self.truth.append(sample)
        else:
            for ev in self.source.push(role, sample):
                self.add_event(ev)
        self.latency.append((role, time.perf_counter() - start, len(self.record.times) - keyframes))
        return self.pose()

    def add_event(self, event: Event) -> None:
        """One stream event, straight to the backend (made at the first event)."""
        if self.backend is None:
            self.backend = make_backend(self.backend_name, self.backend_config, (0.0, 0.0, self.source.initial_yaw))
        self.events.append(event)
        self.record.step(self.backend, event)

    def pose(self) -> Optional[PoseBelief]:
        """The latest keyframe's pose belief, or None before the first keyframe."""
        return self.backend.pose_belief() if self.backend is not None and self.record.times else None

    def estimate(self) -> Estimate:
        """The current estimate (poses at every keyframe, the map)."""
        if self.backend is None:
            raise DataError("no estimate yet: no event has been made from the messages so far")
        return self.backend.estimate()

    def finish(self) -> RunResult:
        """Process what still waits, end the run and return it as the offline loop would."""
        for ev in self.source.finish():
            self.add_event(ev)
        if self.backend is None:
            raise DataError("the run ended before any event was made (no velocity and sonar messages?)")
        return self.record.result(self.backend.finish(), time.perf_counter() - self._t0)

    def latency_stats(self) -> dict[str, float]:
        """Median, p95 and max wall time per call, ms: of the calls that made a keyframe (the
        latency of a sonar frame that is used, from the message that completes its odometry to
        the estimate that includes it), and of all calls."""
        out: dict[str, float] = {}
        for name, keep in (("keyframe", lambda k: k > 0), ("all", lambda k: True)):
            lat = np.array([s for _, s, k in self.latency if keep(k)]) * 1e3
            if lat.size:
                out.update({f"latency_{name}_ms_median": float(np.median(lat)),
                            f"latency_{name}_ms_p95": float(np.percentile(lat, 95)),
                            f"latency_{name}_ms_max": float(lat.max()), f"latency_{name}_messages": int(lat.size)})
        return out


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
