"""EKF-SLAM with line landmarks (docs/METHOD.md §3).

State ``[x, y, psi, rho_0, theta_0, ...]`` in W, ``P_0`` from ``config.initial_sigma``
(``1e-2`` per axis, i.e. ``1e-4 I``).

* **Predict** with the exact arc model ``f`` (:func:`~linegraph.factors.odometry.motion_model`)::

      pose' = f(pose, u),   P_pp' = F_x P_pp F_x^T + F_u Q F_u^T,   P_pm' = F_x P_pm

  (landmarks are static, so only the pose rows and columns change: ``O(n)``).
* **Update** with each associated line in turn, linearised at the current estimate::

      e, H_x, H_m = linearise(pose, m_j, z, "world")   (four configurations, wrapped angle)
      nu = -e,  S = H P H^T + R,  K = P H^T S^-1,  x += K nu,  P Joseph form

  refused (a ``DataError``) when ``S`` is not positive definite or ``nu^T S^-1 nu`` exceeds
  ``filter.max_nis`` (:class:`~linegraph.estimation.backends.filter_slam.LineFilterSlam`).

  ``observation_model="single"`` uses the naive never-flipped model instead (its
  innovation is wrong by ``pi`` in configurations 2-4: kept to show the divergence).
* **Augment** with ``m = g(pose, z)`` (canonical, :func:`~linegraph.line_model.to_world`)::

      P_mm = G_x P_pp G_x^T + G_z R G_z^T,   P_m* = G_x P_p*
"""

from __future__ import annotations

import numpy as np

from linegraph.estimation.backends.filter_slam import LineFilterSlam
from linegraph.estimation.backends.kalman import check_innovation, kalman_update, symmetrise
from linegraph.factors.odometry import motion_model
from linegraph.line_model import linearise, to_world
from linegraph.stream import Control, LineObservation


class EKFSlam(LineFilterSlam):
    """Extended Kalman filter SLAM over pose and line landmarks.

    ``config.filter.observation_model``: ``"full"`` (four configurations) or ``"single"`` (naive).
    """

    name = "ekf"

    def _predict(self, control: Control) -> None:
        new, Fx, Fu = motion_model(self.x[:3], control.u, control.dt)
        P = self.P
        P[:3, :3] = Fx @ P[:3, :3] @ Fx.T + Fu @ control.Q @ Fu.T
        if self.n_landmarks:
            P[:3, 3:] = Fx @ P[:3, 3:]
            P[3:, :3] = P[:3, 3:].T
        P[:3, :3] = symmetrise(P[:3, :3])
        self.x[:3] = new

    def _update_line(self, obs: LineObservation, j: int) -> None:
        s = self.slots(j)
        pose, m = self.x[:3], self.x[s]
        e, Hx, Hm = linearise(pose, m, obs.z, pose_coords="world", model=self.observation_model)
        cols = np.concatenate([[0, 1, 2], s])
        Hc = np.hstack([Hx, Hm])
        x, P, d2 = kalman_update(self.x, self.P, cols, Hc, -e, obs.R)
        check_innovation(d2, self._max_nis, f"the line innovation on landmark {j}")
        self.x, self.P = x, P

    def _augment(self, obs: LineObservation) -> None:
        m, Gx, Gz = to_world(self.x[:3], obs.z)
        P = self.P
        N = len(self.x)
        cross = Gx @ P[:3, :]                                  # 2 x N
        Pmm = symmetrise(Gx @ P[:3, :3] @ Gx.T + Gz @ obs.R @ Gz.T)
        newP = np.empty((N + 2, N + 2))
        newP[:N, :N] = P
        newP[N:, :N] = cross
        newP[:N, N:] = cross.T
        newP[N:, N:] = Pmm
        self.P = newP
        self.x = np.concatenate([self.x, m])
