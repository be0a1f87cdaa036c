"""The run loop: feed time-ordered events to a backend, record the online estimate.

Nothing here knows which backend it feeds, nor whether events come from a log or a
simulator.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Iterable, Optional

import numpy as np

from linegraph.backends.base import Backend
from linegraph.stream import Control, Estimate, Event, Heading, LineScan, check_time_order


@dataclass
class RunResult:
    """Final estimate, the online pose at each keyframe (as known right after it), timings."""

    estimate: Estimate
    online_times: np.ndarray
    online_poses: np.ndarray
    runtime_s: float
    update_times: np.ndarray = field(default_factory=lambda: np.zeros(0))


def run(backend: Backend, events: Iterable[Event], progress: bool = False, total: Optional[int] = None,
        desc: Optional[str] = None) -> RunResult:
    """Replay ``events`` into ``backend`` and return the final estimate.

    Raises :class:`linegraph.errors.DataError` when a timestamp goes backwards.
    """
    events = check_time_order(events)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, desc=desc or backend.name, unit="ev", mininterval=0.5, leave=False)
    online_t, online_p, upd = [], [], []
    t0 = time.perf_counter()
    for ev in events:
        if isinstance(ev, LineScan):
            t1 = time.perf_counter()
            backend.update(ev)
            upd.append(time.perf_counter() - t1)
            online_t.append(ev.t)
            online_p.append(_latest_pose(backend))
        else:
            feed(backend, ev)
        if bar is not None:
            bar.update(1)
    final = backend.finish()
    runtime = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    return RunResult(final, np.asarray(online_t), np.asarray(online_p).reshape(-1, 3), runtime, np.asarray(upd))


def feed(backend: Backend, ev: Event) -> None:
    """Hand one event to the backend method that takes it."""
    if isinstance(ev, Control):
        backend.predict(ev)
    elif isinstance(ev, Heading):
        backend.heading(ev)
    elif isinstance(ev, LineScan):
        backend.update(ev)
    else:
        from linegraph.errors import DataError

        raise DataError(f"not a stream event: {type(ev).__name__}")


def _latest_pose(backend: Backend) -> np.ndarray:
    # Backends may offer a cheap current pose; fall back to the full estimate.
    current = getattr(backend, "current_pose", None)
    if callable(current):
        return np.asarray(current(), dtype=float)
    return backend.estimate().pose.copy()
