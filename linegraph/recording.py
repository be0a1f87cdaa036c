"""What every event source hands the pipeline: the events, where the vehicle started, and
(when known) the truth to evaluate against.

A simulation (:func:`linegraph.sources.sim.scenario.simulation_recording`), the marina log
(:func:`linegraph.sources.marina.source.marina_recording`) and a ROS bag all produce a
:class:`Recording`; one loop (:func:`linegraph.apps.pipeline.run`) and one job
(:func:`linegraph.apps.pipeline.run_job`) serve them all.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence

import numpy as np

from linegraph.errors import DataError
from linegraph.limits import LIMITS, MAX_DURATION, Range, check_fields, non_negative, positive
from linegraph.stream import Estimate, Event


@dataclass(frozen=True)
class Truth:
    """Ground truth ``(times (T,), poses (T, 3))`` in the truth's own frame.

    ``heading_known`` is False when the truth measures position only (DGPS): its ``psi``
    column is then 0 and must not be written or compared as an orientation.
    """

    times: np.ndarray
    poses: np.ndarray
    heading_known: bool = True
    #: what the truth is, for figure legends ("ground truth", "DGPS")
    label: str = "ground truth"

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        p = np.asarray(self.poses, dtype=float)
        if t.ndim != 1 or p.shape != (len(t), 3) or len(t) < 2:
            raise DataError(f"truth needs T >= 2 times and (T, 3) poses, got {t.shape} and {p.shape}")


@dataclass(frozen=True)
class Evaluation:
    """How a run is scored against its truth: the XY error after a rigid 2D fit over the
    first ``align_window`` s of the scored estimates (None: no fit, both start in the same frame);
    only estimates inside the truth's span, and not inside a gap of it, are scored;
    with ``split_at`` the errors of the estimates before ``split_at`` s after the first one
    and from then on are reported apart as well (the marina's first half, which a parameter
    choice may look at, and its second half, which none did). With ``whole_fit`` the fit of
    record is over the whole scored trajectory, and the ``align_window`` fit is the drift view
    beside it (:mod:`linegraph.evaluation.evaluate`)."""

    align_window: Optional[float] = None
    split_at: Optional[float] = None
    #: the figure of record after a rigid fit over the whole scored trajectory, what
    #: ``evo_ape --align`` computes (the marina); False: after the ``align_window`` fit (bags)
    #: or none (a simulation shares the truth's frame)
    whole_fit: bool = False
    #: an estimate between two truth samples further apart than this is not scored: the truth
    #: would be interpolated across a dropout (a GNSS fix lost under a pier), s
    max_truth_gap: float = 10.0
    #: below this fraction of keyframes scored, the run warns that its figures cover part of it
    min_coverage: float = 0.9

    def __post_init__(self) -> None:
        check_fields(self, "evaluation", {
            "align_window": positive(MAX_DURATION, "s", "a window of the run's time; None: no fit"),
            "split_at": non_negative(MAX_DURATION, "s", "a time after the first estimate; None: no split"),
            "max_truth_gap": positive(MAX_DURATION, "s", "a gap of the truth's samples"),
            "min_coverage": Range(0.0, 1.0, "", "a fraction of the keyframes"),
        })


@dataclass
class Recording:
    """A time-ordered event stream with what is needed to start, evaluate and draw a run.

    ``events`` must be re-iterable (a list), since the job runs the dead-reckoning baseline on
    the same events. ``info`` goes into the run's metrics as it is; ``extra_metrics`` (optional)
    computes source-specific figures from the final estimate (the marina's map entropy).
    """

    name: str
    events: Sequence[Event]
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    truth: Optional[Truth] = None
    evaluation: Evaluation = field(default_factory=Evaluation)
    #: true walls ``(N, 2, 2)`` in the truth's frame (simulations), for figures
    walls: Optional[np.ndarray] = None
    info: dict[str, Any] = field(default_factory=dict)
    extra_metrics: Optional[Callable[[Estimate], dict]] = None
    #: the sonar returns placed in W with an estimate, ``(N, 2)`` (optional; the trajectory
    #: figure draws them under the mapped walls, so a reader sees whether walls sit on echoes)
    echoes: Optional[Callable[[Estimate], np.ndarray]] = None
    #: how positions are named in figures: ("x [m]", "y [m]") or ("east [m]", "north [m]")
    axis_labels: tuple[str, str] = ("x [m]", "y [m]")
    #: (latitude, longitude) deg, WGS84, of the origin of the frame the run is scored in (the
    #: truth's; W without truth), whose x is east and y north in the local plane of
    #: :mod:`linegraph.sources.datasets.geo`; None: no geodetic origin, so no GIS output
    geodetic_origin: Optional[tuple[float, float]] = None

    def __post_init__(self) -> None:
        if not isinstance(self.events, (list, tuple)):
            self.events = list(self.events)  # a generator would be empty for the baseline's second pass
        if self.geodetic_origin is not None:
            check_geodetic_origin(self.geodetic_origin)


def check_geodetic_origin(origin) -> tuple[float, float]:
    """``(lat, lon)`` deg as floats, each finite and in WGS84's range; else a one-line DataError."""
    try:
        lat, lon = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise DataError(f"geodetic origin must be (latitude, longitude) deg, got {origin!r}") from None
    for name, value, (lo, hi) in (("latitude", lat, LIMITS.latitude_deg), ("longitude", lon, LIMITS.longitude_deg)):
        if not lo <= value <= hi:  # NaN fails too
            raise DataError(f"geodetic origin {name} {value!r} deg outside [{lo:g}, {hi:g}] (WGS84)")
    return lat, lon
