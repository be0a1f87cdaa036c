"""A ROS bag as a :class:`~linegraph.recording.Recording`: events, start pose, and the truth if any.

The bag's samples (:func:`linegraph.sources.bags.read_samples`, by the roles of the vehicle config's
``[topics]``) go through :class:`~linegraph.sources.vehicle.events.VehicleEvents`; the ground-truth
topic, when there is one, becomes the :class:`~linegraph.recording.Truth` (with a heading
only when every sample has one; a GNSS fix has none), scored after a rigid fit over the
first ``align_window`` s. The map frame starts at the vehicle's first pose, heading the
first compass yaw.
"""

from __future__ import annotations

import copy
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Optional

import numpy as np

from linegraph.sources.bags import read_samples
from linegraph.sources.bags.reader import storage_kind
from linegraph.sources.bags.errors import BagError
from linegraph.sources.bags.messages import TruthSample
from linegraph.errors import CoverageWarning, DataError
from linegraph.recording import Evaluation, Recording, Truth
from linegraph.stream import LineScan
from linegraph.sources.vehicle.config import VehicleConfig
from linegraph.sources.vehicle.coverage import StreamCoverage
from linegraph.sources.vehicle.events import VehicleEvents


class NoLinesWarning(UserWarning):
    """Sonar frames with many returns gave no line: the extractor settings may not fit the sonar."""


def truth_from_samples(samples: list[TruthSample], label: str = "ground truth") -> Optional[Truth]:
    """The truth of a run from its samples; None for fewer than two."""
    if len(samples) < 2:
        return None
    known = all(s.psi is not None for s in samples)
    poses = np.array([[s.x, s.y, s.psi if known else 0.0] for s in samples])
    return Truth(np.array([s.t for s in samples]), poses, heading_known=known,
                 label=label if known else f"{label} (position only)")


def frontend_info(ev: VehicleEvents) -> dict[str, Any]:
    """What the sonar frontend did, for the run's metrics (and what to look at when it found nothing)."""
    sonar = ev.sonar
    info: dict[str, Any] = {"samples": dict(ev.samples), "sonar_keyframes": sonar.frames,
                            "sonar_frames_without_lines": sonar.silent_frames,
                            "sonar_before_odometry": ev.early_sonar,
                            "sonar_without_odometry": ev.unnavigated_sonar, "sonar_pings_dropped": sonar.pings_dropped}
    if ev.late:  # only a live node's streams (VehicleEvents late="drop") leave samples out
        info["late_samples_dropped"] = dict(ev.late)
    if sonar.thresholds:
        for key in ("noise", "spacing", "split_threshold", "max_gap"):
            info[f"frame_{key}_median_m"] = float(np.median([getattr(th, key) for th in sonar.thresholds]))
    return info


def warn_silent_frames(ev: VehicleEvents, events: list, where: str) -> None:
    """One warning when no keyframe gave a line at all (no usable return: every range NaN, inf,
    out of its limits, or empty scans), else one when frames with many returns gave no line
    (docs/OWN_DATA.md says what to do)."""
    s = ev.sonar
    scans = [e for e in events if isinstance(e, LineScan)]
    if scans and not any(e.lines for e in scans):
        warnings.warn(f"{where}: none of the {len(scans)} sonar keyframes gave a line, so the run is dead "
                      "reckoning; the sonar's ranges may hold no usable return (NaN, inf, <= 0 or beyond "
                      "range_min / range_max) -- see docs/OWN_DATA.md, 'When the frontend finds no lines'",
                      NoLinesWarning, stacklevel=2)
    elif s.silent_frames:
        warnings.warn(f"{where}: {s.silent_frames} of {s.frames} sonar keyframes had at least "
                      f"{ev.cfg.sonar.warn_returns} returns but no line; see docs/OWN_DATA.md, "
                      "'When the frontend finds no lines'", NoLinesWarning, stacklevel=2)


