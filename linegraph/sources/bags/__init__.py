"""ROS bags in: read ROS 1 bags and ROS 2 bags (sqlite3 or MCAP) with rosbags, no ROS install.

* :mod:`.reader` -- :func:`bag_info` (what a bag holds; ``linegraph bag-info``),
  :func:`read_messages` / :func:`read_topic` (deserialized messages, header-stamped, in bag
  order) and :func:`read_samples` (the same as typed samples, by role).
* :mod:`.messages` -- the typed, self-validating samples (:class:`SonarFrame`,
  :class:`SonarPing`, :class:`SonarImage`, :class:`SonarPoints`, :class:`BodyVelocity`, :class:`ImuSample`,
  :class:`PanSample`, :class:`TruthSample`) and their converters, REP-103 conventions.
* :mod:`.write` -- :func:`write_bag` and one array constructor per message type, for tests and
  simulated vehicles.
* :mod:`.images` / :mod:`.msgdefs` -- polar sonar images out of ``ProjectedSonarImage``,
  ``Image`` and ``CompressedImage``, and the ``.msg`` definitions registered with rosbags.
* :mod:`.errors` -- :class:`BagError`, the one-line error naming the bag.

rosbags is imported only when a bag is read or written.
"""

from linegraph.sources.bags.errors import BagError
from linegraph.sources.bags.images import SonarImageGeometry
from linegraph.sources.bags.messages import (ROLE_TYPES, BodyVelocity, Converter, ImuSample, PanSample, Sample, SonarFrame,
                                     SonarImage, SonarPing, SonarPoints, TruthSample)
from linegraph.sources.bags.reader import (BagInfo, TopicSummary, bag_info, open_bag, read_messages, read_samples,
                                   read_topic)
from linegraph.sources.bags.write import (FORMATS, Topic, imus, joint_states, laser_scans, nav_sat_fixes, odometry,
                                  point_clouds, poses, projected_sonar_images, sonar_image_msgs, sonar_pings, twists,
                                  write_bag)

__all__ = [
    "BagError", "ROLE_TYPES", "BodyVelocity", "Converter", "ImuSample", "PanSample", "Sample", "SonarFrame",
    "SonarPing", "SonarPoints", "TruthSample", "BagInfo", "TopicSummary", "bag_info", "open_bag",
    "read_messages", "read_samples", "read_topic", "FORMATS", "Topic", "imus", "joint_states", "laser_scans",
    "nav_sat_fixes", "odometry", "point_clouds", "poses", "sonar_pings", "twists", "write_bag",
    "SonarImage", "SonarImageGeometry", "projected_sonar_images", "sonar_image_msgs",
]
