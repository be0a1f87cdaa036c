"""linegraph: factor-graph SLAM with sonar line landmarks for structured underwater places.

Layers, lowest first (a layer never imports a higher one):

* :mod:`linegraph.geometry` -- lines, segments, SE(2) helpers (numpy only)
* :mod:`linegraph.line_model` -- the line observation model, its Jacobians and ``g(z)``;
  :mod:`linegraph.robust` -- the robust kernels (numpy only)
* :mod:`linegraph.factors` -- GTSAM factors and odometry
* :mod:`linegraph.frontend` -- sonar simulation, image processing, line extraction
* :mod:`linegraph.backends` -- dead reckoning, iSAM2, batch (and the filters)
* :mod:`linegraph.attention` -- salience and pan-tilt control
* :mod:`linegraph.sim`, :mod:`linegraph.evaluation`, :mod:`linegraph.cli`
"""

__version__ = "0.1.0"
