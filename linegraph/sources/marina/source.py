"""The St. Pere Pescador log as a :class:`~linegraph.recording.Recording`.

Stream: Control (10 Hz, MTi clock) + one calibrated compass Heading at every keyframe time
from :mod:`~linegraph.sources.marina.navigation`, one LineScan per 360-deg turn (its last ping) from
:mod:`~linegraph.sources.marina.scans`, starting at the first usable scan's first ping. Truth: DGPS in
local east/north metres (position only: no heading), scored after a rigid fit over the whole
trajectory (what ``evo_ape --align`` computes), with the fit over the first ``align_window`` s
beside it as the drift view (``xy_error_window_fit_*``). The run's metrics carry the navigation calibration, the
DGPS-free map entropy of the estimate
(:func:`linegraph.sources.marina.consistency.trajectory_map_entropy`, nats; 0.5-m and 0.25-m cells)
and the map's quality (:func:`linegraph.estimation.mapping.quality.map_quality`: landmarks, near-duplicate
pairs, the share of the segments supported by echoes within 1 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Optional

import numpy as np

from linegraph.sources.datasets import latlon_to_local, load_bundled, load_original, point_times, valid_fixes
from linegraph.errors import DataError
from linegraph.sources.marina.config import MarinaConfig
from linegraph.estimation.mapping.quality import map_quality
from linegraph.sources.marina.consistency import place_clouds, trajectory_map_entropy
from linegraph.sources.marina.coverage import check_coverage, check_truth_coverage, clip_log
from linegraph.sources.marina.navigation import dead_reckon, navigation_events, navigation_series
from linegraph.sources.marina.scans import scan_events
from linegraph.recording import Evaluation, Recording, Truth


@dataclass
class MarinaStream:
    """The events of a marina run and what the map-consistency checks need beside them."""

    events: list
    t0: float
    psi0: float
    nav: Any
    track_t: np.ndarray
    track: np.ndarray
    clouds: dict
    n_scans: int
    #: time of every scan of the stream (the same key as ``clouds``; its keyframe's time)
    cloud_times: dict = field(default_factory=dict)


def load_data(path: Optional[str | Path] = None, verify_checksums: bool = True):
    """The bundled copy (default), another bundle folder, or the original distribution: a
    folder holding ``st_pere_pescador/`` and ``st_pere_pescador_keyframe_pcd/`` as shipped.
    A bundle is checked against its ``SHA256SUMS`` (``verify_checksums``, the config's
    ``marina.verify_checksums``: False warns instead of refusing an edited copy)."""
    if path is None:
        return load_bundled(verify_checksums=verify_checksums)
    root = Path(path)
    nav, pcd = root / "st_pere_pescador", root / "st_pere_pescador_keyframe_pcd"
    if nav.is_dir() and pcd.is_dir():
        return load_original(nav, pcd)
    return load_bundled(root, verify_checksums=verify_checksums)


def _scans_inside_dgps(scans: list, data, t0: float) -> tuple[list, float]:
    """The scans inside the DGPS span (the run is evaluated against it; a DGPS that misses some
    scans is reported before, :func:`~linegraph.sources.marina.coverage.check_truth_coverage`)."""
    t1 = min(scans[-1].t, float(data.dgps.time[-1]))
    return [s for s in scans if t0 <= s.t <= t1], t1


def build_stream(data, cfg: MarinaConfig = MarinaConfig(), scan_indices=None,
                 t_end: float = np.inf) -> MarinaStream:
    """Navigation + scan events, time-ordered, starting at the first usable scan's first ping.

    The navigation logs must cover the scans (:func:`~linegraph.sources.marina.coverage.check_coverage`);
    with ``cfg.allow_partial_navigation`` a short log makes the run keep the part every log
    covers instead (the DVL and MTi logs are clipped to it, with a warning). A DGPS (truth)
    that misses some scans keeps the run to the scans it covers, with one warning naming its span.
    """
    tp = point_times(data.scans, data.pings)
    common = check_coverage(data, tp, cfg.allow_partial_navigation, scan_indices, t_end)
    if common is not None:
        data = replace(data, dvl=clip_log(data.dvl, *common), mti=clip_log(data.mti, *common))
    nav = navigation_series(data.dvl, data.mti, cfg.nav)
    track = dead_reckon(nav, heading=cfg.nav.compensation_heading)
    scans, clouds = scan_events(data.scans, tp, nav.t, track, cfg.scan, scan_indices)
    times = {key: s.t for key, s in zip(clouds, scans, strict=True)}  # one cloud per event, in order
    scans = [s for s in scans if s.t <= t_end]
    if not scans:
        raise DataError("no scan lies inside the navigation log")
    check_truth_coverage(data.dgps, [s.t for s in scans])
    t0 = max(float(nav.t[0]), float(data.dgps.time[0]))
    scans, t1 = _scans_inside_dgps(scans, data, t0)
    nav_ev = navigation_events(nav, cfg.nav, t0, t1, heading_times=[s.t for s in scans])
    # stable sort: at equal times navigation first, so a keyframe sees its own odometry
    events = sorted(nav_ev + scans, key=lambda e: e.t)
    psi0 = float(np.interp(t0, nav.t, np.unwrap(nav.psi)))
    cloud_times = {key: t for key, t in times.items() if t0 <= t <= t1 and t <= t_end}
    return MarinaStream(events, t0, psi0, nav, nav.t, track, clouds, len(scans), cloud_times)


def dgps_truth(dgps) -> Truth:
    """DGPS as local ``(east, north)`` metres about the first fix; position only (psi column 0).

    Only valid fixes count (:func:`~linegraph.sources.datasets.marina_nav.valid_fixes`: finite, and a
    fix status other than 0 = no fix; the marina log's are all valid)."""
    ok = valid_fixes(dgps.lat_deg, dgps.lon_deg, dgps.status)
    if ok.sum() < 2:
        raise DataError("DGPS: fewer than two valid fixes")
    e, n = latlon_to_local(np.asarray(dgps.lat_deg)[ok], np.asarray(dgps.lon_deg)[ok])
    return Truth(np.asarray(dgps.time)[ok], np.column_stack([e, n, np.zeros(ok.sum())]),
                 heading_known=False, label="DGPS")


def dgps_origin(dgps) -> tuple[float, float]:
    """``(lat, lon)`` deg of the first valid DGPS fix: the origin of :func:`dgps_truth`'s east / north."""
    ok = np.flatnonzero(valid_fixes(dgps.lat_deg, dgps.lon_deg, dgps.status))
    return float(np.asarray(dgps.lat_deg)[ok[0]]), float(np.asarray(dgps.lon_deg)[ok[0]])


def navigation_info(nav) -> dict[str, Any]:
    """The navigation calibration a run used (all found without DGPS), for its metrics."""
    return {"mti_offset_deg": float(np.rad2deg(nav.mti_offset)), "gyro_bias_rad_s": nav.gyro_bias,
            "compass_lag_s": nav.compass_lag,
            "compass_deviation_deg": [float(np.rad2deg(c)) for c in nav.deviation],
            "compass_residual_deg": float(np.rad2deg(nav.compass_residual)),
            "dvl_bottom_track": nav.n_bottom, "dvl_water_track": nav.n_water, "dvl_dropped": nav.n_dropped}


def marina_recording(data, cfg: MarinaConfig = MarinaConfig(), stream: Optional[MarinaStream] = None) -> Recording:
    """The marina run as the pipeline takes it (module docstring); ``stream`` reuses a built one."""
    stream = build_stream(data, cfg) if stream is None else stream

    def map_metrics(estimate) -> dict:
        return {"map_entropy": trajectory_map_entropy(stream, estimate, cell=0.5),
                "map_entropy_025m": trajectory_map_entropy(stream, estimate, cell=0.25),
                **map_quality(estimate.landmark_segments(), place_clouds(stream, estimate), estimate.landmark_fronts())}

    # the figure of record is evo's: a fit over the whole log (docs/MARINA.md, "Results")
    evaluation = Evaluation(cfg.align_window, cfg.split_at, whole_fit=True)
    return Recording("marina", stream.events, (0.0, 0.0, stream.psi0), dgps_truth(data.dgps),
                     evaluation, info=navigation_info(stream.nav), extra_metrics=map_metrics,
                     echoes=lambda estimate: place_clouds(stream, estimate), axis_labels=("east [m]", "north [m]"),
                     geodetic_origin=dgps_origin(data.dgps))
