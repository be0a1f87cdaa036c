"""GTSAM factors for line landmarks, compass heading and preintegrated odometry.

Landmarks are stored in ``gtsam.Values`` as 2-vectors ``(rho, theta)``
(``values.insert(key, np.array([rho, theta]))``); poses as ``gtsam.Pose2``.

``gtsam.CustomFactor`` calls back into Python with a list ``H`` that must receive 2-D
float arrays of exactly (error dim, variable dof). A wrong shape, a 1-D array, a non-finite
entry or an unfilled slot crashes the interpreter inside GTSAM, so every Jacobian goes
through :func:`_checked` first, which raises a Python exception instead (those propagate
cleanly out of GTSAM).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from linegraph.errors import DataError
from linegraph.factors.odometry import OdometryPreintegrator
from linegraph.geometry import wrap_angle
from linegraph.line_model import linearise
from linegraph.robust import ROBUST_K, check_kernel


def _gtsam():
    # Imported lazily: gtsam's import costs ~0.3 s and the geometry layer must not need it.
    import gtsam

    return gtsam


def _checked(J: np.ndarray, rows: int, cols: int, what: str) -> np.ndarray:
    J = np.ascontiguousarray(J, dtype=np.float64)
    if J.shape != (rows, cols):
        raise DataError(f"{what}: Jacobian has shape {J.shape}, expected ({rows}, {cols})")
    if not np.all(np.isfinite(J)):
        raise DataError(f"{what}: non-finite Jacobian")
    return J


def line_noise_model(R: np.ndarray, robust: str | None = None, robust_k: float | None = None):
    """Gaussian noise model from a 2x2 line covariance, optionally wrapped in a robust kernel.

    ``robust`` is ``None``, ``"huber"`` or ``"cauchy"``; ``robust_k`` defaults to the kernel's
    95%-efficiency constant on whitened residuals (:data:`linegraph.robust.ROBUST_K`).
    """
    gtsam = _gtsam()
    R = np.asarray(R, dtype=float)
    if R.shape != (2, 2) or not np.all(np.isfinite(R)):
        raise DataError(f"line covariance must be a finite 2x2 matrix, got {R!r}")
    R = 0.5 * (R + R.T)
    if np.linalg.eigvalsh(R)[0] <= 0:
        raise DataError(f"line covariance is not positive definite: {R.tolist()}")
    base = gtsam.noiseModel.Gaussian.Covariance(R)
    if robust is None:
        return base
    check_kernel(robust, DataError)
    est = gtsam.noiseModel.mEstimator
    k = ROBUST_K[robust] if robust_k is None else robust_k
    kernel = (est.Huber if robust == "huber" else est.Cauchy).Create(k)
    return gtsam.noiseModel.Robust.Create(kernel, base)


def LineFactor(pose_key: int, landmark_key: int, measured: Sequence[float], noise_model):
    """A factor between a ``Pose2`` and a line landmark ``(rho, theta)`` in W.

    Error ``e = h(pose, landmark) - measured`` and its analytic Jacobians in ``Pose2`` local
    coordinates: :func:`linegraph.line_model.linearise` (four configurations).
    """
    gtsam = _gtsam()
    z = np.array(measured, dtype=float)
    if z.shape != (2,) or not np.all(np.isfinite(z)):
        raise DataError(f"measured line must be a finite (rho, theta), got {measured!r}")

    def error(this, values, H):
        pose = values.atPose2(this.keys()[0])
        lm = values.atVector(this.keys()[1])
        e, Hp, Hl = linearise((pose.x(), pose.y(), pose.theta()), lm, z)
        if H is not None:
            H[0] = _checked(Hp, 2, 3, "LineFactor pose")
            H[1] = _checked(Hl, 2, 2, "LineFactor landmark")
        return e

    return gtsam.CustomFactor(noise_model, [pose_key, landmark_key], error)


def HeadingFactor(pose_key: int, psi: float, sigma: float):
    """Compass unary factor: ``e = wrap(psi_pose - psi_measured)``, ``H = [0, 0, 1]``."""
    gtsam = _gtsam()
    if not (np.isfinite(psi) and np.isfinite(sigma)) or sigma <= 0:
        raise DataError(f"bad heading measurement psi={psi}, sigma={sigma}")
    psi = float(psi)
    H_pose = np.array([[0.0, 0.0, 1.0]])

    def error(this, values, H):
        pose = values.atPose2(this.keys()[0])
        if H is not None:
            H[0] = H_pose.copy()
        return np.array([wrap_angle(pose.theta() - psi)])

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, float(sigma)), [pose_key], error)


def odometry_factor(key_a: int, key_b: int, pre: OdometryPreintegrator):
    """``BetweenFactorPose2`` from a preintegrated interval, noise in ``Pose2`` local coordinates."""
    gtsam = _gtsam()
    dx, dy, dpsi = pre.delta
    noise = gtsam.noiseModel.Gaussian.Covariance(pre.local_covariance())
    return gtsam.BetweenFactorPose2(key_a, key_b, gtsam.Pose2(dx, dy, dpsi), noise)


def ScaledOdometryFactor(key_a: int, key_b: int, key_scale: int, pre: OdometryPreintegrator):
    """Between factor whose measured translation is scaled by an unknown odometry scale ``s``
    (a DVL scale-factor error), estimated jointly from the line landmarks.

    ``e = Log(M(s)^-1 (X_a^-1 X_b))`` with ``M(s) = Pose2(s dx, s dy, dpsi)``; the scale is a
    1-vector. Jacobians by the chain rule through GTSAM's own ``between`` / ``Logmap``
    derivatives, and ``dM/ds = (R(dpsi)^T (dx, dy), 0)`` in ``M``'s local coordinates.
    """
    gtsam = _gtsam()
    dx, dy, dpsi = (float(v) for v in pre.delta)
    noise = gtsam.noiseModel.Gaussian.Covariance(pre.local_covariance())
    c, s_ = np.cos(dpsi), np.sin(dpsi)
    dM_ds = np.array([[c * dx + s_ * dy], [-s_ * dx + c * dy], [0.0]])

    def error(this, values, H):
        ka, kb, ks = this.keys()
        xa, xb = values.atPose2(ka), values.atPose2(kb)
        scale = float(values.atVector(ks)[0])
        Ha = np.zeros((3, 3), order="F")
        Hb = np.zeros((3, 3), order="F")
        Z = xa.between(xb, Ha, Hb)
        M = gtsam.Pose2(scale * dx, scale * dy, dpsi)
        HM = np.zeros((3, 3), order="F")
        HZ = np.zeros((3, 3), order="F")
        E = M.between(Z, HM, HZ)
        HL = np.zeros((3, 3), order="F")
        e = gtsam.Pose2.Logmap(E, HL)
        if H is not None:
            H[0] = _checked(HL @ HZ @ Ha, 3, 3, "ScaledOdometryFactor pose a")
            H[1] = _checked(HL @ HZ @ Hb, 3, 3, "ScaledOdometryFactor pose b")
            H[2] = _checked(HL @ HM @ dM_ds, 3, 1, "ScaledOdometryFactor scale")
        return np.asarray(e, dtype=float)

    return gtsam.CustomFactor(noise, [key_a, key_b, key_scale], error)
