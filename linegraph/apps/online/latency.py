"""Wall times of the online calls in constant memory: a log-spaced histogram per stream.

A live node runs for hours at tens of messages a second, so the latency is summarised as it
comes instead of kept per call. Durations fall into bins ``BINS_PER_DECADE`` to a decade
from ``LOW`` s (1e-7 s to 1e4 s, and one bin each below and above), ``counts[k]`` of them in
bin ``k``; a quantile is the geometric middle of the bin that holds its rank, so it is within
half a bin, ``10**(1 / (2 * BINS_PER_DECADE)) - 1`` = 1.2 %, of the exact one, and clipped to
the exact minimum and maximum, which are kept (as is the count).
"""

from __future__ import annotations

import math

import numpy as np

#: bins a decade: half a bin is 1.2 %, finer than the run-to-run spread of wall times
BINS_PER_DECADE = 100
#: s, the lowest bin edge: a tenth of a microsecond, below any call's overhead
LOW = 1e-7
#: decades covered (to 1e4 s: nearly three hours, longer than any call can take)
DECADES = 11
_BINS = BINS_PER_DECADE * DECADES


class LatencyHistogram:
    """Durations (s) in log-spaced bins (module docstring): count, min, max exact, quantiles to 1.2 %."""

    def __init__(self) -> None:
        self.counts = np.zeros(_BINS + 2, dtype=np.int64)  # under LOW, the bins, over the top
        self.n = 0
        self.min = math.inf
        self.max = -math.inf

    def add(self, seconds: float) -> None:
        """Count one duration."""
        s = float(seconds)
        k = 0 if s < LOW else min(_BINS + 1, 1 + int(math.log10(s / LOW) * BINS_PER_DECADE))
        self.counts[k] += 1
        self.n += 1
        self.min, self.max = min(self.min, s), max(self.max, s)

    def quantile(self, q: float) -> float:
        """The ``q``-quantile (0..1) of the durations, s (NaN when none)."""
        if not self.n:
            return math.nan
        rank = math.floor(q * (self.n - 1))  # the sorted index numpy's quantile starts from
        k = int(np.searchsorted(np.cumsum(self.counts), rank + 1))
        middle = LOW * 10 ** ((k - 0.5) / BINS_PER_DECADE)  # bin k spans LOW*10**((k-1)/B .. k/B)
        return min(max(middle, self.min), self.max)


class LatencyRecord:
    """``(role, seconds, keyframes made)`` of every call, summarised per role, for the calls that
    made a keyframe, and for all calls."""

    def __init__(self) -> None:
        self.roles: dict[str, LatencyHistogram] = {}
        self.keyframe = LatencyHistogram()
        self.all = LatencyHistogram()

    def add(self, role: str, seconds: float, keyframes: int) -> None:
        """One call of ``role`` that took ``seconds`` and made ``keyframes`` keyframes."""
        self.roles.setdefault(role, LatencyHistogram()).add(seconds)
        self.all.add(seconds)
        if keyframes > 0:
            self.keyframe.add(seconds)

    def stats(self, per_role: bool = False) -> dict[str, float]:
        """``latency_{keyframe,all}_ms_{median,p95,p99,max}`` and ``latency_{..}_messages``, the
        same per role (``latency_role_{role}_..``) with ``per_role``; a group without calls is left out."""
        groups = {"keyframe": self.keyframe, "all": self.all}
        if per_role:
            groups.update({f"role_{r}": h for r, h in sorted(self.roles.items())})
        out: dict[str, float] = {}
        for name, h in groups.items():
            if h.n:
                out.update({f"latency_{name}_ms_median": h.quantile(0.5) * 1e3,
                            f"latency_{name}_ms_p95": h.quantile(0.95) * 1e3,
                            f"latency_{name}_ms_p99": h.quantile(0.99) * 1e3,
                            f"latency_{name}_ms_max": h.max * 1e3, f"latency_{name}_messages": h.n})
        return out
