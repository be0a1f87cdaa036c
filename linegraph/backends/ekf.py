"""EKF-SLAM with line landmarks (SPEC section 3).

State ``[x, y, psi, rho_0, theta_0, ...]`` in W, ``P_0`` from ``config.initial_sigma``
(``1e-2`` per axis, i.e. ``1e-4 I``).

* **Predict** with the exact arc model ``f`` (:func:`~linegraph.factors.odometry.motion_model`)::

      pose' = f(pose, u),   P_pp' = F_x P_pp F_x^T + F_u Q F_u^T,   P_pm' = F_x P_pm

  (landmarks are static, so only the pose rows and columns change: ``O(n)``).
* **Update** with each associated line in turn, linearised at the current estimate::

      e, H_x, H_m = line_residual(pose, m_j, z)        (four configurations, wrapped angle)
      nu = -e,  S = H P H^T + R,  K = P H^T S^-1,  x += K nu,  P Joseph form

  ``observation_model="single"`` uses the naive never-flipped model instead (its
  innovation is wrong by ``pi`` in configurations 2-4: kept to show the divergence).
* **Augment** with ``m = g(pose, z)`` (canonical)::

      P_mm = G_x P_pp G_x^T + G_z R G_z^T,   P_m* = G_x P_p*
"""

from __future__ import annotations

import numpy as np

from linegraph.backends._filter_common import LineFilterSlam, kalman_update, symmetrise
from linegraph.factors.line_model import line_residual, single_model_residual
from linegraph.factors.odometry import motion_model
from linegraph.geometry import line_to_parent
from linegraph.stream import Control, LineObservation


class EKFSlam(LineFilterSlam):
    """Extended Kalman filter SLAM over pose and line landmarks.

    ``config.filter.observation_model``: ``"full"`` (four configurations) or ``"single"`` (naive).
    """

    name = "ekf"

    def predict(self, control: Control) -> None:
        if control.dt == 0:
            return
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
        if self.observation_model == "full":
            e, Hx, Hm = line_residual(pose, m, obs.z, pose_coords="world")
        else:
            e, Hx, Hm = single_model_residual(pose, m, obs.z)
            # single_model_residual gives H_pose for local coordinates; the filter's state
            # is world (x, y, psi): d rho_p / d(x, y) = (-cos theta_m, -sin theta_m)
            Hx = np.array([[-np.cos(m[1]), -np.sin(m[1]), 0.0], [0.0, 0.0, -1.0]])
        cols = np.concatenate([[0, 1, 2], s])
        Hc = np.hstack([Hx, Hm])
        self.x, self.P, _ = kalman_update(self.x, self.P, cols, Hc, -e, obs.R)
        self.n_updates += 1

    def _augment(self, obs: LineObservation) -> None:
        m, Gx, Gz = line_to_parent(self.x[:3], obs.z)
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
