"""The one run loop: feed time-ordered events to a backend, record the online belief.

Nothing here knows which backend it feeds, nor where the events come from (a simulation, a
log, a bag, or a closed loop whose next sonar frame depends on where the estimate made the
head look). Hooks see every event after the backend has used it; a hook that steers the
sensor (the attention loop) does so through objects the event source reads when it makes
its next event, so the loop itself stays one ``for``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterable, Optional, Sequence

import numpy as np

from linegraph.estimation.backends.base import Backend, PoseBelief
from linegraph.errors import DataError
from linegraph.stream import Control, Estimate, Event, Heading, LineScan, check_time_order


class Hook:
    """Sees the run as it goes; every method is a no-op by default."""

    def on_start(self, backend: Backend) -> None:
        """Before the first event."""

    def on_keyframe(self, backend: Backend, scan: LineScan, belief: PoseBelief) -> None:
        """After ``backend.update(scan)``; ``belief`` is the online pose belief right then."""

    def on_event(self, backend: Backend, event: Event) -> None:
        """After any other event (control, heading) was fed."""


@dataclass
class RunResult:
    """Final estimate, the online belief at each keyframe (as known right after it), timings.

    ``online_covs`` (K, 3, 3) are in world ``(x, y, psi)`` coordinates; ``update_times`` the
    wall time (s) of each ``backend.update``.
    """

    estimate: Estimate
    online_times: np.ndarray
    online_poses: np.ndarray
    runtime_s: float
    update_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    online_covs: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))


def feed(backend: Backend, event: Event) -> None:
    """Hand one event to the backend method that takes it."""
    if isinstance(event, Control):
        backend.predict(event)
    elif isinstance(event, Heading):
        backend.heading(event)
    elif isinstance(event, LineScan):
        backend.update(event)
    else:
        raise DataError(f"not a stream event: {type(event).__name__}")


class KeyframeRecord:
    """What a run records as it goes: the online belief right after each keyframe and the wall
    time of each ``backend.update`` -- the one bookkeeping of :func:`run` and of
    :class:`linegraph.apps.online.OnlineSlam`."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []
        self.covs: list[np.ndarray] = []
        self.update_times: list[float] = []

    def step(self, backend: Backend, event: Event) -> Optional[PoseBelief]:
        """Feed ``event``; for a keyframe, time the update and return (and record) the belief after it."""
        if not isinstance(event, LineScan):
            feed(backend, event)
            return None
        t1 = time.perf_counter()
        backend.update(event)
        self.update_times.append(time.perf_counter() - t1)
        belief = backend.pose_belief()
        self.times.append(event.t)
        self.poses.append(belief.pose)
        self.covs.append(belief.cov)
        return belief

    def result(self, final: Estimate, runtime_s: float) -> RunResult:
        """The run: the final estimate, the recorded beliefs and timings."""
        return RunResult(final, np.asarray(self.times, dtype=float), np.asarray(self.poses).reshape(-1, 3),
                         runtime_s, np.asarray(self.update_times), np.asarray(self.covs).reshape(-1, 3, 3))


def _progress_bar(progress: bool, total: Optional[int], desc: str):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ev", mininterval=0.5, leave=False)


def run(backend: Backend, events: Iterable[Event], hooks: Sequence[Hook] = (), progress: bool = False,
        total: Optional[int] = None, desc: Optional[str] = None) -> RunResult:
    """Replay ``events`` into ``backend`` (with ``hooks``) and return the final estimate.

    Raises :class:`linegraph.errors.DataError` when a timestamp goes backwards.
    """
    bar = _progress_bar(progress, total, desc or backend.name)
    record = KeyframeRecord()
    t0 = time.perf_counter()
    for hook in hooks:
        hook.on_start(backend)
    for ev in check_time_order(events):
        belief = record.step(backend, ev)
        for hook in hooks:
            if isinstance(ev, LineScan):
                hook.on_keyframe(backend, ev, belief)
            else:
                hook.on_event(backend, ev)
        if bar is not None:
            bar.update(1)
    final = backend.finish()
    runtime = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    return record.result(final, runtime)
