"""The attention side of the closed loop, as a hook on :func:`linegraph.apps.pipeline.run`: a thin
adapter of the library's :class:`~linegraph.attention.director.AttentionDirector` (the decision
path the online API takes too) to the simulated :class:`~.active_world.ActiveWorld`.

After every keyframe the director reads the backend's estimate -- predicted to the next sonar
time with the vehicle's *planned* controls (the autopilot's noise-free set-points), since the
sonar samples there, not now -- and the hook commands the world's pan-tilt unit, which moves
during the next interval (the world steps it). A continuous policy (P3's sweep) is not asked
here: it runs on its own clock as the world's pan schedule.
"""

from __future__ import annotations

from typing import Optional

from linegraph.attention.director import AttentionDirector, Motion
from linegraph.attention.policies import Policy
from linegraph.estimation.backends import Backend, PoseBelief
from linegraph.apps.experiments.active_world import ActiveWorld
from linegraph.apps.pipeline import Hook
from linegraph.stream import LineScan


def planned_motion(world: ActiveWorld) -> Motion:
    """The world's planned controls over the next sonar interval, its ``dt`` and ``Q``; the
    course from the last of them (the last control of the run once the plan is over)."""
    plan = world.planned_controls()
    return Motion(plan, world.dt, world.Q, heading=plan[-1] if len(plan) else world.U[-1])


class AttentionHook(Hook):
    """Ask ``policy`` (through an :class:`AttentionDirector`) for the next pan after each
    keyframe and command ``world.ptu``; ``lookahead``: see the director.
    Records ``pans_commanded``: the command issued at the end of each frame, for the next one.
    """

    def __init__(self, policy: Optional[Policy], world: ActiveWorld, lookahead: bool = True, continuous: bool = False):
        self.policy, self.world, self.lookahead, self.continuous = policy, world, lookahead, continuous
        self.director = None if policy is None else AttentionDirector(policy, lookahead, world.asc.base.start)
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

    def decide(self, backend: Backend, t: float, sampled: bool = True) -> float:
        """The policy's next pan from the estimate predicted over the planned controls
        (``sampled``: a sonar frame has just been taken at the reached pan)."""
        return self.director.next_pan(backend, t, self.world.ptu.state, planned_motion(self.world), sampled)
