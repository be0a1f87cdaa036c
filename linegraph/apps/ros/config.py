"""What ``linegraph ros`` runs: ``linegraph run``'s config (vehicle, backend) and a ``[ros]`` section."""

from __future__ import annotations

from dataclasses import dataclass, field

from linegraph.errors import ConfigError
from linegraph.apps.jobs.run import RunConfig


@dataclass(frozen=True)
class RosSettings:
    """The node's own settings (``[ros]`` in the vehicle config)."""

    #: the node's name in the ROS graph (rosnode list), and the run folder's source label
    node_name: str = "linegraph"
    #: the outputs' namespace: pose, path, walls and diagnostics are published under it
    namespace: str = "/linegraph"
    #: sonar messages that may wait for the SLAM before the oldest is dropped: 50 is 5 s of a
    #: 10-Hz multibeam, several times the longest iSAM2 stall measured online (the harbour bag,
    #: docs/RESULTS.md), so only a node that falls behind for good drops frames
    sonar_queue: int = 50
    #: s of message time between refreshes of path, walls and diagnostics: each is the whole
    #: estimate, whose cost grows with the keyframes; one a second is what rviz shows anyway
    map_period: float = 1.0

    def __post_init__(self) -> None:
        if not self.sonar_queue >= 1:
            raise ConfigError(f"ros.sonar_queue must be at least 1, got {self.sonar_queue!r}")
        if not self.map_period >= 0:
            raise ConfigError(f"ros.map_period must be >= 0 s, got {self.map_period!r}")
        if not self.namespace.startswith("/"):
            raise ConfigError(f"ros.namespace must start with '/', got {self.namespace!r}")


@dataclass(frozen=True)
class RosConfig(RunConfig):
    """``linegraph run``'s vehicle and backend settings, and the node's (:class:`RosSettings`)."""

    #: the node's settings
    ros: RosSettings = field(default_factory=RosSettings)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.stamp != "header":
            # OnlineSlam times every message by its header stamp; a live node has no record times
            raise ConfigError(f"stamp = {self.stamp!r}: linegraph ros times messages by their header stamps "
                              "(stamp = \"header\"); a driver that leaves them unset needs a bag and linegraph run")
