"""What a person runs: the command line, jobs, experiments, the online and ROS front ends.

* ``commandline`` -- the typed ``--config`` / ``--set`` flags every command shares
* ``pipeline`` -- one job: a recording through a backend, the DR baseline, the scores, the files
* ``online`` -- one message at a time (``OnlineSlam``), as ROS callbacks give them
* ``jobs`` -- ``linegraph simulate``, ``marina`` and ``run``
* ``ros`` -- the SLAM as a ROS 1 node
* ``experiments``, ``bench``, ``studies`` -- the thesis's experiments, benchmarks and figures
* ``cli`` -- the ``linegraph`` command
"""
