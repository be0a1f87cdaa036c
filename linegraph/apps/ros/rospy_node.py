"""``linegraph ros``: the node on ROS 1 (rospy), a thin adapter around :class:`~linegraph.apps.ros.core.NodeCore`.

rospy is not a pip package: Debian ships it (``apt-get install ros-core python3-rospy
python3-rosbag`` and the ``python3-*-msgs`` packages, or ``bash scripts/install_ros.sh``) for
Debian's python3, in ``/usr/lib/python3/dist-packages``. :func:`import_rospy` imports it from
the package's own virtual environment by appending that folder to ``sys.path`` -- for this
command only, and after the environment's own folders, so its numpy and the rest still win.
rospy, roslib and the message classes are plain Python, so any Python 3 that Debian's packages
run under works the same. Without rospy the command says in one line what to install.

The adapter subscribes with ``rospy.AnyMsg``: the callback queues the raw bytes and returns, and
the worker deserialises them with rosbags' ROS 1 type store (the reader ``linegraph run`` uses,
so live and replayed messages are the same values), learning a type it lacks from the
connection's message definition. It publishes each rosbags output as the rospy class of its
type, through its wire bytes. The node uses no clock: everything is stamped with the messages'
header stamps, so ``/clock`` and ``use_sim_time`` do not matter (``rosbag play`` needs neither).

SIGINT or SIGTERM, or a rospy shutdown (``rosnode kill``), stops intake; the node then feeds
what waits, finishes the run and writes the run folder of ``linegraph run --online`` to ``--out``.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from linegraph.sources.bags._rosbags import typestore
from linegraph.sources.bags.messages import ros_type
from linegraph.errors import ConfigError, DataError, one_line
from linegraph.apps.pipeline import JobResult
from linegraph.evaluation.outputs import check_run_folder
from linegraph.apps.ros.config import RosConfig
from linegraph.apps.ros.core import OUTPUTS, NodeCore

#: where Debian installs rospy and the ROS 1 message packages
DIST_PACKAGES = "/usr/lib/python3/dist-packages"
#: what to install when rospy is missing
INSTALL = ("apt-get install ros-core python3-rospy python3-rosbag python3-std-msgs python3-geometry-msgs "
           "python3-nav-msgs python3-sensor-msgs python3-visualization-msgs python3-diagnostic-msgs "
           "(or: bash scripts/install_ros.sh)")
#: bytes a subscription's socket buffers: a few sonar images, so a large frame is read at once
BUFF_SIZE = 1 << 24
#: messages a publisher holds for a slow subscriber before rospy drops the oldest
PUBLISH_QUEUE = 100


def import_rospy():
    """rospy, from the environment or else Debian's dist-packages (module docstring); a
    ConfigError saying what to install when neither has it."""
    try:
        import rospy  # a ROS environment sourced by hand comes first
    except ImportError:
        if os.path.isdir(DIST_PACKAGES) and DIST_PACKAGES not in sys.path:
            sys.path.append(DIST_PACKAGES)
        try:
            import rospy
        except ImportError:
            raise ConfigError(f"linegraph ros needs ROS 1's rospy, which is not installed: {INSTALL}") from None
    return rospy


class RospyAdapter:
    """Subscribe, publish, spin and shut down for a :class:`NodeCore` on rospy."""

    def __init__(self, rospy, cfg: RosConfig) -> None:
        import roslib.message

        self.rospy, self.store = rospy, typestore(True)
        self._classes = {name: roslib.message.get_message_class(_ros1(t)) for name, t in OUTPUTS.items()}
        self.core = NodeCore(cfg, self.store, self.decode, self.publish)
        ns = cfg.ros.namespace.rstrip("/")
        latched = {"path", "walls"}  # a late rviz gets the current map at once
        self._pubs = {name: rospy.Publisher(f"{ns}/{name}", cls, queue_size=PUBLISH_QUEUE, latch=name in latched)
                      for name, cls in self._classes.items()}
        self._subs: list = []
        self.stop = threading.Event()

    def subscribe(self) -> None:
        for topic in self.core.topics:
            self._subs.append(self.rospy.Subscriber(topic, self.rospy.AnyMsg, self._received, callback_args=topic,
                                                    queue_size=None, buff_size=BUFF_SIZE))

    def _received(self, raw, topic: str) -> None:
        self.core.put(topic, raw)  # rospy calls back (message, callback_args)

    def decode(self, topic: str, raw) -> tuple[Any, str]:
        """A rospy AnyMsg as a rosbags message of the ROS 1 store, and its type."""
        header = getattr(raw, "_connection_header", None) or {}
        name = ros_type(header.get("type", ""))
        if name not in self.store.types:
            self._learn(topic, name, header.get("message_definition", ""))
        try:
            return self.store.deserialize_ros1(bytes(raw._buff), name), name
        except Exception as err:  # rosbags raises its own (struct, index, value) errors on bad bytes
            raise DataError(f"topic {topic!r}: a {name} that does not deserialise ({type(err).__name__}: "
                            f"{one_line(err)})") from None

    def _learn(self, topic: str, name: str, definition: str) -> None:
        from rosbags.typesys import get_types_from_msg

        if not definition:
            raise DataError(f"topic {topic!r}: type {name or '(none)'} is unknown and came without its definition")
        try:
            self.store.register(get_types_from_msg(definition, name))
        except Exception as err:  # a definition rosbags cannot parse
            raise DataError(f"topic {topic!r}: type {name} is unknown and its definition does not parse "
                            f"({one_line(err)})") from None

    def publish(self, name: str, msg) -> None:
        """A rosbags output as the rospy class of its type (through its ROS 1 wire bytes)."""
        if self.rospy.is_shutdown():
            return
        out = self._classes[name]()
        out.deserialize(bytes(self.store.serialize_ros1(msg, msg.__msgtype__)))
        self._pubs[name].publish(out)

    def spin(self) -> None:
        """Until SIGINT / SIGTERM or rospy's shutdown."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stop.set())
        self.rospy.on_shutdown(self.stop.set)
        self.core.warm_up()
        self.core.start()
        self.subscribe()
        while not self.stop.wait(0.2):
            pass

    def shutdown(self) -> None:
        for sub in self._subs:
            sub.unregister()
        self._subs.clear()


def _ros1(typename: str) -> str:
    """``pkg/msg/Name`` -> ``pkg/Name``."""
    pkg, _, name = typename.split("/")
    return f"{pkg}/{name}"


def check_master(rospy) -> str:
    """The ROS master's URI; a ConfigError when none answers there (rospy would wait forever)."""
    import rosgraph

    uri = rosgraph.get_master_uri()
    if not rosgraph.Master("/linegraph_probe", master_uri=uri).is_online():
        raise ConfigError(f"no ROS master answers at ROS_MASTER_URI={uri}: start roscore (or set ROS_MASTER_URI)")
    return uri


def run_node(cfg: RosConfig, out, plot: bool = True) -> JobResult:
    """``linegraph ros``: run the node until shutdown, then write ``out`` (module docstring)."""
    cfg.require_topics()
    cfg.sonar.require_mounting()
    check_run_folder(out)
    rospy = import_rospy()
    uri = check_master(rospy)
    rospy.init_node(cfg.ros.node_name, disable_signals=True)
    node = RospyAdapter(rospy, cfg)
    try:
        node.spin()
        node.shutdown()
        job = node.core.finish(Path(out), plot, storage=f"ROS 1 live ({uri})")
    finally:
        rospy.signal_shutdown("linegraph ros: done")
    return job
