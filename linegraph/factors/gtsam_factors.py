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
from linegraph.limits import MAX_ANGLE, MAX_COORDINATE, MAX_RANGE, SIGMA_ANGLE_MAX, SIGMA_MIN
from linegraph.line_model import linearise
from linegraph.robust import ROBUST_K, check_kernel
from linegraph.stream import check_line_covariance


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

    ``R`` is checked by :func:`linegraph.stream.check_line_covariance` (finite, positive
    definite, condition number and sigma floor / ceiling of :mod:`linegraph.limits`).
    ``robust`` is ``None``, ``"huber"`` or ``"cauchy"``; ``robust_k`` defaults to the kernel's
    95%-efficiency constant on whitened residuals (:data:`linegraph.robust.ROBUST_K`).
    """
    gtsam = _gtsam()
    R = check_line_covariance(R, "line_noise_model")
    R = 0.5 * (R + R.T)
    base = gtsam.noiseModel.Gaussian.Covariance(R)
    if robust is None:
        return base
    check_kernel(robust, DataError)
    est = gtsam.noiseModel.mEstimator
    try:
        k = float(ROBUST_K[robust] if robust_k is None else robust_k)
    except (TypeError, ValueError):
        raise DataError(f"line_noise_model: robust_k must be a number, got {type(robust_k).__name__}") from None
    if not 0 < k < np.inf:
        raise DataError(f"line_noise_model: robust_k must be a positive finite number, got {k:.6g}")
    kernel = (est.Huber if robust == "huber" else est.Cauchy).Create(k)
    return gtsam.noiseModel.Robust.Create(kernel, base)


def _check_line_noise(noise_model) -> None:
    """A line factor's noise model: 2-dimensional, Gaussian (or a robust kernel on one) whose
    covariance passes :func:`check_line_covariance` -- so no sigma makes the error infinite."""
    gtsam = _gtsam()
    base = noise_model.noise() if isinstance(noise_model, gtsam.noiseModel.Robust) else noise_model
    if not isinstance(base, gtsam.noiseModel.Gaussian) or base.dim() != 2:
        raise DataError(f"LineFactor: the noise model must be a 2-dimensional Gaussian (or a robust kernel on one), "
                        f"got {type(noise_model).__name__}")
    check_line_covariance(base.covariance(), "LineFactor noise model")


def LineFactor(pose_key: int, landmark_key: int, measured: Sequence[float], noise_model):
    """A factor between a ``Pose2`` and a line landmark ``(rho, theta)`` in W.

    Error ``e = h(pose, landmark) - measured`` and its analytic Jacobians in ``Pose2`` local
    coordinates: :func:`linegraph.line_model.linearise` (four configurations).

    Refused at construction (:class:`DataError`): a measured line that is not a finite
    ``(rho, theta)`` within :data:`~linegraph.limits.MAX_RANGE` / ``MAX_ANGLE``, a noise model
    whose covariance fails :func:`~linegraph.stream.check_line_covariance`. The error callback
    raises :class:`DataError` (GTSAM passes it out of ``error``, ``linearize``, LM and iSAM2
    unchanged) when it is evaluated at a pose beyond ``MAX_COORDINATE`` or non-finite, or where
    the residual is (a NaN or absurd landmark): never an infinite or NaN error.
    """
    gtsam = _gtsam()
    try:
        z = np.array(measured, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"LineFactor: measured must be a numeric (rho, theta), got {type(measured).__name__}") from None
    if z.shape != (2,) or not (abs(z[0]) <= MAX_RANGE and abs(z[1]) <= MAX_ANGLE):
        raise DataError(f"LineFactor: measured must be a finite (rho, theta) with |rho| <= {MAX_RANGE:g} m and "
                        f"|theta| <= {MAX_ANGLE:g} rad, got shape {z.shape} "
                        f"({np.count_nonzero(~np.isfinite(z))} non-finite) (linegraph.limits)")
    _check_line_noise(noise_model)

    def error(this, values, H):
        pose = values.atPose2(this.keys()[0])
        x, y = pose.x(), pose.y()
        if not (abs(x) <= MAX_COORDINATE and abs(y) <= MAX_COORDINATE):  # also NaN: two comparisons
            raise DataError(f"LineFactor: evaluated at a pose (x, y) = ({x:.6g}, {y:.6g}) that is not finite "
                            f"or beyond {MAX_COORDINATE:g} m (linegraph.limits.MAX_COORDINATE)")
        lm = values.atVector(this.keys()[1])
        e, Hp, Hl = linearise((x, y, pose.theta()), lm, z)  # raises on a NaN or absurd residual
        if H is not None:
            H[0] = _checked(Hp, 2, 3, "LineFactor pose")
            H[1] = _checked(Hl, 2, 2, "LineFactor landmark")
        return e

    return gtsam.CustomFactor(noise_model, [pose_key, landmark_key], error)


def HeadingFactor(pose_key: int, psi: float, sigma: float):
    """Compass unary factor: ``e = wrap(psi_pose - psi_measured)``, ``H = [0, 0, 1]``.

    ``psi`` within :data:`~linegraph.limits.MAX_ANGLE`, ``sigma`` within
    ``[SIGMA_MIN, SIGMA_ANGLE_MAX]``; the callback raises :class:`DataError` at a
    non-finite pose angle instead of returning a NaN error.
    """
    gtsam = _gtsam()
    try:
        psi, sigma = float(psi), float(sigma)
    except (TypeError, ValueError):
        raise DataError("HeadingFactor: psi and sigma must be numbers") from None
    if not (abs(psi) <= MAX_ANGLE and SIGMA_MIN <= sigma <= SIGMA_ANGLE_MAX):
        raise DataError(f"HeadingFactor: bad heading measurement psi = {psi:.6g} rad, sigma = {sigma:.6g} rad "
                        f"(|psi| <= {MAX_ANGLE:g}, sigma in [{SIGMA_MIN:g}, {SIGMA_ANGLE_MAX:g}]; linegraph.limits)")
    H_pose = np.array([[0.0, 0.0, 1.0]])

    def error(this, values, H):
        pose = values.atPose2(this.keys()[0])
        e = wrap_angle(pose.theta() - psi)
        if not abs(e) <= np.pi:  # NaN
            raise DataError("HeadingFactor: evaluated at a pose with a non-finite angle")
        if H is not None:
            H[0] = H_pose.copy()
        return np.array([e])

    return gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(1, sigma), [pose_key], error)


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
        if not np.isfinite(scale):
            raise DataError("ScaledOdometryFactor: evaluated at a non-finite odometry scale")
        Ha = np.zeros((3, 3), order="F")
        Hb = np.zeros((3, 3), order="F")
        Z = xa.between(xb, Ha, Hb)
        M = gtsam.Pose2(scale * dx, scale * dy, dpsi)
        HM = np.zeros((3, 3), order="F")
        HZ = np.zeros((3, 3), order="F")
        E = M.between(Z, HM, HZ)
        HL = np.zeros((3, 3), order="F")
        e = gtsam.Pose2.Logmap(E, HL)
        if not np.all(np.isfinite(e)):
            raise DataError("ScaledOdometryFactor: evaluated at non-finite poses")
        if H is not None:
            H[0] = _checked(HL @ HZ @ Ha, 3, 3, "ScaledOdometryFactor pose a")
            H[1] = _checked(HL @ HZ @ Hb, 3, 3, "ScaledOdometryFactor pose b")
            H[2] = _checked(HL @ HM @ dM_ds, 3, 1, "ScaledOdometryFactor scale")
        return np.asarray(e, dtype=float)

    return gtsam.CustomFactor(noise, [key_a, key_b, key_scale], error)


def LineEqualityFactor(key_a: int, key_b: int, flip: bool, sigma: Sequence[float] = (1e-3, 1e-3)):
    """Two line landmarks that are one wall: ``e = (rho_a - s rho_b, wrap(theta_a - theta_b - f pi))``.

    ``flip`` says that ``b`` is stored in the other branch of the same line,
    ``(rho, theta) ~ (-rho, theta + pi)``: then ``s = -1``, ``f = 1``, else ``s = 1``, ``f = 0``
    (fixed when the merge is made). Jacobians ``I`` and ``-diag(s, 1)``. ``sigma`` (m, rad)
    is tight: the two landmarks become one in everything but their keys.
    """
    gtsam = _gtsam()
    s, shift = (-1.0, np.pi) if flip else (1.0, 0.0)
    Ha, Hb = np.eye(2), -np.diag([s, 1.0])

    def error(this, values, H):
        a, b = values.atVector(this.keys()[0]), values.atVector(this.keys()[1])
        e = np.array([a[0] - s * b[0], wrap_angle(a[1] - b[1] - shift)])
        if not np.all(np.isfinite(e)):
            raise DataError("LineEqualityFactor: evaluated at a non-finite landmark")
        if H is not None:
            H[0] = Ha.copy()
            H[1] = Hb.copy()
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigma, dtype=float)), [key_a, key_b], error)
