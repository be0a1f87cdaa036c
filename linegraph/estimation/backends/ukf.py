"""UKF-SLAM with line landmarks (docs/METHOD.md §3).

Scaled unscented transform with ``2N+1`` sigma points, ``lambda = alpha^2 (N + kappa) - N``,
``beta = 2``, ``kappa = 0``, ``W0m = lambda/(N + lambda)``, ``W0c = W0m + 1 - alpha^2 + beta``,
``Wi = 1/(2(N + lambda))`` (:func:`~linegraph.estimation.backends.unscented.ut_weights`).

* **Predict** on the state augmented with the control: ``[x; u]`` with covariance
  ``diag(P, Q)`` (``N = dim x + 3``), each sigma point through the exact arc model.
* **Update** with each associated line in turn: sigma points of the state through the
  four-configuration residual ``e = h - z`` (decided per sigma point, so all are compared in
  the form facing ``z``)::

      P_zz = sum Wc (Z - z_hat)(Z - z_hat)^T + R,   P_xz = sum Wc (X - x)(Z - z_hat)^T
      K = P_xz P_zz^-1,   x += K (z - z_hat),   P -= K P_zz K^T   (symmetrised)

  Refused (a ``DataError``) when ``P_zz`` is not positive definite or the NIS
  ``nu^T P_zz^-1 nu`` exceeds ``filter.max_nis``. The textbook downdate is kept, not the
  symmetric Joseph-equivalent ``P - K P_xz^T - P_xz K^T + K P_zz K^T``: that form was measured
  to make no difference to positive definiteness (none lost with either, R x 1e-6 .. 1e-12 on
  the loop and filter-slam streams with the NIS gate off), while its different round-off
  changes the closed-loop pier experiment (the estimate steers the sonar) by 0.03 m; the
  block and keyframe checks of :class:`LineFilterSlam` catch a lost positive definiteness.

* **Augment** by pushing sigma points of ``[x; z]`` (covariance ``diag(P, R)``) through
  ``g``: the new landmark's mean, covariance and cross-covariance with the whole state.

Angles (``psi``, every ``theta``, the residual's angle) use circular means and wrapped
differences in every sum. (The source's UKF has typos exactly there -- arithmetic means of
angles and unwrapped differences -- which break at +/-pi; not copied.)

**Only the sigma points that matter are evaluated.** Any matrix square root ``L`` of ``P``
(``L L^T = P``) gives a valid unscented transform. We take the Cholesky factor with the ``r``
dimensions the function reads (pose and ``u``; pose and one landmark; pose and ``z``)
ordered first: its other ``N - r`` columns are zero in those rows, so their ``2(N - r)``
sigma points map exactly onto the centre's image and contribute only through the weights
(:func:`~linegraph.estimation.backends.unscented.ut_moments`). The first ``r`` columns are
``P[:, r] L_rr^-T`` with ``L_rr = chol(P_rr)``: an update then costs ``O(N r)`` for the sigma
points plus the ``O(N^2)`` covariance downdate -- the full ``2N+1``-point transform, exactly,
without its ``O(N^3)``. The cross-covariance with the rest of the state is
``P_x* = Wi sqrt(c) L_r (D+ - D-)^T`` with ``D+/-`` the wrapped deviations of the ``r`` pairs.
"""

from __future__ import annotations


import numpy as np

from linegraph.estimation.backends.config import BackendConfig
from linegraph.estimation.backends.filter_slam import LineFilterSlam
from linegraph.estimation.backends.kalman import check_innovation, floor_eigenvalues, symmetrise
from linegraph.estimation.backends.unscented import ut_moments, ut_weights
from linegraph.errors import DataError
from linegraph.factors.odometry import motion_batch
from linegraph.line_model import residual, to_world
from linegraph.stream import Control, LineObservation


def _chol(A: np.ndarray, what: str) -> np.ndarray:
    """Cholesky factor, repairing a matrix that round-off pushed off positive definiteness
    (:func:`~linegraph.estimation.backends.kalman.floor_eigenvalues`; a real loss of positive
    definiteness of ``what`` is a :class:`DataError`)."""
    A = symmetrise(A)
    try:
        return np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return np.linalg.cholesky(floor_eigenvalues(A, what))


