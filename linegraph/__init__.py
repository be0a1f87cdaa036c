"""linegraph: factor-graph SLAM with sonar line landmarks for structured underwater places.

Folders follow the data flow -- sources, frontend, estimation, evaluation, attention,
applications -- over a root of basics every stage shares. A module imports only its own layer
and lower ones, not even inside functions; the import order, lowest first
(``tests/test_layers.py`` holds it):

* the root: :mod:`linegraph.errors`, :mod:`linegraph.limits`, :mod:`linegraph.config`,
  :mod:`linegraph.outdir`, ``linegraph.jsonio``, ``linegraph.plotting``;
  :mod:`linegraph.geometry`, :mod:`linegraph.line_model`, :mod:`linegraph.robust` -- SE(2), lines
  and segments; the one line observation model and the robust kernels (numpy only);
  :mod:`linegraph.stream`, :mod:`linegraph.recording` -- the events every backend consumes, the
  estimate it exposes, and what a source hands the pipeline
* :mod:`linegraph.factors` (GTSAM factors), :mod:`linegraph.frontend` (sonar simulation, image
  processing, line extraction)
* ``linegraph.estimation`` -- :mod:`linegraph.estimation.backends` (dead reckoning, iSAM2, batch,
  EKF, UKF), ``linegraph.estimation.mapping`` (GM-PHD, KF, map quality),
  :mod:`linegraph.estimation.loop` (the one loop)
* ``linegraph.sources`` -- ``data`` (shipped files), :mod:`linegraph.sources.datasets` (log
  loaders), :mod:`linegraph.sources.bags` (ROS 1 / ROS 2 bags), :mod:`linegraph.sources.vehicle`
  (your bag), ``sim`` (simulated scenarios), ``marina`` (the marina log as a recording); a source
  runs the frontend, and the marina source carries its backend preset, hence above both
* ``linegraph.evaluation`` -- :mod:`linegraph.evaluation.evaluate`, :mod:`linegraph.evaluation.gis`,
  :mod:`linegraph.evaluation.outputs` (scores and the run folder)
* :mod:`linegraph.attention` (salience, PTU, policies)
* ``linegraph.apps`` -- ``commandline``, :mod:`linegraph.apps.pipeline` (one job),
  :mod:`linegraph.apps.online`, ``jobs``, :mod:`linegraph.apps.ros`, ``experiments``, ``bench``,
  ``studies``, ``cli`` -- commands, experiments, benchmarks, figures

The method (conventions, models, equations, parameters) is in ``docs/METHOD.md``.
"""

__version__ = "0.2.0"