def warn_coverage(ev: VehicleEvents, truth: list[TruthSample], topics: dict[str, str], where: str) -> StreamCoverage:
    """One :class:`~linegraph.errors.CoverageWarning` per stream that does not cover the run
    (starts late, ends early, falls silent longer than ``navigation.max_gap``), and one when more
    than 1 % of the sonar samples were left out because the odometry had stopped; returns the
    coverage with the truth's."""
    coverage = copy.deepcopy(ev.coverage)
    for sample in truth:
        coverage.observe("ground_truth", float(sample.t))
    for problem in coverage.problems(ev.cfg.navigation.max_gap, topics):
        warnings.warn(f"{where}: {problem}", CoverageWarning, stacklevel=3)
    sonar = max(ev.samples["sonar"], 1)
    if ev.unnavigated_sonar > 0.01 * sonar:
        # the last ping or two after the DVL's last sample are every log's end, not a problem
        warnings.warn(f"{where}: {ev.unnavigated_sonar} of {sonar} sonar messages came after the velocity "
                      f"stream's last sample or inside a gap of it longer than navigation.max_gap = "
                      f"{ev.cfg.navigation.max_gap:g} s, and were left out (no odometry to place them)",
                      CoverageWarning, stacklevel=3)
    return coverage


@contextmanager
def bag_errors(path: Path) -> Iterator[None]:
    """Name the bag in every :class:`~linegraph.errors.DataError` from turning its samples into
    events (a :class:`~linegraph.sources.bags.errors.BagError` names it already)."""
    try:
        yield
    except DataError as err:
        if isinstance(err, BagError):
            raise
        raise BagError(f"{path}: {err}") from None


def vehicle_recording(path: Path, cfg: VehicleConfig, ev: VehicleEvents, events: list,
                      truth: list[TruthSample], storage: Optional[str] = None, **info: Any) -> Recording:
    """The recording of a bag whose samples ``ev`` turned into ``events``: refused without a
    keyframe, with one warning for frames that gave no lines, the frontend's figures and ``info``
    in its metrics. A live stream has no bag: its ``storage`` (e.g. ``"ROS 1 live"``) is given,
    and ``path`` only names the run (``source`` in the metrics instead of ``bag``)."""
    if not any(isinstance(e, LineScan) for e in events):
        raise BagError(f"{path}: no sonar keyframe could be made (no sonar message after the first velocity sample)")
    warn_silent_frames(ev, events, str(path))
    topics = cfg.require_topics()
    coverage = warn_coverage(ev, truth, topics, str(path))
    where = {"bag": str(path), "storage": storage_kind(path)} if storage is None else \
        {"source": str(path), "storage": storage}
    info = {**where, "topics": topics, **frontend_info(ev), "streams": coverage.as_metrics(topics), **info}
    return Recording(path.stem or path.name, events, (0.0, 0.0, ev.initial_yaw), truth_from_samples(truth),
                     Evaluation(cfg.align_window), info=info, geodetic_origin=geodetic_origin(cfg, truth))


def geodetic_origin(cfg: VehicleConfig, truth: list[TruthSample]) -> Optional[tuple[float, float]]:
    """Where the scored frame's (0, 0) is on the earth: the origin of ``NavSatFix`` truth (the
    config's ``origin``, else its first fix); without one, the config's ``origin`` as a datum for
    the frame the run is scored in (a pose truth's frame, or W: the first pose, x east / y north
    by the compass's ENU yaw); None when neither is known."""
    return next((s.origin for s in truth if s.origin is not None), cfg.origin)


def read_bag_samples(path: Path, cfg: VehicleConfig):
    """``(role, sample)`` of the config's topics in bag order (:func:`linegraph.sources.bags.read_samples`)."""
    return read_samples(path, cfg.require_topics(), joint=cfg.pan_joint, origin=cfg.origin,
                        stamp=cfg.stamp, image=cfg.sonar.image)


def bag_recording(path, cfg: VehicleConfig = VehicleConfig()) -> Recording:
    """The bag at ``path`` as a recording, read with the vehicle config ``cfg`` (module docstring).

    Bad input is a one-line :class:`~linegraph.sources.bags.errors.BagError` (unreadable or truncated
    bag, a topic the bag lacks, a type a role does not take, stamps out of order, a value no
    sensor gives).
    """
    path = Path(path)
    cfg.require_topics()  # a config without a sonar or velocity topic fails before the bag is read
    ev = VehicleEvents(cfg)
    events: list = []
    truth: list[TruthSample] = []
    with bag_errors(path):
        for role, sample in read_bag_samples(path, cfg):
            if role == "ground_truth":
                truth.append(sample)
            else:
                events.extend(ev.push(role, sample))
        events.extend(ev.finish())
    return vehicle_recording(path, cfg, ev, events, truth)
