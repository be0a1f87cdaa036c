"""The node without middleware: (topic, message) in, outputs as rosbags messages, the run folder out.

:class:`NodeCore` is what a rospy node (:mod:`linegraph.apps.ros.rospy_node`) and an rclpy node
(docs/OWN_DATA.md) share. The adapter gives it two functions: ``decode(topic, raw)``, which
turns what a subscription delivered into ``(message, type)``, and ``publish(name, message)``,
which sends a rosbags message of :data:`OUTPUTS` under the namespace. Subscriptions call
:meth:`NodeCore.put`, which only queues (:mod:`linegraph.apps.ros.intake`); one worker thread
(:meth:`NodeCore.start`) decodes and feeds :class:`~linegraph.apps.online.OnlineSlam` and publishes
after it:

* ``pose`` at each keyframe, stamped with the keyframe's time (the header stamps of the
  messages, never the wall clock, so a bag played at any rate gives the same stamps);
* ``path`` and ``walls`` each ``ros.map_period`` s of keyframe time, ``diagnostics`` each
  ``ros.map_period`` s of message time (so also while no keyframe is made).

A message OnlineSlam refuses (out of order, repeated, unreadable, of another type) is warned
about once per topic, then counted (``messages_rejected`` in metrics.json); the node goes on.
A topic that falls silent for ``navigation.max_gap`` s of message time while others go on is
warned about once and listed in the diagnostics while it stays silent.
:meth:`NodeCore.finish` drains the queue, ends the run and writes the folder of
``linegraph run --online`` (:func:`linegraph.apps.jobs.run.write_online_run`).
"""

from __future__ import annotations

import math
import threading
import warnings
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from linegraph.estimation.backends.base import PoseBelief
from linegraph.errors import DataError, one_line
from linegraph.apps.jobs.run import write_online_run
from linegraph.apps.online import OnlineSlam, message_time
from linegraph.apps.pipeline import JobResult
from linegraph.apps.ros.config import RosConfig
from linegraph.apps.ros.intake import Intake
from linegraph.apps.ros.messages import WallMarkers, diagnostics_message, path_message, pose_message, ptu_command_message

#: what the node publishes under ``ros.namespace``, with its type (``ptu_command`` only when
#: the vehicle config has a ``[ptu]``: :meth:`NodeCore.publish_ptu_command`)
OUTPUTS = {
    "pose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "path": "nav_msgs/msg/Path",
    "walls": "visualization_msgs/msg/MarkerArray",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "ptu_command": "sensor_msgs/msg/JointState",
}


class RejectedMessageWarning(UserWarning):
    """A live topic's message OnlineSlam refused; warned once per topic, then counted."""


class SilentTopicWarning(UserWarning):
    """A live topic stopped while the others go on; warned once per topic."""


