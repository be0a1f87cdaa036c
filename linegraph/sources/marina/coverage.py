"""Do the navigation logs cover the scans? One check for every source a marina run needs.

Sources: the DVL (velocity) and the MTi (heading, yaw rate, and the clock of the Control
events); the DGPS is the truth the run is scored against, checked apart
(:func:`check_truth_coverage`). The sonar of the real log starts 3 min before the navigation
and stops 6 min before it, so the scans a run can use are those whose pings all lie inside the
span of *some* navigation log (their union); that is the span every navigation source must
cover, give or take ``LIMITS.coverage_slack`` at each end::

    need = [first ping of the first such scan, last ping of the last such scan]
    source ok  <=>  start <= need_0 + slack  and  end >= need_1 - slack

A source that does not (a truncated copy, a log of another run) would leave scans
unestimated or unscored without a word, so it is refused with one line saying which log
covers what; with ``MarinaConfig.allow_partial_navigation`` the run instead keeps only the
span every source covers (``[max start, min end]``) and says so in one warning.

The truth estimates nothing, so a DGPS log that misses part of the run neither refuses it nor
shortens the navigation: the run is scored on the scans the DGPS covers, and one warning names
the span it covers and how many scans that leaves (no slack: every unscored scan is reported).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Optional

import numpy as np

from linegraph.limits import LIMITS
from linegraph.errors import DataError

#: The logs of a run: field of the dataset, name, what it gives.
SOURCES = (("dvl", "DVL", "velocity"), ("mti", "MTi", "heading, yaw rate"), ("dgps", "DGPS", "truth"))
#: The logs the estimate needs (the truth only scores it).
NAVIGATION = ("dvl", "mti")


@dataclass(frozen=True)
class LogSpan:
    """The time span of one navigation log: ``label``, ``role``, ``source`` file (may be empty), s."""

    label: str
    role: str
    source: str
    start: float
    end: float

    def describe(self) -> str:
        name = f" {Path(self.source).name}" if self.source else ""
        return f"{self.label}{name} {self.start:.1f}-{self.end:.1f} s"


def log_span(label: str, role: str, log) -> LogSpan:
    """The first and last finite time of ``log.time`` (the loaders return them sorted)."""
    t = np.asarray(log.time, dtype=np.float64)
    t = t[np.isfinite(t)]
    if t.size < 2:
        raise DataError(f"{label}: fewer than two samples with a finite time")
    return LogSpan(label, role, str(getattr(log, "source", "")), float(t.min()), float(t.max()))


def scan_ping_spans(scans, point_t: np.ndarray, scan_indices=None, t_end: float = np.inf) -> np.ndarray:
    """``(m, 2)`` first and last ping time of each requested scan that has points and ends by
    ``t_end``, in scan order."""
    idx = range(len(scans)) if scan_indices is None else scan_indices
    spans = []
    for i in idx:
        tp = point_t[scans.scan(i)]
        if tp.size and tp.max() <= t_end:
            spans.append((float(tp.min()), float(tp.max())))
    return np.array(spans, dtype=np.float64).reshape(-1, 2)


def check_coverage(data, point_t: np.ndarray, allow_partial: bool = False, scan_indices=None,
                   t_end: float = np.inf, slack: float = LIMITS.coverage_slack) -> Optional[tuple[float, float]]:
    """Refuse navigation logs that do not cover the scans (module docstring).

    Returns:
        None when every source covers the scans (the run goes on unchanged); with
        ``allow_partial`` and a short source, the span ``(t0, t1)`` every source covers, to
        which the caller clips the run (after one warning).

    Raises:
        DataError: a source does not cover the scans (and ``allow_partial`` is False), or no
            scan lies inside any navigation log.
    """
    spans = [log_span(label, role, getattr(data, key)) for key, label, role in SOURCES]
    logs = "logs span " + ", ".join(s.describe() for s in spans)
    spans = [s for s, (key, *_) in zip(spans, SOURCES) if key in NAVIGATION]
    scan = scan_ping_spans(data.scans, point_t, scan_indices, t_end)
    union = (min(s.start for s in spans), max(s.end for s in spans))
    inside = scan[(scan[:, 0] >= union[0]) & (scan[:, 1] <= union[1])]
    if inside.shape[0] == 0:
        raise DataError(f"no scan lies inside the navigation logs ({logs}; the scans run {_span(scan)})")
    need = (float(inside[0, 0]), float(inside[-1, 1]))
    short = [_shortfall(s, need, slack) for s in spans]
    short = [s for s in short if s]
    if not short:
        return None
    what = (f"{'; '.join(short)} (truncated?): {logs}; the {inside.shape[0]} scans inside the navigation need "
            f"{need[0]:.1f}-{need[1]:.1f} s")
    if not allow_partial:
        raise DataError(f"navigation does not cover the scans: {what}; set marina.allow_partial_navigation = true "
                        "to run on the part every log covers")
    common = (max(s.start for s in spans), min(s.end for s in spans))
    n_kept = int(((inside[:, 0] >= common[0]) & (inside[:, 1] <= common[1])).sum())
    if n_kept == 0:
        raise DataError(f"navigation does not cover the scans and no scan lies in the part every log covers: {what}")
    warnings.warn(f"{what}: running on the {n_kept} scans inside {common[0]:.1f}-{common[1]:.1f} s, the part every "
                  "log covers (MarinaConfig.allow_partial_navigation)", stacklevel=3)
    return common


def check_truth_coverage(dgps, scan_times) -> tuple[float, float]:
    """The span ``(t0, t1)`` of the DGPS (the truth) and, when it does not cover every scan of
    the run (times ``scan_times``, s), one warning naming the span it covers and the scans
    inside it, which are the ones the run keeps and scores.

    Raises:
        DataError: no scan of the run lies inside the DGPS span (nothing could be scored).
    """
    span = log_span("DGPS", "truth", dgps)
    t = np.asarray(scan_times, dtype=np.float64)
    inside = (t >= span.start) & (t <= span.end)
    if t.size and not inside.any():
        raise DataError(f"the DGPS log (truth) covers none of the run's {t.size} scans: {span.describe()}, "
                        f"the scans {t.min():.1f}-{t.max():.1f} s")
    if t.size and not inside.all():
        run = t.max() - t.min()
        covered = (min(t.max(), span.end) - max(t.min(), span.start)) / run if run > 0 else 1.0
        name = f" {Path(span.source).name}" if span.source else ""
        warnings.warn(f"the DGPS log (truth){name} covers {span.start:.1f}-{span.end:.1f} s, "
                      f"{int(inside.sum())} of the run's {t.size} scans ({t.min():.1f}-{t.max():.1f} s, "
                      f"{100 * covered:.1f} % of its span; truncated?): the run is scored on those scans only",
                      stacklevel=3)
    return span.start, span.end


def _shortfall(span: LogSpan, need: tuple[float, float], slack: float) -> str:
    """How ``span`` misses ``need`` ('' when it does not)."""
    out = []
    if span.start > need[0] + slack:
        out.append(f"starts {span.start - need[0]:.1f} s late")
    if span.end < need[1] - slack:
        out.append(f"ends {need[1] - span.end:.1f} s early")
    return f"the {span.label} log ({span.role}) {' and '.join(out)}" if out else ""


def _span(scan: np.ndarray) -> str:
    return f"{scan[0, 0]:.1f}-{scan[-1, 1]:.1f} s" if scan.size else "nowhere (no scan points)"


def clip_log(log, t0: float, t1: float):
    """A copy of a loader's log (a frozen dataclass) keeping only the samples in ``[t0, t1]``:
    every array field with one entry per sample is sliced alike."""
    t = np.asarray(log.time)
    keep = (t >= t0) & (t <= t1)
    arrays = {f.name: getattr(log, f.name)[keep] for f in fields(log)
              if isinstance(getattr(log, f.name), np.ndarray) and getattr(log, f.name).shape[:1] == t.shape}
    return replace(log, **arrays)
