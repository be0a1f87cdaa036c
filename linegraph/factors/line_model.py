"""The line observation model: predicted line, the four sign configurations, the residual.

A map line ``m = (rho_m, theta_m)`` (frame W) seen from pose ``(x, y, psi)`` is predicted in
the vehicle frame as (SPEC section 2)::

    rho_p   = rho_m - x cos(theta_m) - y sin(theta_m)
    theta_p = theta_m - psi

The sonar reports lines in canonical form (``rho_z >= 0``). A line *cuts* the segment from the
map origin to the vehicle when its signed offsets of vehicle and origin differ in sign; that
test, applied to the measured and the predicted line, gives the four configurations of the
thesis (:func:`configuration`). Which of the two forms of the prediction to compare with is
exactly the one whose normal agrees with the measured normal to within 90 degrees, so the
residual compares against that form (:func:`line_residual`): it equals the four-case rule
wherever the cases are well defined, and it stays continuous where they are not (a line
through the vehicle or the origin), which the case split is not.

Residual ``e = h(pose, m) - z`` with ``h`` the chosen form of the prediction::

    e = (s rho_p - rho_z,  wrap(theta_p + (s < 0) pi - theta_z)),   s = +1 or -1

Jacobians are w.r.t. GTSAM ``Pose2`` local coordinates (a body-frame right perturbation
``pose * Exp([vx, vy, w])``) and the landmark's ``(rho_m, theta_m)``::

    d rho_p   / d(vx, vy, w) = (-cos theta_p, -sin theta_p, 0)
    d theta_p / d(vx, vy, w) = (0, 0, -1)
    d rho_p   / d(rho_m, theta_m) = (1, x sin theta_m - y cos theta_m)
    d theta_p / d(rho_m, theta_m) = (0, 1)

(the first row is multiplied by ``s``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from linegraph.geometry import wrap_angle

HALF_PI = 0.5 * np.pi


def predict_line(pose: Sequence[float], landmark: Sequence[float]) -> np.ndarray:
    """Map line seen from ``pose``, not canonicalised: ``(rho_p, theta_p)``."""
    x, y, psi = pose
    rho_m, theta_m = landmark
    return np.array([rho_m - x * np.cos(theta_m) - y * np.sin(theta_m), wrap_angle(theta_m - psi)])


def cuts_origin_vehicle(pose: Sequence[float], line_vehicle: Sequence[float]) -> bool:
    """Whether a vehicle-frame line separates the vehicle from the map origin.

    Vehicle side: ``rho``; origin side: ``rho + x cos(theta + psi) + y sin(theta + psi)``
    (the source prints ``theta - psi``; with ``theta`` in the vehicle frame it must be ``+``).
    """
    x, y, psi = pose
    rho, theta = line_vehicle
    origin_side = rho + x * np.cos(theta + psi) + y * np.sin(theta + psi)
    return bool(np.sign(rho) * np.sign(origin_side) < 0)


def configuration(pose: Sequence[float], landmark: Sequence[float], measured: Sequence[float]) -> int:
    """The thesis's configuration (1-4) of a measurement against a canonical map line.

    1: neither cuts the origin-vehicle segment; 2: only the map line does; 3: only the
    measured line does; 4: both. ``landmark`` is taken in canonical form (``rho_m >= 0``).
    """
    rho_m, theta_m = landmark
    if rho_m < 0:
        rho_m, theta_m = -rho_m, theta_m + np.pi
    pred = predict_line(pose, (rho_m, theta_m))
    map_cuts = pred[0] < 0
    meas_cuts = cuts_origin_vehicle(pose, measured)
    return {(False, False): 1, (True, False): 2, (False, True): 3, (True, True): 4}[(bool(map_cuts), meas_cuts)]


def line_residual(pose: Sequence[float], landmark: Sequence[float], measured: Sequence[float],
                  pose_coords: str = "local"):
    """Residual of a measured line against a map line, with analytic Jacobians.

    Args:
        pose: ``(x, y, psi)`` of the vehicle in W.
        landmark: ``(rho_m, theta_m)`` in W, in either form.
        measured: ``(rho_z, theta_z)`` in the vehicle frame (canonical, ``rho_z >= 0``;
            the other form works too).
        pose_coords: ``"local"`` for ``H_pose`` w.r.t. ``Pose2`` local coordinates (GTSAM,
            body-frame right perturbation); ``"world"`` for w.r.t. ``(x, y, psi)`` directly
            (the filters' state), where the first row is ``s (-cos theta_m, -sin theta_m, 0)``.

    Returns:
        ``(e, H_pose, H_landmark)``: ``e`` shape (2,), ``H_pose`` (2, 3), ``H_landmark``
        (2, 2). See the module docstring.
    """
    x, y, psi = (float(v) for v in pose)
    rho_m, theta_m = float(landmark[0]), float(landmark[1])
    rho_z, theta_z = float(measured[0]), float(measured[1])
    c, s = np.cos(theta_m), np.sin(theta_m)
    rho_p = rho_m - x * c - y * s
    theta_p = theta_m - psi
    dtheta = wrap_angle(theta_p - theta_z)
    sign = 1.0
    if abs(dtheta) > HALF_PI:
        # The other form of the prediction faces the measured normal.
        sign = -1.0
        dtheta = wrap_angle(dtheta + np.pi)
    e = np.array([sign * rho_p - rho_z, dtheta])
    if pose_coords == "local":
        ca, sa = np.cos(theta_p), np.sin(theta_p)
    elif pose_coords == "world":
        ca, sa = c, s
    else:
        raise ValueError(f"pose_coords must be 'local' or 'world', not {pose_coords!r}")
    H_pose = np.array([[-sign * ca, -sign * sa, 0.0], [0.0, 0.0, -1.0]])
    H_landmark = np.array([[sign, sign * (x * s - y * c)], [0.0, 1.0]])
    return e, H_pose, H_landmark


def single_model_residual(pose: Sequence[float], landmark: Sequence[float], measured: Sequence[float]):
    """The naive model that never flips: ``e = (rho_p - rho_z, wrap(theta_p - theta_z))``.

    Kept only to demonstrate why a line filter without the configuration logic diverges.
    Same return layout as :func:`line_residual`.
    """
    x, y, psi = (float(v) for v in pose)
    rho_m, theta_m = float(landmark[0]), float(landmark[1])
    c, s = np.cos(theta_m), np.sin(theta_m)
    rho_p = rho_m - x * c - y * s
    theta_p = theta_m - psi
    e = np.array([rho_p - float(measured[0]), wrap_angle(theta_p - float(measured[1]))])
    H_pose = np.array([[-np.cos(theta_p), -np.sin(theta_p), 0.0], [0.0, 0.0, -1.0]])
    H_landmark = np.array([[1.0, x * s - y * c], [0.0, 1.0]])
    return e, H_pose, H_landmark


def expected_measurement(pose: Sequence[float], landmark: Sequence[float]) -> np.ndarray:
    """Canonical vehicle-frame line a perfect sensor at ``pose`` would report for ``landmark``."""
    rho, theta = predict_line(pose, landmark)
    if rho < 0:
        rho, theta = -rho, theta + np.pi
    return np.array([rho, wrap_angle(theta)])
