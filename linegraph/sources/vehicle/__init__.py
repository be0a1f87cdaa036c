"""Your own vehicle: a bag's (or a live node's) samples as the events every backend takes.

* :mod:`.config` -- :class:`VehicleConfig`: topics by role, the sonar's mounting, and the
  defaults of everything else (``linegraph run --config vehicle.toml``; docs/OWN_DATA.md).
* :mod:`.navigation` -- velocity and IMU samples as controls and compass headings (the
  compass's bias allowed for, the same for every backend).
* :mod:`.sonar` -- multibeam frames, MSIS pings (sectors, motion-compensated) and point clouds
  as keyframes.
* :mod:`.events` -- :class:`VehicleEvents`: samples in arrival order, events in time order.
* :mod:`.source` -- :func:`bag_recording`: a ROS 1 / ROS 2 bag as a recording.
"""

from linegraph.sources.vehicle.config import NavigationConfig, SonarConfig, TopicsConfig, VehicleConfig
from linegraph.sources.vehicle.events import VehicleEvents
from linegraph.sources.vehicle.source import NoLinesWarning, bag_recording

__all__ = ["NavigationConfig", "SonarConfig", "TopicsConfig", "VehicleConfig", "VehicleEvents",
           "NoLinesWarning", "bag_recording"]
