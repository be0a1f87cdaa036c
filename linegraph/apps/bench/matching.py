"""Matching extracted segments to the visible walls of a frame, and the tally of one row of
an extraction table (found %, d_h / d_rho / d_theta, time): shared by ``linegraph bench
extraction``'s arena rows (:mod:`linegraph.apps.bench.extraction`) and its kinds of scans
(:mod:`linegraph.apps.bench.scan_kinds`), which import it from here, not from each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from linegraph.frontend.uncertainty import H_EXTRACTION
from linegraph.geometry import Segment, angle_diff, line_distance

FOUND_GATE = 0.3          # d_h (m, 25 deg = 1 m)


@dataclass
class Tally:
    """Accumulates one row of the extraction table."""

    segments: int = 0
    found: int = 0
    visible: int = 0
    frames: int = 0
    times: list = field(default_factory=list)     # per frame: median over REPEATS (s)
    d_h: list = field(default_factory=list)
    d_rho: list = field(default_factory=list)
    d_theta: list = field(default_factory=list)

    def add_time(self, seconds: float) -> None:
        self.frames += 1
        self.times.append(seconds)

    def row(self, image_ms: float) -> dict:
        def rmse(v):
            return float(np.sqrt(np.mean(np.square(v)))) if len(v) else float("nan")

        def std(v):
            return float(np.std(v)) if len(v) else float("nan")

        ms = 1e3 * float(np.median(self.times)) if self.times else float("nan")
        return {"frames": self.frames, "segments": self.segments, "visible": self.visible, "found": self.found,
                "pct_found": 100.0 * self.found / max(self.visible, 1),
                "rmse_dh_cm": 100 * rmse(self.d_h), "std_dh_cm": 100 * std(self.d_h),
                "rmse_drho_cm": 100 * rmse(self.d_rho), "std_drho_cm": 100 * std(self.d_rho),
                "rmse_dtheta_deg": rmse(self.d_theta), "std_dtheta_deg": std(self.d_theta),
                "ms_per_frame": ms, "fps": 1e3 / ms if ms > 0 else float("nan"),
                "fps_with_image": 1e3 / (ms + image_ms) if ms > 0 else float("nan")}


def match(extracted: list[Segment], visible, tally: Tally) -> None:
    """Count found visible lines and record the best match's errors (see module doc)."""
    tally.segments += len(extracted)
    tally.visible += len(visible)
    if not extracted or not visible:
        return
    E = np.array([[s.rho, s.theta] for s in extracted])
    for v in visible:
        d = line_distance(E, np.array([v.segment.rho, v.segment.theta]), h=H_EXTRACTION)
        lo, hi = v.segment.interval()
        t = np.array([-np.sin(v.segment.theta), np.cos(v.segment.theta)])
        best = None
        for i in np.argsort(d):
            if d[i] >= FOUND_GATE:
                break
            s = extracted[i].endpoints() @ t
            if min(hi, s.max()) - max(lo, s.min()) > 0:
                best = i
                break
        if best is None:
            continue
        tally.found += 1
        tally.d_h.append(float(d[best]))
        e = extracted[best]
        # compare in the truth's form (canonical forms agree except for lines through the sensor)
        flip = abs(angle_diff(e.theta, v.segment.theta)) > np.pi / 2
        rho_e, th_e = (-e.rho, e.theta + np.pi) if flip else (e.rho, e.theta)
        tally.d_rho.append(float(rho_e - v.segment.rho))
        tally.d_theta.append(float(np.rad2deg(angle_diff(th_e, v.segment.theta))))
