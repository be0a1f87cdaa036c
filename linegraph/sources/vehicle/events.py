"""A vehicle's samples, as they arrive, turned into the time-ordered events the backends take.

Samples arrive in bag (receive) order, and across topics their stamps need not be in order:
a sonar frame is often recorded after the DVL samples that follow its stamp. So samples wait
in a buffer and are processed in stamp order once every stream that events depend on has
passed their stamp (the *watermark*: the smallest latest stamp over the velocity, IMU and
sonar streams that have been configured): a keyframe is then made only when its odometry is
in. At equal stamps the IMU goes first, then velocity, pan and sonar, so a keyframe sees
its own odometry. Processing is :class:`~linegraph.sources.vehicle.navigation.Navigator` (controls,
headings) and :class:`~linegraph.sources.vehicle.sonar.SonarFrontend` (keyframes); a keyframe is
preceded by a compass heading when one is due.

A stamp that goes back on its own stream, or a sample whose type is not one its role takes,
is a one-line :class:`~linegraph.errors.DataError`. A sample that arrives behind what has
already been processed (only a stream the watermark does not wait for, the pan, can: its topic
ran behind the others) is one too, or with ``late="drop"`` (a live node, whose topics arrive on
threads of their own) is left out, counted in :attr:`VehicleEvents.late` and reported in one
:class:`LateSampleWarning` per role. Sonar before the first velocity sample, after the velocity
stream's last sample, or more than ``navigation.max_gap`` after the latest one (no odometry to
place it) is counted and left out. Every stream's span is watched
(:class:`~linegraph.sources.vehicle.coverage.StreamCoverage`).
"""

from __future__ import annotations

import heapq
import itertools
import math
import warnings
from typing import Optional, Sequence

from linegraph.sources.bags.messages import (BodyVelocity, ImuSample, PanSample, PlanSample, Sample, SonarFrame, SonarImage,
                                     SonarPing, SonarPoints, TruthSample)
from linegraph.errors import CoverageWarning, DataError
from linegraph.limits import MAX_STREAM_LAG, MAX_WAITING_SAMPLES
from linegraph.stream import Event, LineScan
from linegraph.sources.vehicle.config import VehicleConfig
from linegraph.sources.vehicle.coverage import StreamCoverage
from linegraph.sources.vehicle.navigation import Navigator
from linegraph.sources.vehicle.sonar import SonarFrontend

#: processing order of samples with equal stamps
_PRIORITY = {"imu": 0, "velocity": 1, "pan": 2, "sonar": 3}

#: the sample types each role takes (ground truth and an autopilot's plan never become events,
#: but are checked alike)
SAMPLE_TYPES: dict[str, tuple[type, ...]] = {
    "imu": (ImuSample,), "velocity": (BodyVelocity,), "pan": (PanSample,),
    "sonar": (SonarFrame, SonarImage, SonarPing, SonarPoints), "ground_truth": (TruthSample,),
    "plan": (PlanSample,)}


class LateSampleWarning(UserWarning):
    """Samples of a stream arrived after later events had been made from the others, and were left out."""


def check_sample(role: str, sample) -> None:
    """A one-line DataError unless ``sample`` is one of the types ``role`` takes."""
    kinds = SAMPLE_TYPES.get(role)
    if kinds is None:
        raise DataError(f"no events come from role {role!r}; roles: {', '.join(SAMPLE_TYPES)}")
    if not isinstance(sample, kinds):
        raise DataError(f"a {role} sample must be a {' or '.join(k.__name__ for k in kinds)}, "
                        f"got {type(sample).__name__}")


