"""Dead reckoning: integrates odometry (and takes the compass heading when given)."""

from __future__ import annotations

import numpy as np

from linegraph.estimation.backends.base import (STEP_ERRORS, Backend, PoseBelief, checked_landmark_ids, initial_covariance,
                                     step_error)
from linegraph.estimation.backends.config import BackendConfig
from linegraph.factors.odometry import motion_model
from linegraph.geometry import wrap_angle
from linegraph.stream import Control, Estimate, Heading, LineScan, stack_poses


class DeadReckoning(Backend):
    """``x_{k+1} = f(x_k, u_k)`` with ``P`` propagated; lines are ignored.

    With a compass, the heading is fused as a scalar Kalman update on ``psi`` (the position
    still drifts) -- the same information the other backends get.

    Dead reckoning integrates whatever the odometry says (a long gap included: its output is
    the reference the others are measured against); it only refuses a control whose
    integration overflows, with a one-line :class:`~linegraph.errors.DataError` naming it.
    """

    name = "dr"

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose=(0.0, 0.0, 0.0)):
        super().__init__(config, initial_pose)
        self.x = self.initial_pose.copy()
        self.P = initial_covariance(config)
        self._times: list[float] = []
        self._poses: list[np.ndarray] = []

    def predict(self, control: Control) -> None:
        # overflow raised, not warned: from finite input the pose cannot turn non-finite quietly
        try:
            with np.errstate(over="raise", invalid="raise"):
                x, Fx, Fu = motion_model(self.x, control.u, control.dt)
                P = Fx @ self.P @ Fx.T + Fu @ control.Q @ Fu.T
        except STEP_ERRORS as exc:
            after = f"after keyframe {len(self._times) - 1} (t={self._times[-1]:g})" if self._times else "at the start"
            raise step_error(self.name, f"the control at t={control.t:g} (dt={control.dt:g} s) {after}", exc) from exc
        self.x, self.P = x, P

    def heading(self, heading: Heading) -> None:
        if not self.config.use_heading:
            return
        H = np.array([[0.0, 0.0, 1.0]])
        S = (H @ self.P @ H.T).item() + heading.sigma ** 2
        K = (self.P @ H.T) / S
        v = wrap_angle(heading.psi - self.x[2])
        self.x = self.x + (K * v).ravel()
        self.x[2] = wrap_angle(self.x[2])
        I_KH = np.eye(3) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + (K * heading.sigma ** 2) @ K.T

    def update(self, scan: LineScan) -> None:
        self._times.append(scan.t)
        self._poses.append(self.x.copy())

    def pose_belief(self) -> PoseBelief:
        return PoseBelief(self.x.copy(), self.P.copy())

    def estimate(self) -> Estimate:
        return Estimate(np.asarray(self._times), stack_poses(self._poses), self.P.copy(), [])

    def pose_landmark_covariance(self, landmark_ids) -> np.ndarray:
        """Dead reckoning maps nothing: for no ids, the 3x3 pose covariance (the estimate's);
        any id is unknown (a :class:`~linegraph.errors.DataError`)."""
        checked_landmark_ids(self.name, landmark_ids, lambda j: False)
        return self.P.copy()
