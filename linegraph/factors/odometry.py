"""Motion model (exact arc) and odometry preintegration between keyframes (docs/METHOD.md §1).

Control ``u = (v_x, v_y, omega)``: body-frame surge, sway and yaw rate, held over a step ``T``.
With ``omega != 0``::

    x'   = x + v_x/omega (sin(psi + omega T) - sin psi) + v_y/omega (cos(psi + omega T) - cos psi)
    y'   = y + v_x/omega (cos psi - cos(psi + omega T)) + v_y/omega (sin(psi + omega T) - sin psi)
    psi' = psi + omega T

and as ``omega -> 0`` the straight-line limit. The arc terms are written with
``A = sin(omega T)/omega`` and ``B = (1 - cos(omega T))/omega``, whose Taylor series are used
below ``|omega T| < 1e-6`` so there is no 0/0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from linegraph.errors import DataError
from linegraph.geometry import rot2, wrap_angle
from linegraph.limits import MAX_CONTROL_DT, MAX_SPEED, MAX_YAW_RATE

_SMALL = 1e-6


def _arc_coefficients(omega: float, T: float):
    """``A = sin(wT)/w``, ``B = (1 - cos wT)/w`` and their derivatives w.r.t. ``w``."""
    a = omega * T
    if abs(a) < _SMALL:
        A = T * (1.0 - a * a / 6.0)
        B = T * (a / 2.0 - a ** 3 / 24.0)
        dA = T * T * (-a / 3.0)
        dB = T * T * (0.5 - a * a / 8.0)
    else:
        sa, ca = np.sin(a), np.cos(a)
        A = sa / omega
        B = (1.0 - ca) / omega
        dA = (T * ca * omega - sa) / omega ** 2
        dB = (T * sa * omega - (1.0 - ca)) / omega ** 2
    return A, B, dA, dB


def body_increment(u: Sequence[float], T: float):
    """The motion over one step in the frame of the start pose, with its Jacobian w.r.t. ``u``.

    Returns ``(delta, J_u)``: ``delta = (dx, dy, dpsi)`` (3,), ``J_u`` (3, 3).
    """
    vx, vy, omega = (float(v) for v in u)
    A, B, dA, dB = _arc_coefficients(omega, T)
    dx = vx * A - vy * B
    dy = vx * B + vy * A
    J_u = np.array([[A, -B, vx * dA - vy * dB], [B, A, vx * dB + vy * dA], [0.0, 0.0, T]])
    return np.array([dx, dy, omega * T]), J_u


def body_velocity(delta: Sequence[float], T: float) -> np.ndarray:
    """The control ``u = (v_x, v_y, omega)`` held over ``T`` whose arc is ``delta = (dx, dy, dpsi)``
    (in the frame of the start pose): the inverse of :func:`body_increment`::

        omega = dpsi / T,   (v_x, v_y) = [[A, -B], [B, A]]^-1 (dx, dy)

    The matrix has determinant ``A^2 + B^2 = 2 (1 - cos(omega T)) / omega^2 > 0`` for
    ``|dpsi| < 2 pi``: a step of less than a full turn is one arc.
    """
    dx, dy, dpsi = (float(v) for v in delta)
    T = float(T)
    if not T > 0.0 or not abs(dpsi) < 2.0 * math.pi:
        raise DataError(f"body_velocity: T must be > 0 s and |dpsi| < 2 pi, got T={T}, dpsi={dpsi}")
    omega = dpsi / T
    A, B, _, _ = _arc_coefficients(omega, T)
    det = A * A + B * B
    return np.array([(A * dx + B * dy) / det, (A * dy - B * dx) / det, omega])


def motion_model(pose: Sequence[float], u: Sequence[float], T: float):
    """Exact arc motion ``f(pose, u)`` with Jacobians ``F_x`` (3x3) and ``F_u`` (3x3).

    All in world coordinates ``(x, y, psi)`` (the filters' state).
    """
    x, y, psi = (float(v) for v in pose)
    delta, J_u = body_increment(u, T)
    R = rot2(psi)
    dp = R @ delta[:2]
    new = np.array([x + dp[0], y + dp[1], wrap_angle(psi + delta[2])])
    F_x = np.eye(3)
    F_x[0, 2] = -dp[1]
    F_x[1, 2] = dp[0]
    F_u = np.zeros((3, 3))
    F_u[:2] = R @ J_u[:2]
    F_u[2] = J_u[2]
    return new, F_x, F_u


def motion_batch(poses: np.ndarray, u: np.ndarray, T: float) -> np.ndarray:
    """:func:`motion_model`'s pose for ``k`` poses ``(k, 3)`` and controls ``(k, 3)`` at once
    (psi wrapped; no Jacobians): the UKF's sigma points.

    ``dx_body = v_x A - v_y B``, ``dy_body = v_x B + v_y A`` with ``A = sin(wT)/w``,
    ``B = (1 - cos wT)/w`` (Taylor series below ``|wT| < 1e-6``), rotated by ``psi`` -- the
    arc of :func:`body_increment`, elementwise.
    """
    poses = np.atleast_2d(poses)
    u = np.broadcast_to(np.atleast_2d(u), poses.shape)
    vx, vy, w = u[:, 0], u[:, 1], u[:, 2]
    a = w * T
    small = np.abs(a) < _SMALL
    w_safe = np.where(small, 1.0, w)
    A = np.where(small, T * (1.0 - a * a / 6.0), np.sin(a) / w_safe)
    B = np.where(small, T * (a / 2.0 - a ** 3 / 24.0), (1.0 - np.cos(a)) / w_safe)
    dx = vx * A - vy * B
    dy = vx * B + vy * A
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = np.empty_like(poses, dtype=float)
    out[:, 0] = poses[:, 0] + c * dx - s * dy
    out[:, 1] = poses[:, 1] + s * dx + c * dy
    out[:, 2] = wrap_angle(poses[:, 2] + a)
    return out


def _checked_sample(u, T, Q):
    """``(u, T, Q)`` as float arrays, refused (one line, naming the argument) unless ``u`` is 3
    velocities within :data:`~linegraph.limits.MAX_SPEED` / ``MAX_YAW_RATE``, ``T`` in
    ``[0, MAX_CONTROL_DT]`` and ``Q`` a finite 3x3: bounded inputs cannot overflow the arc
    integration (the events check the same, this guards direct callers)."""
    try:
        u, Q, T = np.asarray(u, dtype=float), np.asarray(Q, dtype=float), float(T)
    except (TypeError, ValueError):
        raise DataError("odometry: the control u, T and Q must be numeric") from None
    if u.shape != (3,) or not (abs(u[0]) <= MAX_SPEED and abs(u[1]) <= MAX_SPEED and abs(u[2]) <= MAX_YAW_RATE):
        raise DataError(f"odometry: control u must be 3 finite velocities within +-({MAX_SPEED:g} m/s, {MAX_SPEED:g} m/s, "
                        f"{MAX_YAW_RATE:.3g} rad/s), got shape {u.shape}, largest |u| "
                        f"{float(np.abs(u).max(initial=0.0)):.6g} (linegraph.limits)")
    if not 0.0 <= T <= MAX_CONTROL_DT:
        raise DataError(f"odometry: control interval T = {T:.6g} s is outside [0, {MAX_CONTROL_DT:g}] "
                        "(linegraph.limits.MAX_CONTROL_DT)")
    if Q.shape != (3, 3) or not np.isfinite(Q).all():
        raise DataError(f"odometry: control covariance Q must be a finite 3x3 matrix, got shape {Q.shape}")
    return u, T, Q


@dataclass
class OdometryPreintegrator:
    """Integrates control samples between two keyframes into one relative pose and covariance.

    The relative pose ``(dx, dy, dpsi)`` is in the frame of the first keyframe. Its covariance
    is propagated in those ``(x, y, psi)`` coordinates as ``P' = F_x P F_x^T + F_u Q F_u^T``
    and returned in ``Pose2`` local coordinates (``A P A^T``, ``A = blockdiag(R(dpsi)^T, 1)``),
    which is what ``gtsam.BetweenFactorPose2`` expects.
    """

    delta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    duration: float = 0.0
    samples: int = 0

    def add(self, u: Sequence[float], T: float, Q: np.ndarray) -> None:
        """Add one control ``u`` held for ``T`` seconds with velocity covariance ``Q`` (3x3).

        :func:`motion_model` from ``delta`` written out on Python floats (a sample every
        DVL ping makes this the busiest function of a run: about half the cost of the
        array form, measured side by side); ``F_x`` and ``F_u`` are assembled as there::

            F_x = [[1, 0, -dp_y], [0, 1, dp_x], [0, 0, 1]],   F_u = [[R J_u[:2]], [0, 0, T]]
        """
        u, T, Q = _checked_sample(u, T, Q)
        if T == 0:
            return
        vx, vy, omega = u.tolist()
        x, y, psi = self.delta.tolist()
        A, B, dA, dB = _arc_coefficients(omega, T)
        dx, dy = vx * A - vy * B, vx * B + vy * A
        c, s = math.cos(psi), math.sin(psi)
        dpx, dpy = c * dx - s * dy, s * dx + c * dy
        j02, j12 = vx * dA - vy * dB, vx * dB + vy * dA
        F_x = np.array([[1.0, 0.0, -dpy], [0.0, 1.0, dpx], [0.0, 0.0, 1.0]])
        F_u = np.array([[c * A - s * B, -c * B - s * A, c * j02 - s * j12],
                        [s * A + c * B, -s * B + c * A, s * j02 + c * j12], [0.0, 0.0, T]])
        self.cov = F_x @ self.cov @ F_x.T + F_u @ Q @ F_u.T
        self.delta = np.array([x + dpx, y + dpy, wrap_angle(psi + omega * T)])
        self.duration += T
        self.samples += 1

    def local_covariance(self, floor: float = 1e-9) -> np.ndarray:
        """Covariance in ``Pose2`` local coordinates, symmetrised, with a tiny floor so a
        zero-noise or zero-length interval still gives an invertible noise model."""
        A = np.eye(3)
        A[:2, :2] = rot2(self.delta[2]).T
        C = A @ self.cov @ A.T
        C = 0.5 * (C + C.T)
        return C + floor * np.eye(3)

    def reset(self) -> None:
        self.delta = np.zeros(3)
        self.cov = np.zeros((3, 3))
        self.duration = 0.0
        self.samples = 0
