"""The benchmarks' keyframe loop: one stream fed to one backend, each update timed."""

from __future__ import annotations

import time
from typing import Iterable, Iterator

from linegraph.estimation.backends.base import Backend
from linegraph.estimation.loop import feed
from linegraph.stream import Event, LineScan


def timed_events(backend: Backend, events: Iterable[Event], keyframes: int, progress: bool = False,
                 desc: str = "iSAM2 keyframes") -> Iterator[tuple[Event, float, float]]:
    """Feed ``events`` to ``backend`` one by one (:func:`~linegraph.estimation.loop.feed`) and
    yield ``(event, cpu_s, wall_s)`` after each: the CPU and wall seconds of
    ``backend.update`` for a keyframe, ``(0.0, 0.0)`` for any other event. The caller stops
    when it has its checkpoints; ``progress`` shows a bar over ``keyframes`` keyframes."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=keyframes, desc=desc, leave=False, mininterval=0.5)
    try:
        for ev in events:
            if not isinstance(ev, LineScan):
                feed(backend, ev)
                yield ev, 0.0, 0.0
                continue
            c0, t0 = time.process_time(), time.perf_counter()
            backend.update(ev)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
            if bar is not None:
                bar.update(1)
            yield ev, cpu, wall
    finally:
        if bar is not None:
            bar.close()
