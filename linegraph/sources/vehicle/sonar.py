"""Sonar samples as keyframes: multibeam frames, MSIS pings gathered into sectors, point clouds.

* A multibeam frame (:class:`~linegraph.sources.bags.messages.SonarFrame`) is one
  :class:`~linegraph.stream.LineScan` (at most one per ``keyframe_interval``), through
  :func:`linegraph.frontend.scan.frame_to_scan` with thresholds measured on the frame.
* MSIS pings (:class:`~linegraph.sources.bags.messages.SonarPing`) each give their returns (bins at
  least ``ping_threshold`` of the ping's strongest and ``ping_snr`` times its median, beyond
  ``min_range``; image pings: the sector's image chain, first returns under ``ping_snr`` times
  the ping's median left out), placed in the vehicle frame at the ping's time. When the head
  has turned ``sector_deg``, or turns back (a sector scan's sweep ends), the sector's points
  are motion-compensated to its last ping, ``q_ref = T(t_ref)^-1 T(t_p) q`` with the
  dead-reckoned poses ``T`` (:mod:`linegraph.sources.vehicle.navigation`; only the relative motion
  over one sector enters), and go to the point Hough (``msis_hough``), as the marina log does.
* A point cloud (:class:`~linegraph.sources.bags.messages.SonarPoints`) is projected on the sonar's
  x-y plane and goes to the same point Hough.

A frame with at least ``warn_returns`` returns that yields no line is counted
(:attr:`SonarFrontend.silent_frames`): the sign of settings that do not fit the sonar.

Pings wait for their sector in bounded memory: at most ``STALLED_SECTORS`` sectors' worth at
the head's measured step (:data:`linegraph.limits.MAX_SECTOR_PINGS` while the step is unknown,
or zero). Beyond that the head has stalled -- pings arrive but the bearing does not sweep, so
no sector closes and no keyframe is made -- and the oldest pings are dropped
(:attr:`SonarFrontend.pings_dropped`), with one :class:`StalledHeadWarning`.
"""

from __future__ import annotations

import math
import warnings
from collections import deque
from dataclasses import asdict, dataclass, replace
from typing import Callable, Optional

import numpy as np

from linegraph.sources.bags.messages import SonarFrame, SonarImage, SonarPing, SonarPoints
from linegraph.frontend import extract_lines
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.frontend.scan import frame_thresholds, frame_to_scan
from linegraph.frontend.sonar_image import image_points, multilook, quantum
from linegraph.geometry import compensate, compose, transform_points, wrap_angle
from linegraph.limits import MAX_SECTOR_PINGS, STALLED_SECTORS
from linegraph.stream import LineObservation, LineScan
from linegraph.sources.vehicle.config import SonarConfig


def point_lines(t: float, xy: np.ndarray, params: MsisHoughParams, pings: Optional[np.ndarray] = None) -> LineScan:
    """Vehicle-frame points ``xy`` (P, 2) of one sector or cloud as a :class:`LineScan` (point
    Hough); ``pings`` (P,): the ping each point came from, when known (``params.min_pings``)."""
    b = np.arctan2(xy[:, 1], xy[:, 0])
    r = np.hypot(xy[:, 0], xy[:, 1])
    lines = extract_lines(b, r, method="msis_hough", xy=xy, pings=pings, **asdict(params))
    return LineScan(float(t), tuple(LineObservation.from_segment(ln.segment, ln.cov) for ln in lines))


def ping_support(p: MsisHoughParams, range_max: float, step: float, points_per_ping: float) -> dict:
    """The point Hough's support counted in pings: a wall of ``min_length`` seen at the sonar's
    range, at 60 deg incidence, spans ``K = max(3, ceil(min_length cos 60 / (range_max step)))``
    pings (``step`` rad), each with the sector's median ``points_per_ping`` returns; a line
    needs ``K`` distinct pings and ``min_points = min_votes = max(K, ceil(K points_per_ping))``
    points, never more than ``p`` asks. ``p``'s counts (the marina's 40) suit an echo band
    metres thick; a sonar image's first returns are a few bins a ping, where 40 points would
    drop every wall that fewer than ~15 pings reach (most walls of a turn at 30 m)."""
    pings = max(3, math.ceil(0.5 * p.min_length / (range_max * step) - 1e-9))
    points = max(pings, math.ceil(pings * points_per_ping))
    return {"min_points": max(2, min(p.min_points, points)), "min_votes": min(p.min_votes, points),
            "min_pings": max(p.min_pings, pings)}