class VehicleEvents:
    """``push(role, sample)`` returns the events that became ready; ``finish()`` the rest.

    ``roles`` are the streams to wait for (default: those the config's topics name, except
    ground truth, which never becomes an event). ``late``: ``"error"`` (a bag: its order is
    the recorded one) or ``"drop"`` (a live node) for a sample behind what was processed.
    ``bounded``: the navigation keeps only the track the waiting pings need
    (:class:`~linegraph.sources.vehicle.navigation.Navigator`), so memory does not grow with the messages.
    """

    def __init__(self, cfg: VehicleConfig = VehicleConfig(), roles: Optional[Sequence[str]] = None,
                 late: str = "error", bounded: bool = False):
        if late not in ("error", "drop"):
            raise ValueError(f"late must be 'error' or 'drop', got {late!r}")
        self.cfg = cfg
        self.late_policy = late
        #: samples left out per role because they arrived behind what was processed (late="drop")
        self.late: dict[str, int] = {}
        roles = cfg.topic_roles() if roles is None else {r: r for r in roles}
        self.waits = [r for r in ("velocity", "imu", "sonar") if r in roles]
        self.nav = Navigator(cfg.navigation, bounded=bounded)
        self.sonar = SonarFrontend(cfg.sonar, self.nav.pose_at, f"sonar topic {cfg.topics.sonar!r}")
        self._heap: list = []
        self._seq = itertools.count()
        self._latest: dict[str, float] = {}
        self._done = -math.inf  # stamp of the last sample processed
        self._ready: list[Event] = []  # events made before a sample that raised, not yet returned
        self._started = False  # a velocity sample was processed
        self.early_sonar = 0
        #: sonar samples left out because the velocity stream had stopped or had a gap at their stamp
        self.unnavigated_sonar = 0
        self.samples = dict.fromkeys(_PRIORITY, 0)
        self.coverage = StreamCoverage()
        #: waited-for roles found silent (more than limits.MAX_STREAM_LAG behind the newest sample)
        self.silent: set[str] = set()
        self.warned_silent: set[str] = set()

    def push(self, role: str, sample: Sample) -> list[Event]:
        """Add one sample of ``role``; the events that are now ready, in time order."""
        if role not in _PRIORITY:
            raise DataError(f"no events come from role {role!r}; roles: {', '.join(_PRIORITY)}")
        check_sample(role, sample)
        t = float(sample.t)
        last = self._latest.get(role)
        if last is not None and t < last:
            raise DataError(f"{role} stamps go back: {t:.6f} s after {last:.6f} s")
        if t < self._done:
            return self._late(role, t)
        self._latest[role] = t
        self.silent.discard(role)
        self.coverage.observe(role, t)
        heapq.heappush(self._heap, (t, _PRIORITY[role], next(self._seq), role, sample))
        return self._release(self._watermark())

    def _watermark(self) -> float:
        """The stamp up to which every waited-for stream has reported. When more than
        ``limits.MAX_WAITING_SAMPLES`` wait, a stream more than ``limits.MAX_STREAM_LAG`` behind
        the newest sample is taken as silent (one warning) and no longer waited for until it
        reports again; meanwhile samples are released up to ``MAX_STREAM_LAG`` behind the newest,
        so the buffer stays bounded when a topic stops or never starts."""
        newest = max(self._latest.values())
        active = [r for r in self.waits if r not in self.silent]
        mark = min((self._latest.get(r, -math.inf) for r in active), default=newest)
        if newest - mark > MAX_STREAM_LAG and len(self._heap) > MAX_WAITING_SAMPLES:
            for r in active:
                if newest - self._latest.get(r, -math.inf) > MAX_STREAM_LAG:
                    self._declare_silent(r, newest)
            active = [r for r in self.waits if r not in self.silent]
            mark = min((self._latest.get(r, -math.inf) for r in active), default=newest)
        return min(mark, newest - MAX_STREAM_LAG) if self.silent else mark

    def _declare_silent(self, role: str, newest: float) -> None:
        self.silent.add(role)
        if role in self.warned_silent:
            return
        self.warned_silent.add(role)
        since = "has sent nothing" if role not in self._latest else \
            f"is {newest - self._latest[role]:.1f} s behind"
        warnings.warn(f"{role} topic {self.cfg.topic_roles().get(role, '')!r} {since} while the others went on: "
                      f"samples older than {MAX_STREAM_LAG:g} s are processed without it until it reports "
                      "again (limits.MAX_STREAM_LAG)", CoverageWarning, stacklevel=5)

    def _late(self, role: str, t: float) -> list[Event]:
        """A sample behind what was processed: refused, or left out and counted (module docstring)."""
        what = f"{role} sample at {t:.6f} s arrived after events up to {self._done:.6f} s were made"
        if self.late_policy == "error":
            raise DataError(what)
        if role not in self.late:
            warnings.warn(f"{what} (its topic {self.cfg.topic_roles().get(role, '')!r} runs behind the others): "
                          "left out, as any later late one will be, counted in late_samples_dropped",
                          LateSampleWarning, stacklevel=3)
        self.late[role] = self.late.get(role, 0) + 1
        return []

    def finish(self) -> list[Event]:
        """Process every sample still waiting (the end of a bag)."""
        return self._release(math.inf)

    def _release(self, until: float) -> list[Event]:
        out, self._ready = self._ready, []
        while self._heap and self._heap[0][0] <= until:
            t, _, _, role, sample = heapq.heappop(self._heap)
            self._done = t
            self.samples[role] += 1
            try:
                out.extend(self._process(role, sample))
            except DataError:
                # the events made before the refused sample are kept for the next call: a live
                # caller that reports the error and goes on loses nothing but that sample
                self._ready = out
                raise
        if self.nav.bounded:  # later pings come after _done; the waiting ones from their first
            self.nav.forget_before(min(self._done, self.sonar.oldest_ping()))
        return out

    def _process(self, role: str, s) -> list[Event]:
        """One sample, in stamp order (its type was checked by :meth:`push`)."""
        if role == "imu":
            self.nav.imu(s)
            return []
        if role == "velocity":
            self._started = True
            ctrl = self.nav.velocity(s)
            return [] if ctrl is None else [ctrl]
        if role == "pan":
            self.sonar.pan = float(s.pan)
            return []
        if not self._started:
            self.early_sonar += 1
            return []
        if s.t > self._latest["velocity"] or s.t - self.nav.last_velocity_time > self.cfg.navigation.max_gap:
            # past the velocity stream's end, or inside a gap of it (a DVL that lost lock or
            # stopped): a keyframe here would take a held, stale pose that no measurement backs
            self.unnavigated_sonar += 1
            return []
        scan = self._keyframe(s)
        if scan is None:
            return []
        heading = self.nav.heading(scan.t)
        return [scan] if heading is None else [heading, scan]

    def _keyframe(self, s: Sample) -> Optional[LineScan]:
        if isinstance(s, SonarFrame):
            return self.sonar.frame(s)
        if isinstance(s, SonarPing):
            return self.sonar.ping(s)
        if isinstance(s, SonarPoints):
            return self.sonar.points(s)
        return self.sonar.image(s)  # the last type check_sample admits for the sonar

    @property
    def initial_yaw(self) -> float:
        """The first compass yaw (the map frame's heading at the start), 0 without a compass."""
        return self.nav.first_yaw if self.nav.first_yaw is not None and self.cfg.navigation.use_compass else 0.0