class NodeCore:
    """The node's message handling (module docstring).

    Args:
        cfg: the config (vehicle, backend, ``[ros]``).
        store: the rosbags type store the outputs are built in (ROS 1 or ROS 2).
        decode: ``(topic, raw) -> (message, type)`` for what a subscription delivers.
        publish: ``(output name, message)``, called from the worker thread.
    """

    def __init__(self, cfg: RosConfig, store, decode: Callable[[str, Any], tuple[Any, str]],
                 publish: Callable[[str, Any], None]) -> None:
        self.cfg = cfg
        self.store, self.decode, self.publish = store, decode, publish
        roles = cfg.vehicle.require_topics()
        self.slam = OnlineSlam(cfg.vehicle, cfg.backend_name, cfg.backend, keep_history=True)
        #: every topic the node subscribes to (the config's roles and the PTU's plan, if any)
        self.topics = self.slam.topics
        self.intake = Intake({roles["sonar"]}, cfg.ros.sonar_queue)
        self.walls = WallMarkers(store)
        #: messages refused, by topic
        self.rejected: dict[str, int] = {}
        #: messages taken by the worker, by topic
        self.received: dict[str, int] = {}
        #: an unexpected exception that stopped the worker (re-raised by finish)
        self.failure: Optional[BaseException] = None
        self._published_keyframes = 0
        self._last_stamp: dict[str, float] = {}  # the newest header stamp taken, by topic
        self._warned_silent: set[str] = set()
        self._first_stamp = math.inf
        self._last_map = -math.inf
        self._last_diagnostics = -math.inf
        self._thread: Optional[threading.Thread] = None

    def put(self, topic: str, raw: Any) -> None:
        """A subscription's callback: queue and return (never blocks on the SLAM)."""
        self.intake.put(topic, raw)

    def warm_up(self) -> None:
        """Load what the first keyframe would otherwise load (:meth:`OnlineSlam.warm_up`: 2.4 s
        measured on the first keyframe, 0.2 s after it), before any message comes, so the first
        sonar frames do not pile up behind it."""
        self.slam.warm_up()

    def start(self) -> None:
        """Start the worker thread that feeds the SLAM."""
        self._thread = threading.Thread(target=self._work, name="linegraph-slam", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        try:
            while (item := self.intake.get()) is not None:
                self.step(*item)
        except BaseException as exc:  # a bug: keep it for finish, and stop taking messages
            self.failure = exc
            self.intake.close()

    def step(self, topic: str, raw: Any) -> None:
        """Decode one message, feed it, and publish what it made."""
        self.received[topic] = self.received.get(topic, 0) + 1
        try:
            msg, msgtype = self.decode(topic, raw)
            self.slam.add_message(topic, msg, msgtype)
        except DataError as err:
            self._reject(topic, err)
            return
        self._last_stamp[topic] = t = message_time(msg)
        self._first_stamp = min(self._first_stamp, t)
        self._publish_keyframes()
        self.publish_ptu_command()
        now = max(self._last_stamp.values())
        if now - self._last_diagnostics >= self.cfg.ros.map_period:  # by message time: also while no keyframe comes
            self._last_diagnostics = now
            self.publish("diagnostics", self._diagnostics(now))

    def silent_topics(self) -> dict[str, float]:
        """Topics whose last message is older than ``navigation.max_gap`` s behind the newest
        message of any topic (in message time): ``{topic: seconds silent}``; each is warned about
        once (a stream that stops while the others go on)."""
        if not self._last_stamp:
            return {}
        now = max(self._last_stamp.values())
        silent = {}
        for topic in self.topics:
            gap = now - self._last_stamp.get(topic, self._first_stamp)  # never heard: since the first message
            if gap > self.cfg.navigation.max_gap:
                silent[topic] = gap
                if topic not in self._warned_silent:
                    self._warned_silent.add(topic)
                    warnings.warn(f"topic {topic!r}: no message for {gap:.1f} s of message time while other "
                                  f"topics go on (navigation.max_gap = {self.cfg.navigation.max_gap:g} s); "
                                  "diagnostics list it while it stays silent", SilentTopicWarning, stacklevel=2)
        return silent

    def _reject(self, topic: str, err: DataError) -> None:
        if topic not in self.rejected:
            warnings.warn(f"{one_line(err)} -- message left out; further refused messages on {topic!r} are "
                          "counted (messages_rejected in metrics.json)", RejectedMessageWarning, stacklevel=3)
        self.rejected[topic] = self.rejected.get(topic, 0) + 1

    def _publish_keyframes(self) -> None:
        record = self.slam.record
        for k in range(self._published_keyframes, len(record.times)):
            self.publish("pose", pose_message(self.store, record.times[k], PoseBelief(record.poses[k], record.covs[k])))
        self._published_keyframes = len(record.times)
        if record.times and record.times[-1] - self._last_map >= self.cfg.ros.map_period:
            self._last_map = record.times[-1]
            self.publish_map()

    def publish_ptu_command(self) -> None:
        """The newest PTU command, when the vehicle config has a ``[ptu]`` and OnlineSlam made
        one since the last call (target pan and rate as a ``JointState``)."""
        cmd = self.slam.ptu_command()
        if cmd is not None:
            self.publish("ptu_command", ptu_command_message(self.store, cmd))

    def publish_map(self) -> None:
        """``path`` and ``walls`` of the current estimate (none before the first keyframe)."""
        est = self.slam.estimate()
        if not len(est.times):
            return
        self.publish("path", path_message(self.store, est))
        self.publish("walls", self.walls.message(est, float(est.times[-1])))

    def _diagnostics(self, t: float):
        stats = self.slam.latency_stats()
        keys = [f"latency_keyframe_ms_{q}" for q in ("median", "p95", "max")]
        values: dict[str, Any] = {k: stats.get(k, math.nan) for k in keys}
        silent = self.silent_topics()
        values.update(sonar_frames_dropped=self.intake.dropped_total, messages_rejected=sum(self.rejected.values()),
                      messages_waiting=self.intake.waiting, keyframes=len(self.slam.record.times),
                      landmarks=len(self.walls.shown),
                      silent_topics=" ".join(sorted(silent)) or "none")
        bad = values["sonar_frames_dropped"] or values["messages_rejected"] or silent
        return diagnostics_message(self.store, t, values, level=1 if bad else 0,
                                   message="dropping or refusing messages, or a topic is silent" if bad else "ok",
                                   name=f"{self.cfg.ros.node_name}: slam")

    def metrics(self) -> dict[str, Any]:
        """The node's own figures for metrics.json."""
        return {"sonar_frames_dropped": self.intake.dropped_total,
                "sonar_frames_dropped_by_topic": dict(self.intake.dropped), "sonar_queue": self.cfg.ros.sonar_queue,
                "messages_rejected": dict(self.rejected), "messages_received": dict(self.received),
                "intake_peak_waiting": self.intake.peak}

    def finish(self, out: Optional[str | Path], plot: bool = True, storage: str = "ROS live") -> JobResult:
        """Stop intake, feed what waits, end the run, publish the final map, write ``out``."""
        self.intake.close()
        if self._thread is not None:
            self._thread.join()
        if self.failure is not None:
            raise self.failure
        result = self.slam.finish()
        self.publish_map()
        if self._last_stamp:
            self.publish("diagnostics", self._diagnostics(max(self._last_stamp.values())))
        return write_online_run(self.cfg, self.slam, result, Path(self.cfg.ros.node_name), out, plot,
                                storage=storage, metrics=self.metrics())

