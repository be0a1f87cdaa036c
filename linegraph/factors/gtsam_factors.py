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
from linegraph.line_model import from_anchor, linearise_rows
from linegraph.robust import ROBUST_K, check_kernel, robust_weight
from linegraph.stream import check_line_covariance


def _gtsam():
    # Imported lazily: gtsam's import costs ~0.3 s and the geometry layer must not need it.
    import gtsam

    return gtsam


def _checked(J: np.ndarray, rows: int, cols: int, what: str, finite: bool = False) -> np.ndarray:
    """``J`` as GTSAM takes it, or :class:`DataError` when its shape is not ``(rows, cols)`` or
    an entry is not finite (``finite=True``: the caller has tested the entries already)."""
    J = np.ascontiguousarray(J, dtype=np.float64)
    if J.shape != (rows, cols):
        raise DataError(f"{what}: Jacobian has shape {J.shape}, expected ({rows}, {cols})")
    if not finite and not np.isfinite(J).all():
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


def _measured_line(measured, what: str) -> np.ndarray:
    """``measured`` as a finite ``(rho, theta)`` within the limits, else :class:`DataError`."""
    try:
        z = np.array(measured, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{what}: measured must be a numeric (rho, theta), got {type(measured).__name__}") from None
    if z.shape != (2,) or not (abs(z[0]) <= MAX_RANGE and abs(z[1]) <= MAX_ANGLE):
        raise DataError(f"{what}: measured must be a finite (rho, theta) with |rho| <= {MAX_RANGE:g} m and "
                        f"|theta| <= {MAX_ANGLE:g} rad, got shape {z.shape} "
                        f"({np.count_nonzero(~np.isfinite(z))} non-finite) (linegraph.limits)")
    return z


def _pose_xy(pose, what: str) -> tuple[float, float]:
    """The pose's ``(x, y)``, or :class:`DataError` when not finite or beyond ``MAX_COORDINATE``."""
    x, y = pose.x(), pose.y()
    if not (abs(x) <= MAX_COORDINATE and abs(y) <= MAX_COORDINATE):  # also NaN: two comparisons
        raise DataError(f"{what}: evaluated at a pose (x, y) = ({x:.6g}, {y:.6g}) that is not finite "
                        f"or beyond {MAX_COORDINATE:g} m (linegraph.limits.MAX_COORDINATE)")
    return x, y


def _anchored_rows(p, lm_a, anchor, z):
    """``(e, H_pose, H_l)`` of :func:`linearise_rows` (Python lists) for a landmark kept
    relative to ``anchor``: the W line ``m = from_anchor(anchor, l)`` and ``H_l = H_m J``
    (``J`` the identity but for ``J01``, so only the angle column changes:
    ``H_m[:, 0] J01 + H_m[:, 1]``). The keyframe factor stacks these for all its lines."""
    if anchor is None:
        return linearise_rows(p, lm_a, z)
    m, (j01,) = from_anchor(anchor, lm_a)
    e, hp, hm = linearise_rows(p, m, z)  # p, m, z tuples of floats: line_model's cheapest path
    return e, hp, [[hm[0][0], hm[0][1] + hm[0][0] * j01], [hm[1][0], hm[1][1] + hm[1][0] * j01]]


def _anchored_linearise(p, lm_a, anchor, z):
    """:func:`_anchored_rows` as arrays ``(2,)``, ``(2, 3)``, ``(2, 2)`` (one line's factor)."""
    return tuple(np.array(rows, dtype=float) for rows in _anchored_rows(p, lm_a, anchor, z))


def _anchor(anchor, what: str):
    """``None`` for the origin (no transform), else the anchor as two finite floats."""
    if anchor is None:
        return None
    try:
        ax, ay = (float(v) for v in anchor)
    except (TypeError, ValueError):
        raise DataError(f"{what}: an anchor is a point (x, y), got {anchor!r}") from None
    if not (abs(ax) <= MAX_COORDINATE and abs(ay) <= MAX_COORDINATE):
        raise DataError(f"{what}: anchor ({ax:.6g}, {ay:.6g}) is not finite or beyond {MAX_COORDINATE:g} m")
    return None if ax == 0.0 and ay == 0.0 else (ax, ay)


def LineFactor(pose_key: int, landmark_key: int, measured: Sequence[float], noise_model, anchor=None):
    """A factor between a ``Pose2`` and a line landmark ``(rho, theta)`` in W, or relative to
    an ``anchor`` point of W (:func:`linegraph.line_model.from_anchor`; None: the origin).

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
    z = _measured_line(measured, "LineFactor")
    _check_line_noise(noise_model)
    anchor = _anchor(anchor, "LineFactor")

    def error(this, values, H):
        pose = values.atPose2(this.keys()[0])
        x, y = _pose_xy(pose, "LineFactor")
        lm = values.atVector(this.keys()[1])
        e, Hp, Hl = _anchored_linearise((x, y, pose.theta()), lm, anchor, z)  # raises on a NaN or absurd residual
        if H is not None:
            H[0] = _checked(Hp, 2, 3, "LineFactor pose")
            H[1] = _checked(Hl, 2, 2, "LineFactor landmark")
        return e

    return gtsam.CustomFactor(noise_model, [pose_key, landmark_key], error)


def _whitener(R: np.ndarray) -> np.ndarray:
    """Upper-triangular ``W`` with ``W^T W = R^-1`` (what a Gaussian noise model whitens by)."""
    return np.linalg.cholesky(np.linalg.inv(R)).T


def KeyframeLinesFactor(pose_key: int, landmark_keys: Sequence[int], measured: Sequence, covariances: Sequence,
                        robust: str | None = None, anchors: Sequence | None = None):
    """All the line observations of one keyframe as one factor: one Python call per
    linearisation instead of one per line.

    Line ``i`` (landmark ``landmark_keys[i]``, measured ``z_i``, covariance ``R_i``) contributes
    the rows ``s_i W_i e_i`` (``e_i`` of :func:`LineFactor`, ``W_i^T W_i = R_i^-1``) and their
    Jacobians ``s_i W_i H_i``, with ``s_i = sqrt(w(|W_i e_i|))`` the robust kernel's weight
    (:func:`linegraph.robust.robust_weight`; 1 without a kernel) -- exactly what GTSAM's robust
    noise model does to each line's whitened system, so the linear system equals the one
    :func:`LineFactor` per line gives. Without a kernel the factor's error
    ``0.5 sum |W_i e_i|^2`` is theirs too; with one it is ``0.5 sum w_i |W_i e_i|^2``, not the
    kernel's loss, so only a solver that never compares errors (iSAM2) may use it with a
    kernel. Two lines on one landmark share its key; ``anchors[i]`` is line ``i``'s landmark's
    anchor (:func:`LineFactor`; None: all at the origin). Checks as :func:`LineFactor`.
    """
    gtsam = _gtsam()
    n = len(measured)
    if n == 0 or len(landmark_keys) != n or len(covariances) != n:
        raise DataError(f"KeyframeLinesFactor: one landmark key and covariance per measured line, got "
                        f"{len(landmark_keys)} keys, {n} lines, {len(covariances)} covariances")
    if robust is not None:
        check_kernel(robust, DataError)
    Z = [tuple(_measured_line(z, "KeyframeLinesFactor").tolist()) for z in measured]  # floats: line_model's cheap path
    A = [_anchor(a, "KeyframeLinesFactor") for a in anchors] if anchors is not None else [None] * n
    if len(A) != n:
        raise DataError(f"KeyframeLinesFactor: one anchor per line, got {len(A)} for {n} lines")
    W = [_whitener(check_line_covariance(np.asarray(R, float), "KeyframeLinesFactor")) for R in covariances]
    keys = list(dict.fromkeys(int(k) for k in landmark_keys))
    column = [keys.index(int(k)) for k in landmark_keys]
    Ws = np.array(W)                                   # (n, 2, 2)
    # landmark u's Jacobian is (2n, 2), zero but for rows 2i, 2i+1 of each line i on it: all of
    # them are filled by one assignment into a (U, 2n, 2) stack at (block_of_row, row)
    block_of_row, row = np.repeat(column, 2), np.arange(2 * n)

    def error(this, values, H):
        pose = values.atPose2(pose_key)
        p = (*_pose_xy(pose, "KeyframeLinesFactor"), pose.theta())
        lms = [tuple(values.atVector(k).tolist()) for k in keys]
        # raises on a NaN or absurd residual
        e, hp, hl = zip(*[_anchored_rows(p, lms[c], a, z) for z, c, a in zip(Z, column, A)])
        E, HP, HL = np.array(e), np.array(hp), np.array(hl)  # (n, 2), (n, 2, 3), (n, 2, 2)
        # whiten and weigh all lines at once: r_i = W_i e_i, then s_i r_i, s_i W_i H_i
        r = (Ws @ E[:, :, None])[:, :, 0]
        s = None if robust is None else np.sqrt(robust_weight((r * r).sum(axis=1), robust))
        e_all = (r if s is None else r * s[:, None]).ravel()
        if H is not None:
            HPw, HLw = Ws @ HP, Ws @ HL
            if s is not None:
                HPw, HLw = HPw * s[:, None, None], HLw * s[:, None, None]
            if not (np.isfinite(HPw).all() and np.isfinite(HLw).all()):
                raise DataError("KeyframeLinesFactor: non-finite Jacobian")
            H[0] = _checked(HPw.reshape(2 * n, 3), 2 * n, 3, "KeyframeLinesFactor pose", finite=True)
            J = np.zeros((len(keys), 2 * n, 2))
            J[block_of_row, row] = HLw.reshape(2 * n, 2)
            for u in range(len(keys)):
                H[1 + u] = _checked(J[u], 2 * n, 2, "KeyframeLinesFactor landmark", finite=True)
        return e_all

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(2 * n), [pose_key, *keys], error)


def HeadingFactor(pose_key: int, psi: float, sigma: float):
    """Compass unary factor: ``e = wrap(psi_pose - psi_measured)``, ``H = [0, 0, 1]``.

    A C++ ``PriorFactorPose2`` at ``Pose2(0, 0, psi)`` whose noise model has zero precision
    on x and y: its error is ``Log(prior^-1 X) = (.., .., wrap(psi_X - psi))`` and only the
    angle row is weighted (``Pose2.Logmap``'s angle does not depend on the translation, so
    that row's Jacobian is ``[0, 0, 1]``), i.e. exactly the heading factor, without a Python
    callback (each costs a copy of the whole estimate inside iSAM2). ``psi`` within
    :data:`~linegraph.limits.MAX_ANGLE`, ``sigma`` within ``[SIGMA_MIN, SIGMA_ANGLE_MAX]``; at a
    non-finite pose angle its error is NaN, which the backends name (``_step``).
    """
    gtsam = _gtsam()
    try:
        psi, sigma = float(psi), float(sigma)
    except (TypeError, ValueError):
        raise DataError("HeadingFactor: psi and sigma must be numbers") from None
    if not (abs(psi) <= MAX_ANGLE and SIGMA_MIN <= sigma <= SIGMA_ANGLE_MAX):
        raise DataError(f"HeadingFactor: bad heading measurement psi = {psi:.6g} rad, sigma = {sigma:.6g} rad "
                        f"(|psi| <= {MAX_ANGLE:g}, sigma in [{SIGMA_MIN:g}, {SIGMA_ANGLE_MAX:g}]; linegraph.limits)")
    noise = gtsam.noiseModel.Diagonal.Precisions(np.array([0.0, 0.0, sigma ** -2]))
    return gtsam.PriorFactorPose2(pose_key, gtsam.Pose2(0.0, 0.0, psi), noise)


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


def LineEqualityFactor(key_a: int, key_b: int, flip: bool, sigma: Sequence[float] = (1e-3, 1e-3),
                       anchors=((0.0, 0.0), (0.0, 0.0))):
    """Two line landmarks that are one wall: ``e = (rho_a - s rho_b, wrap(theta_a - theta_b - f pi))``
    on their W lines ``m = from_anchor(anchor, value)`` (:func:`linegraph.line_model.from_anchor`).

    ``flip`` says that ``b`` is written in the other branch of the same line,
    ``(rho, theta) ~ (-rho, theta + pi)``: then ``s = -1``, ``f = 1``, else ``s = 1``, ``f = 0``
    (fixed when the merge is made). Jacobians ``J_a`` and ``-diag(s, 1) J_b`` (``J`` of
    ``from_anchor``). ``sigma`` (m, rad) is tight: the two landmarks become one in everything
    but their keys.
    """
    gtsam = _gtsam()
    s, shift = (-1.0, np.pi) if flip else (1.0, 0.0)
    F = np.diag([s, 1.0])
    anchor_a, anchor_b = anchors

    def error(this, values, H):
        (ra, ta), (ja,) = from_anchor(anchor_a, values.atVector(this.keys()[0]))
        (rb, tb), (jb,) = from_anchor(anchor_b, values.atVector(this.keys()[1]))
        e = np.array([ra - s * rb, wrap_angle(ta - tb - shift)])
        if not np.all(np.isfinite(e)):
            raise DataError("LineEqualityFactor: evaluated at a non-finite landmark")
        if H is not None:
            H[0] = _checked(np.array([[1.0, ja], [0.0, 1.0]]), 2, 2, "LineEqualityFactor a")
            H[1] = _checked(-F @ np.array([[1.0, jb], [0.0, 1.0]]), 2, 2, "LineEqualityFactor b")
        return e

    return gtsam.CustomFactor(gtsam.noiseModel.Diagonal.Sigmas(np.asarray(sigma, dtype=float)), [key_a, key_b], error)
