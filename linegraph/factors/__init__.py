"""Line observation model and GTSAM factors.

* :func:`line_residual` -- residual and analytic Jacobians of a measured line vs a map line
* :func:`configuration` -- which of the thesis's four sign configurations applies
* :func:`LineFactor`, :func:`HeadingFactor`, :func:`odometry_factor` -- GTSAM factors
* :class:`OdometryPreintegrator`, :func:`motion_model` -- exact-arc odometry
"""

from linegraph.factors.gtsam_factors import HeadingFactor, LineFactor, line_noise_model, odometry_factor
from linegraph.factors.line_model import (
    configuration,
    cuts_origin_vehicle,
    expected_measurement,
    line_residual,
    predict_line,
    single_model_residual,
)
from linegraph.factors.odometry import OdometryPreintegrator, body_increment, motion_model

__all__ = [
    "HeadingFactor", "LineFactor", "line_noise_model", "odometry_factor",
    "configuration", "cuts_origin_vehicle", "expected_measurement", "line_residual", "predict_line",
    "single_model_residual", "OdometryPreintegrator", "body_increment", "motion_model",
]
