"""The node's intake: subscriptions put messages here and return at once; one worker takes them.

A slow SLAM update (an iSAM2 relinearisation can take 0.7 s) must never hold a callback, so
each topic has its own FIFO and :meth:`Intake.put` only appends. The worker takes messages
in the order they arrived over all topics (:meth:`Intake.get`), so each topic keeps its own
order, which is all :class:`~linegraph.apps.online.OnlineSlam` needs for the estimate not to depend
on how topics interleave.

The drop rule: when more than ``sonar_queue`` sonar messages wait, the oldest waiting sonar
message is dropped -- the estimate stays current and the frames it loses are the stalest --
counted, and warned about once. Navigation (velocity, IMU, pan joint states, truth) is never
dropped: dead reckoning needs every sample, and those messages are small and cheap to feed.
"""

from __future__ import annotations

import itertools
import threading
import warnings
from collections import deque
from typing import Any, Optional


class SonarDropWarning(UserWarning):
    """The node fell behind its sonar and dropped the oldest frames (counted in metrics.json)."""


class Intake:
    """Per-topic FIFOs with the sonar bound of the module docstring; thread-safe.

    Args:
        sonar_topics: the topics whose messages may be dropped (the config's sonar role).
        sonar_queue: how many sonar messages may wait before the oldest is dropped.
    """

    def __init__(self, sonar_topics: set[str], sonar_queue: int) -> None:
        self.sonar_topics = set(sonar_topics)
        self.sonar_queue = int(sonar_queue)
        self._queues: dict[str, deque] = {}
        self._seq = itertools.count()
        self._cond = threading.Condition()
        self._closed = False
        #: sonar messages dropped, by topic
        self.dropped: dict[str, int] = {}
        #: most messages waiting at once (all topics)
        self.peak = 0
        self._waiting = 0

    def put(self, topic: str, item: Any) -> None:
        """Queue ``item`` of ``topic`` (never blocks; after :meth:`close`, ignored)."""
        with self._cond:
            if self._closed:
                return
            q = self._queues.setdefault(topic, deque())
            q.append((next(self._seq), item))
            self._waiting += 1
            if topic in self.sonar_topics and len(q) > self.sonar_queue:
                q.popleft()
                self._waiting -= 1
                self._count_drop(topic)
            self.peak = max(self.peak, self._waiting)
            self._cond.notify()

    def _count_drop(self, topic: str) -> None:
        first = not self.dropped
        self.dropped[topic] = self.dropped.get(topic, 0) + 1
        if first:
            warnings.warn(f"topic {topic!r}: the SLAM fell behind by more than ros.sonar_queue = "
                          f"{self.sonar_queue} sonar messages; dropping the oldest (counted as "
                          "sonar_frames_dropped in metrics.json, warned once)", SonarDropWarning, stacklevel=3)

    def get(self) -> Optional[tuple[str, Any]]:
        """The earliest-arrived waiting ``(topic, item)``, waiting for one; None once closed and empty."""
        with self._cond:
            self._cond.wait_for(lambda: self._waiting or self._closed)
            if not self._waiting:
                return None
            topic = min((q[0][0], t) for t, q in self._queues.items() if q)[1]
            self._waiting -= 1
            return topic, self._queues[topic].popleft()[1]

    def close(self) -> None:
        """No more puts; :meth:`get` drains what waits, then returns None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def waiting(self) -> int:
        with self._cond:
            return self._waiting

    @property
    def dropped_total(self) -> int:
        with self._cond:
            return sum(self.dropped.values())
