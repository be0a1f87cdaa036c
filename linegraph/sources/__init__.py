"""Where the data comes from: each source hands the pipeline a time-ordered event stream.

* ``data`` -- the files that ship in the wheel (simulated scenarios, the marina log bundle)
* ``datasets`` -- the marina log's readers (navigation, sonar, geodesy)
* ``bags`` -- ROS 1 / ROS 2 bags: reading, message conversion, writing
* ``vehicle`` -- your own vehicle's bag as a recording (topics, sonar, navigation)
* ``sim`` -- simulated scenarios, worlds and sonars
* ``marina`` -- the St. Pere Pescador marina log as a recording

A source runs the frontend on its sonar data, and the marina source carries its backend preset
and scores its map, so this group sits above :mod:`linegraph.frontend` and estimation in the
import order (``tests/test_layers.py``) though it comes first in the data flow.
"""
