"""The SLAM as a ROS node: ``linegraph ros``.

:mod:`linegraph.apps.ros.core` is the node without middleware (messages in, rosbags messages out,
the run folder at the end), :mod:`linegraph.apps.ros.intake` its queue and drop rule,
:mod:`linegraph.apps.ros.messages` the outputs, and :mod:`linegraph.apps.ros.rospy_node` the ROS 1
adapter, the one module that imports rospy (inside a function, only for this command).
docs/OWN_DATA.md shows the ROS 2 (rclpy) adapter around the same core.
"""
