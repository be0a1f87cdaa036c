"""The attention side of the closed loop, as a hook on :func:`linegraph.pipeline.run`.

After every keyframe the policy reads the backend's estimate -- predicted to the next sonar
time with the vehicle's *planned* controls (the autopilot's noise-free set-points), since the
sonar samples there, not now -- and commands the pan-tilt unit, which moves during the next
interval (:class:`~linegraph.experiments.active_world.ActiveWorld` steps it). A continuous
policy (P3's sweep) is not asked here: it runs on its own clock as the world's pan schedule.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from linegraph.attention.policies import Policy
from linegraph.backends import Backend, PoseBelief
from linegraph.experiments.active_world import ActiveWorld
from linegraph.factors.odometry import motion_model
from linegraph.geometry import wrap_angle
from linegraph.pipeline import Hook
from linegraph.stream import LineScan


class AttentionHook(Hook):
    """Ask ``policy`` for the next pan after each keyframe and command ``world.ptu``.

    ``lookahead`` predicts the estimate to the next sonar time before the policy reads it
    (in-place turns of 30 deg per interval would otherwise point the head off by that much).
    Records ``pans_commanded``: the command issued at the end of each frame, for the next one.
    """

    def __init__(self, policy: Optional[Policy], world: ActiveWorld, lookahead: bool = True, continuous: bool = False):
        self.policy, self.world, self.lookahead, self.continuous = policy, world, lookahead, continuous
        self.pans_commanded: list[float] = []

    def on_start(self, backend: Backend) -> None:
        if self.policy is None:
            return
        pan = self.policy.pan_at(0.0) if self.continuous else self.decide(backend, 0.0, sampled=False)
        self.world.ptu.command(pan)

    def on_keyframe(self, backend: Backend, scan: LineScan, belief: PoseBelief) -> None:
        cmd = self.world.pans_reached[-1]
        if self.policy is not None and not self.continuous:
            cmd = self.decide(backend, scan.t)
            self.world.ptu.command(cmd)
        self.pans_commanded.append(cmd)

    def _predicted(self, backend: Backend):
        """The estimate, its latest pose and covariance predicted over the planned controls, and
        the product of the motion Jacobians (it carries the pose-landmark cross terms)."""
        est = backend.estimate()
        p = est.pose.copy() if len(est.poses) else np.array(self.world.asc.base.start, dtype=float)
        P, F_all, dt, Q = est.pose_cov, np.eye(3), self.world.dt, self.world.Q
        if self.lookahead:
            for u in self.world.planned_controls():
                p, Fx, Fu = motion_model(p, u, dt)
                P = Fx @ P @ Fx.T + Fu @ Q @ Fu.T  # Q per dt sample (the backend gets Q/n per n samples)
                F_all = Fx @ F_all
        return est, p, P, F_all

    def _course(self, p: np.ndarray) -> Optional[float]:
        """Direction of motion in W at the end of the planned interval (None when stopped)."""
        plan = self.world.planned_controls()
        u_next = plan[-1] if len(plan) else self.world.U[-1]
        if np.hypot(u_next[0], u_next[1]) <= 1e-6:
            return None
        return float(wrap_angle(p[2] + np.arctan2(u_next[1], u_next[0])))

    def decide(self, backend: Backend, t: float, sampled: bool = True) -> float:
        """The policy's next pan from the predicted estimate (``sampled``: a sonar frame has just
        been taken at the reached pan from the latest keyframe pose)."""
        est, p, P, F_all = self._predicted(backend)
        course = self._course(p)
        state = self.world.ptu.state
        if not self.policy.needs_estimate:
            return self.policy.next_pan(t, p, course, est.landmark_segments(), state)
        return self.policy.next_pan_from_estimate(t, p, course, P, est.landmarks, state,
                                                  joint_of=self._joint_of(backend, est, P, F_all),
                                                  frame_pose=est.pose if sampled and len(est.poses) else None)

    @staticmethod
    def _joint_of(backend: Backend, est, P: np.ndarray, F_all: np.ndarray):
        """``joint_of(idx)``: the joint covariance of the predicted pose and the landmarks at
        positions ``idx`` of ``est.landmarks`` -- from the filter's ``est.joint_cov``, else from
        :meth:`Backend.pose_landmark_covariance` (``None`` if the backend has neither) -- with
        the same prediction: the pose block is ``P``, the pose-landmark cross terms are carried
        by the motion Jacobians, ``F_all C_pl``."""
        if not len(est.poses):
            return None

        def joint_of(idx):
            idx = np.asarray(idx, dtype=int)
            if est.joint_cov is not None:
                rows = np.concatenate([np.arange(3), (3 + 2 * idx[:, None] + np.arange(2)).ravel()])
                joint = est.joint_cov[np.ix_(rows, rows)].copy()
            else:
                joint = backend.pose_landmark_covariance([est.landmarks[i].id for i in idx])
                if joint is None:
                    return None
            joint[:3, :3] = P
            joint[:3, 3:] = F_all @ joint[:3, 3:]
            joint[3:, :3] = joint[:3, 3:].T
            return joint

        return joint_of
