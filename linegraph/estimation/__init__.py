"""From events to an estimate: the backends, the mappers and the one loop that feeds them.

* ``backends`` -- dead reckoning, iSAM2, batch, EKF, UKF; association, merging
* ``mapping`` -- GM-PHD and KF line mappers on known poses; map quality without truth
* ``loop`` -- one loop feeds a time-ordered event stream to any backend, with hooks

The GTSAM factors the graph backends use are :mod:`linegraph.factors`, one layer lower.
"""
