"""GTSAM factors and odometry.

* :func:`LineFactor`, :func:`KeyframeLinesFactor`, :func:`HeadingFactor`, :func:`odometry_factor` -- GTSAM factors
* :class:`OdometryPreintegrator`, :func:`motion_model` -- exact-arc odometry

The line observation model the line factor evaluates lives in :mod:`linegraph.line_model`.
"""

from linegraph.factors.gtsam_factors import (HeadingFactor, KeyframeLinesFactor, LineFactor, line_noise_model,
                                             odometry_factor)
from linegraph.factors.odometry import OdometryPreintegrator, body_increment, body_velocity, motion_model

__all__ = [
    "HeadingFactor", "KeyframeLinesFactor", "LineFactor", "line_noise_model", "odometry_factor",
    "OdometryPreintegrator", "body_increment", "body_velocity", "motion_model",
]
