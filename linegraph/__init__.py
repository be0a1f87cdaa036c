"""linegraph: factor-graph SLAM with sonar line landmarks for structured underwater places.

Layers, lowest first; a module imports only its own layer and lower ones, not even inside
functions (``tests/test_layers.py`` holds the order):

* :mod:`linegraph.geometry`, :mod:`linegraph.line_model`, :mod:`linegraph.robust` -- SE(2), lines and
  segments; the one line observation model and the robust kernels (numpy only)
* :mod:`linegraph.stream`, :mod:`linegraph.recording` -- the events every backend consumes, the
  estimate it exposes, and what a source hands the pipeline
* :mod:`linegraph.factors` (GTSAM factors), :mod:`linegraph.frontend` (sonar simulation, image
  processing, line extraction), :mod:`linegraph.datasets` (log loaders), :mod:`linegraph.bags`
  (ROS 1 / ROS 2 bags: reading, message conversion, writing)
* :mod:`linegraph.sim` (simulated scenarios), :mod:`linegraph.backends` (dead reckoning,
  iSAM2, batch, EKF, UKF), :mod:`linegraph.mapping` (GM-PHD, KF), :mod:`linegraph.attention`
  (salience, PTU, policies), :mod:`linegraph.marina` (the marina log as a recording)
* :mod:`linegraph.pipeline` -- one loop, one evaluator, one writer, one job
* :mod:`linegraph.jobs`, :mod:`linegraph.experiments`, :mod:`linegraph.bench`,
  :mod:`linegraph.studies`, :mod:`linegraph.cli` -- commands, experiments, benchmarks, figures

The method (conventions, models, equations, parameters) is in ``docs/METHOD.md``.
"""

__version__ = "0.2.0"
