"""Which part of a run each sensor stream covers: first and last stamp, count, longest gap.

Real logs do not start and stop all their topics together: a truth source comes up last, a
DVL loses bottom lock and goes quiet, a sonar driver dies halfway. :class:`StreamCoverage`
watches the stamps of every stream as they arrive and names, with the span it covers, each
stream that starts late, ends early or falls silent for longer than a gap bound, measured
against the span of all streams together -- so the user learns which part of the run has no
data behind it instead of reading it off a drifting estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Span:
    """The stamps one stream has shown: first, last, how many, and its longest gap (and where)."""

    first: float
    last: float
    count: int = 1
    gap: float = 0.0
    gap_start: float = math.nan

    def add(self, t: float) -> None:
        if t - self.last > self.gap:
            self.gap, self.gap_start = t - self.last, self.last
        self.last = max(self.last, t)
        self.count += 1


class StreamCoverage:
    """``observe(role, t)`` for every sample; :meth:`problems` names the streams that do not
    cover the run (module docstring); :meth:`as_metrics` is the table for metrics.json."""

    def __init__(self) -> None:
        self.spans: dict[str, Span] = {}

    def observe(self, role: str, t: float) -> None:
        span = self.spans.get(role)
        if span is None:
            self.spans[role] = Span(t, t)
        else:
            span.add(t)

    def run_span(self) -> tuple[float, float]:
        """From the first stamp of any stream to the last of any."""
        if not self.spans:
            return math.nan, math.nan
        return min(s.first for s in self.spans.values()), max(s.last for s in self.spans.values())

    def problems(self, max_gap: float, topics: dict[str, str]) -> list[str]:
        """One line per stream that starts more than ``max_gap`` s after the run, ends more than
        that before it, or has a gap longer than that; ``topics`` names each role's topic."""
        t0, t1 = self.run_span()
        out = []
        for role, s in self.spans.items():
            name = f"{role} ({topics.get(role, 'no topic')}, {s.count} messages, {s.first - t0:.1f}-{s.last - t0:.1f} s "
            name += f"of the run's {t1 - t0:.1f} s)"
            if s.first - t0 > max_gap:
                out.append(f"{name} starts {s.first - t0:.1f} s after the run")
            if t1 - s.last > max_gap:
                out.append(f"{name} ends {t1 - s.last:.1f} s before the run")
            if s.gap > max_gap:
                out.append(f"{name} is silent for {s.gap:.1f} s from {s.gap_start - t0:.1f} s")
        return out

    def as_metrics(self, topics: dict[str, str]) -> dict[str, dict]:
        """Per role: topic, first and last stamp (s from the run's first), messages, longest gap."""
        t0, _ = self.run_span()
        return {role: {"topic": topics.get(role, ""), "first_s": s.first - t0, "last_s": s.last - t0,
                       "messages": s.count, "longest_gap_s": s.gap} for role, s in self.spans.items()}