def leading_sqrt_columns(P: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """The first ``r = len(idx)`` columns ``P[:, idx] L_rr^-T`` of a square root of ``P`` whose
    other columns vanish on the rows ``idx`` (block Cholesky with ``idx`` ordered first)."""
    L_rr = _chol(P[np.ix_(idx, idx)], "the state covariance")
    return np.linalg.solve(L_rr, P[idx, :]).T        # N x r  ( = P[:, idx] L_rr^-T )


class UKFSlam(LineFilterSlam):
    """Unscented Kalman filter SLAM over pose and line landmarks.

    ``config.filter``: ``observation_model`` (``"full"`` or ``"single"``) and the sigma-point
    parameters ``ukf_alpha`` (``None``: ``alpha^2 = 3/(N + kappa)`` so that ``N + lambda = 3`` at
    every size of the map, see ``ut_weights``), ``ukf_beta``, ``ukf_kappa`` (``2`` and ``0``).
    """

    name = "ukf"

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose=(0.0, 0.0, 0.0)):
        super().__init__(config, initial_pose)
        f = config.filter
        self.alpha, self.beta, self.kappa = f.ukf_alpha, float(f.ukf_beta), float(f.ukf_kappa)

    def _weights(self, n: int):
        return ut_weights(n, self.alpha, self.beta, self.kappa)

    # -- predict ---------------------------------------------------------------------------
    def _predict(self, control: Control) -> None:
        N = len(self.x)
        c, W0m, W0c, Wi, _ = self._weights(N + 3)
        sc = np.sqrt(c)
        L = leading_sqrt_columns(self.P, np.arange(3))           # N x 3: pose columns
        LQ = _chol(np.asarray(control.Q, dtype=float) + 1e-18 * np.eye(3), "the odometry covariance Q")
        u = np.asarray(control.u, dtype=float)
        pose = self.x[:3]
        # 6 pairs: pose columns (pose +/- sc L_pp[:, k], u) and control columns (pose, u +/- sc LQ[:, k])
        poses_p = np.vstack([pose + sc * L[:3].T, np.tile(pose, (3, 1))])
        poses_m = np.vstack([pose - sc * L[:3].T, np.tile(pose, (3, 1))])
        u_p = np.vstack([np.tile(u, (3, 1)), u + sc * LQ.T])
        u_m = np.vstack([np.tile(u, (3, 1)), u - sc * LQ.T])
        Y0 = motion_batch(pose[None], u[None], control.dt)[0]
        Yp = motion_batch(poses_p, u_p, control.dt)
        Ym = motion_batch(poses_m, u_m, control.dt)
        mean, cov, Dp, Dm = ut_moments(Y0, Yp, Ym, [2], W0m, W0c, Wi)
        self.P[:3, :3] = symmetrise(cov)
        if N > 3:
            # only the pose columns move the landmarks' sigma points: P_p,m = Wi sc D L_m^T
            cross = Wi * sc * (Dp[:3] - Dm[:3]).T @ L[3:].T       # 3 x (N-3)
            self.P[:3, 3:] = cross
            self.P[3:, :3] = cross.T
        self.x[:3] = mean

    # -- update ----------------------------------------------------------------------------
    def _update_line(self, obs: LineObservation, j: int) -> None:
        N = len(self.x)
        c, W0m, W0c, Wi, _ = self._weights(N)
        sc = np.sqrt(c)
        idx = np.concatenate([[0, 1, 2], self.slots(j)])
        L = leading_sqrt_columns(self.P, idx)                     # N x 5
        xr = self.x[idx]
        Xp = xr + sc * L[idx].T                                   # 5 x 5 (rows: sigma points)
        Xm = xr - sc * L[idx].T
        model = self.observation_model
        z = np.asarray(obs.z, dtype=float)
        E0 = residual(xr[:3], xr[3:], z, model)
        Ep = residual(Xp[:, :3], Xp[:, 3:], z, model)
        Em = residual(Xm[:, :3], Xm[:, 3:], z, model)
        e_mean, Pzz, Dp, Dm = ut_moments(E0, Ep, Em, [1], W0m, W0c, Wi)
        Pzz = symmetrise(Pzz + obs.R)
        try:
            np.linalg.cholesky(Pzz)
        except np.linalg.LinAlgError:
            raise DataError("the innovation covariance P_zz is not positive definite: the state covariance "
                            "has lost positive definiteness (or the sigma-point weights are negative)") from None
        Pxz = Wi * sc * L @ (Dp - Dm)                             # N x 2
        nu = -e_mean                                               # z - z_hat, angle wrapped
        check_innovation(float(nu @ np.linalg.solve(Pzz, nu)), self._max_nis, f"the line innovation on landmark {j}")
        K = np.linalg.solve(Pzz, Pxz.T).T
        self.x = self.x + K @ nu
        self.P = symmetrise(self.P - K @ Pzz @ K.T)

    # -- augment ---------------------------------------------------------------------------
    def _augment(self, obs: LineObservation) -> None:
        N = len(self.x)
        c, W0m, W0c, Wi, _ = self._weights(N + 2)
        sc = np.sqrt(c)
        L = leading_sqrt_columns(self.P, np.arange(3))            # N x 3
        LR = _chol(obs.R, "the line covariance R")
        pose = self.x[:3]
        z = np.asarray(obs.z, dtype=float)
        poses_p = np.vstack([pose + sc * L[:3].T, np.tile(pose, (2, 1))])
        poses_m = np.vstack([pose - sc * L[:3].T, np.tile(pose, (2, 1))])
        z_p = np.vstack([np.tile(z, (3, 1)), z + sc * LR.T])
        z_m = np.vstack([np.tile(z, (3, 1)), z - sc * LR.T])
        # g not canonicalised: continuous in the sigma points (canonicalised by _normalise)
        M0 = to_world(pose, z, canonical=False)[0]
        Mp = to_world(poses_p, z_p, canonical=False)[0]
        Mm = to_world(poses_m, z_m, canonical=False)[0]
        m, Pmm, Dp, Dm = ut_moments(M0, Mp, Mm, [1], W0m, W0c, Wi)
        cross = Wi * sc * L @ (Dp[:3] - Dm[:3])                   # N x 2 (z columns: no x part)
        newP = np.empty((N + 2, N + 2))
        newP[:N, :N] = self.P
        newP[:N, N:] = cross
        newP[N:, :N] = cross.T
        newP[N:, N:] = symmetrise(Pmm)
        self.P = newP
        self.x = np.concatenate([self.x, m])                      # canonicalised by _normalise