#: head steps a sector must have turned before the head turning back closes it
REVERSAL_STEPS = 10

#: times a sector's quiet first returns are cleared and the chain run again (each pass uncovers
#: the return behind; a ping with more blips than this in front of its wall gives no return)
_QUIET_PASSES = 3


def _quiet_points(pts, power: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Per point of ``pts``: its ping's first return peaks under the ping's ``floor`` (power)."""
    peak = np.zeros(power.shape[1])
    np.maximum.at(peak, pts.beam, power[pts.bin, pts.beam])
    return peak[pts.beam] < floor[pts.beam]


class StalledHeadWarning(UserWarning):
    """MSIS pings keep arriving but the head does not turn: no keyframe is made from them."""


@dataclass(frozen=True)
class _RawPing:
    """An image ping waiting for its sector: its bearing, bins, intensities and the mounting
    (with the pan) at its time; its returns are found when the sector closes."""

    bearing: float
    ranges: np.ndarray
    intensities: np.ndarray
    mount: tuple[float, float, float]


class SonarFrontend:
    """Sonar samples in, keyframes out (module docstring); ``pose_at(t)`` gives dead-reckoned
    poses; ``name`` (the sonar topic) is what the stalled-head warning names."""

    def __init__(self, cfg: SonarConfig, pose_at: Callable[[np.ndarray], np.ndarray], name: str = "sonar"):
        self.cfg = cfg
        self.pose_at = pose_at
        self.name = name
        self.pan = 0.0
        self.frames = 0
        self.silent_frames = 0
        self.pings_dropped = 0  # pings dropped unused while the head stalled
        self.thresholds: list = []  # FrameThresholds of the frames used
        self._last_frame = -np.inf
        # (t, (k, 2) points in V or an image ping to find them in, head step)
        self._pings: deque[tuple[float, object, float]] = deque()
        self._cap: Optional[int] = None  # pings a sector may hold, once the head's step is measured
        self._turned = 0.0
        self._last_bearing: Optional[float] = None
        self._direction = 0  # the head's sense of turning (+1, -1; 0 before it has moved)
        self._steps: list[float] = []  # head steps between pings, rad
        self._bin = np.nan  # range-bin spacing of the pings, m
        self._range_max = np.inf

    def _mount(self) -> tuple[float, float, float]:
        return compose(self.cfg.mount, (0.0, 0.0, self.pan))

    def _count(self, n_returns: int, scan: LineScan) -> LineScan:
        self.frames += 1
        if n_returns >= self.cfg.warn_returns and not scan.lines:
            self.silent_frames += 1
        return scan

    def frame(self, s: SonarFrame) -> Optional[LineScan]:
        """One multibeam frame as a keyframe, or None within ``keyframe_interval`` of the last."""
        if not self._keyframe_due(s.t):
            return None
        range_max = float(s.range_max) if np.isfinite(s.range_max) else None
        scan = self._frame_scan(s.t, (s.bearings, s.ranges, s.intensities), (s.bearings, s.ranges), range_max)
        return self._count(len(s.ranges), scan)

    def image(self, s: SonarImage) -> Optional[LineScan]:
        """One polar sonar image as a keyframe (at most one per ``keyframe_interval``): the
        image chain's first-return points (``sonar.image_chain``), weighted by their intensity
        above the background, then as a multibeam frame whose thresholds come from its beams'
        strongest points."""
        if not self._keyframe_due(s.t):
            return None
        chain = self._chain(s.intensity)
        intensity, ranges = multilook(s.intensity, s.ranges, chain)
        pts = image_points(intensity, ranges, s.bearings, chain)
        peaks = pts.category("a")[:2] if len(pts) else None
        scan = self._frame_scan(s.t, pts.category("c"), peaks, float(s.ranges[-1]))
        return self._count(int(len(pts.peak)), scan)

    def _chain(self, intensity: np.ndarray):
        """The image chain's settings for this image: a "linear" image with a negative value is
        in dB (power or intensity is never negative; drivers that publish float32 dB write
        their levels relative to full scale, below 0), so it is read as dB."""
        chain = self.cfg.image_chain
        if chain.scale == "linear" and intensity.size and float(np.min(intensity)) < 0:
            return replace(chain, scale="db")
        return chain

    def _keyframe_due(self, t: float) -> bool:
        """True (and ``t`` taken as the last keyframe) unless within ``keyframe_interval`` of it."""
        if t - self._last_frame < self.cfg.keyframe_interval:
            return False
        self._last_frame = t
        return True

    def _frame_scan(self, t: float, points: tuple, peaks: Optional[tuple], range_max: Optional[float]) -> LineScan:
        """``points`` (bearings, ranges, weights or None) through the multibeam extractor, with
        ``auto_thresholds`` measured on ``peaks`` (bearings, ranges; one return a beam)."""
        params: dict = {} if range_max is None else {"max_range": range_max}
        if self.cfg.auto_thresholds and self.cfg.method == "split_merge" and peaks is not None:
            th = frame_thresholds(*peaks)
            self.thresholds.append(th)
            params.update(th.params())
        return frame_to_scan(t, *points, self._mount(), self.cfg.method, **params)

    def _ping_points(self, s: SonarPing) -> np.ndarray:
        """The ping's returns in V at its own time, (k, 2)."""
        r = np.asarray(s.ranges, float)
        keep = r >= self.cfg.min_range
        if s.intensities is not None and keep.any():
            w = np.asarray(s.intensities, float)
            floor = max(self.cfg.ping_threshold * w[keep].max(), self.cfg.ping_snr * float(np.median(w)))
            keep &= (w >= floor) & (w > 0)
        r = r[keep]
        q = np.column_stack([r * np.cos(s.bearing), r * np.sin(s.bearing)])
        return transform_points(self._mount(), q) if len(q) else np.zeros((0, 2))

    def ping(self, s: SonarPing) -> Optional[LineScan]:
        """Add one MSIS ping; a keyframe when the head has turned ``sector_deg`` since the sector
        began, or when it reverses (a sector scan's sweep ends: the pings so far are its line
        set, each bearing once, and the ping that turns back begins the next)."""
        step, reversed_scan = 0.0, None
        if self._last_bearing is not None:
            signed = float(wrap_angle(s.bearing - self._last_bearing))
            step = abs(signed)
            direction = int(np.sign(signed))
            if direction and self._direction and direction != self._direction and self._swept():
                reversed_scan, step = self._close_sector(), 0.0
            self._direction = direction or self._direction
            self._turned += step
            if len(self._steps) < 100 and step > 0:
                self._steps.append(step)
        self._last_bearing = float(s.bearing)
        if np.isnan(self._bin) and s.intensities is not None and len(s.ranges) > 1:
            self._bin = float(np.median(np.diff(np.sort(s.ranges))))
        self._range_max = min(self._range_max, float(s.range_max))
        entry = _RawPing(s.bearing, s.ranges, s.intensities, self._mount()) if s.image else self._ping_points(s)
        self._pings.append((s.t, entry, step))
        if self._turned < np.deg2rad(self.cfg.sector_deg):
            self._bound_pings()
            return reversed_scan
        return self._close_sector() if reversed_scan is None else reversed_scan

    def _swept(self) -> bool:
        """The sector has turned ``REVERSAL_STEPS`` head steps: a reversal before that is the
        head's jitter, not the end of a sweep, and leaves the sector open."""
        step = float(np.median(self._steps)) if self._steps else 0.0
        return step > 0 and self._turned >= REVERSAL_STEPS * step

    def oldest_ping(self) -> float:
        """The stamp of the oldest ping waiting for its sector (inf when none waits)."""
        return self._pings[0][0] if self._pings else math.inf

    def ping_cap(self) -> int:
        """The most pings a sector may hold (module docstring)."""
        if self._cap is not None:
            return self._cap
        step = float(np.median(self._steps)) if self._steps else 0.0
        cap = MAX_SECTOR_PINGS
        if step > 0:
            per_sector = math.ceil(math.radians(self.cfg.sector_deg) / step - 1e-6)  # 200.0000001 is 200
            cap = min(cap, STALLED_SECTORS * per_sector)
        if len(self._steps) == 100:  # the step is measured on the first 100 and kept
            self._cap = cap
        return cap

    def _bound_pings(self) -> None:
        """Drop the oldest pings beyond :meth:`ping_cap` (the head stalled): one warning."""
        cap = self.ping_cap()
        if len(self._pings) <= cap:
            return
        if not self.pings_dropped:
            warnings.warn(f"{self.name}: {len(self._pings)} MSIS pings and the head has turned only "
                          f"{math.degrees(self._turned):.1f} of the sector's {self.cfg.sector_deg:g} deg: it "
                          "appears to have stalled (pings arrive but the bearing does not sweep), so no "
                          f"keyframe is made; the oldest pings beyond {cap} are dropped (sonar_pings_dropped)",
                          StalledHeadWarning, stacklevel=4)
        while len(self._pings) > cap:
            self._turned -= self._pings.popleft()[2]
            self.pings_dropped += 1

    def _close_sector(self) -> LineScan:
        pings, self._pings, self._turned = self._image_ping_points(list(self._pings)), deque(), 0.0
        t = np.concatenate([np.full(len(q), tp) for tp, q, _ in pings])
        q = np.concatenate([q for _, q, _ in pings]) if pings else np.zeros((0, 2))
        t_ref = pings[-1][0]
        if len(q) < 2:
            return self._count(len(q), LineScan(t_ref))
        poses = self.pose_at(np.append(t, t_ref))  # the pings' poses and the last ping's, at once
        qc = compensate(q, poses[:-1], poses[-1])
        labels = np.concatenate([np.full(len(p), i) for i, (_, p, _) in enumerate(pings)])
        per_ping = [len(p) for _, p, _ in pings if len(p)]
        params = self.msis_params(float(np.median(per_ping)) if per_ping else None)
        return self._count(len(qc), point_lines(t_ref, qc, params, labels))

    def _image_ping_points(self, pings: list) -> list:
        """The sector's image pings (:class:`_RawPing`) as points in V: their beams side by side
        are one polar image (bins x pings, the head's mean step apart), whose returns the image
        chain finds (``sonar.image_chain``); bins closer than ``min_range`` are left out."""
        raw = [k for k, (_, q, _) in enumerate(pings) if isinstance(q, _RawPing)]
        if not raw:
            return pings
        beams = [pings[k][1] for k in raw]
        ranges = beams[0].ranges
        step = float(np.median(self._steps)) if self._steps else np.deg2rad(1.0)
        img = np.column_stack([b.intensities for b in beams])
        # bins inside min_range are left out before the first return is chosen: a ping's first
        # region in the ringing's tail would otherwise hide the wall behind it
        chain = self._chain(img)
        chain = replace(chain, min_range=max(chain.min_range, self.cfg.min_range))
        pts = self._loud_points(img, ranges, np.arange(len(beams)) * max(step, 1e-6), chain)
        keep = pts.range >= self.cfg.min_range
        out = list(pings)
        for i, k in enumerate(raw):
            r = pts.range[keep & (pts.beam == i)]
            b = beams[i]
            q = np.column_stack([r * np.cos(b.bearing), r * np.sin(b.bearing)])
            out[k] = (pings[k][0], transform_points(b.mount, q) if len(q) else np.zeros((0, 2)), pings[k][2])
        return out

    def _loud_points(self, img: np.ndarray, ranges: np.ndarray, bearings: np.ndarray, chain):
        """The image chain's points of a sector, each ping's first return loud as a LaserScan
        ping's must be: its strongest bin at least ``ping_snr`` times the ping's median beyond
        ``min_range``, the median floored at the image's count step (:func:`quantum`). A dark
        8-bit ping reads 0 almost everywhere and the chain's spread floor is the rounding noise,
        so 1- and 2-count blips pass its threshold: a ping into open water gets a noise return,
        and a blip in front of a wall, the ping's first region, hides the wall. A quiet first
        region is cleared and the chain runs again (a few pixels: its row statistics, taken
        over the sector, do not move), at most ``_QUIET_PASSES`` times; a ping still quiet
        gives no return."""
        pts = image_points(img, ranges, bearings, chain)
        if self.cfg.ping_snr <= 0:
            return pts
        power = np.power(10.0, (img - img.max(initial=0.0)) / 10.0) if chain.scale == "db" else img.astype(float)
        far = power[np.searchsorted(ranges, self.cfg.min_range):]
        floor = self.cfg.ping_snr * np.maximum(np.median(far, axis=0) if len(far) else 0.0, quantum(img))
        cleared = img
        for _ in range(_QUIET_PASSES):
            quiet = _quiet_points(pts, power, floor)
            if not quiet.any():
                return pts
            cleared = cleared.copy() if cleared is img else cleared
            cleared[pts.bin[quiet], pts.beam[quiet]] = img.min()
            pts = image_points(cleared, ranges, bearings, chain)
        keep = ~_quiet_points(pts, power, floor)
        index = np.cumsum(keep) - 1  # a kept point's place among the kept
        return replace(pts, bearing=pts.bearing[keep], range=pts.range[keep], intensity=pts.intensity[keep],
                       beam=pts.beam[keep], bin=pts.bin[keep], peak=index[pts.peak[keep[pts.peak]]])

    def msis_params(self, points_per_ping: Optional[float] = None) -> MsisHoughParams:
        """The point Hough's settings for these pings: with ``auto_thresholds`` the covariance
        floors are one range bin (``sigma_rho_min``) and one head step (``sigma_theta_min_deg``),
        the resolution of the data, instead of the marina's echo-band widths, the range is the
        pings' ``range_max`` and ``min_length`` shrinks with it (``min_length R / max_range`` below
        the configured range: the chord of a wall inside the range scales with it); given the
        sector's median returns per ping, the support a line needs is counted in pings too
        (:func:`ping_support`, from the configured length)."""
        p = self.cfg.lines
        if not self.cfg.auto_thresholds:
            return p
        changes: dict = {}
        if np.isfinite(self._range_max):
            changes["max_range"] = self._range_max
            # the piece of a wall inside the range (a chord, 2 sqrt(R^2 - d^2) at distance d) shrinks
            # with the range R: the configured length holds at the configured range, scaled below it
            changes["min_length"] = p.min_length * min(1.0, self._range_max / p.max_range)
        if np.isfinite(self._bin) and self._bin > 0:
            changes["sigma_rho_min"] = self._bin
        if self._steps:
            step = float(np.median(self._steps))
            changes["sigma_theta_min_deg"] = float(np.rad2deg(step))
            if points_per_ping and step > 0:
                changes.update(ping_support(p, changes.get("max_range", p.max_range), step, points_per_ping))
        return replace(p, **changes)

    def points(self, s: SonarPoints) -> LineScan:
        """One point cloud as a keyframe (its x-y plane in the sonar frame)."""
        xyz = np.asarray(s.xyz, float)
        xy = transform_points(self._mount(), xyz[:, :2]) if len(xyz) else np.zeros((0, 2))
        if len(xy) < 2:
            return self._count(len(xy), LineScan(s.t))
        return self._count(len(xy), point_lines(s.t, xy, self.cfg.lines))
