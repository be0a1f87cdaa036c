"""MSIS scans: motion compensation and wall-line extraction, as :class:`LineScan` events.

Motion compensation. A point with head angle ``a`` and range ``r`` from a ping at time
``t_p`` lies in V at ``q = r (cos beta, sin beta)``, ``beta = s*a + a0`` (mounting from
:mod:`linegraph.sources.marina.calibration`). With the dead-reckoned poses ``T(t)`` (SE(2)), the
point in V at the scan's reference time ``t_ref`` (its last ping, so the scan is available
causally) is::

    q_ref = T(t_ref)^-1 T(t_p) q

Only the relative pose over one 13.8 s turn enters, where compass dead reckoning drifts by
centimetres.

Line extraction (one line set per 360-deg turn, or per sector of it) goes through the
frontend: :func:`linegraph.frontend.extract_lines` with ``method="msis_hough"`` (Hough on
the compensated points, echo-band removal, gap splitting, floored TLS covariance;
:mod:`linegraph.frontend.msis_hough`, parameters :class:`~linegraph.frontend.msis_hough.MsisHoughParams`
in ``ScanConfig.lines``). The compensated points go in with their exact Cartesian
coordinates (``xy``) beside the bearings/ranges the contract takes: a polar round trip
would re-round them and change the line sets.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from linegraph.frontend import extract_lines
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.geometry import compensate, interpolate_poses
from linegraph.limits import MAX_MOUNT_ANGLE_DEG, Range, check_choice, check_fields, non_negative, symmetric
from linegraph.stream import LineObservation, LineScan


@dataclass(frozen=True)
class ScanConfig:
    """Mounting, line-set timing and extraction parameters (reasons in docs/MARINA.md)."""

    #: +1/-1, the rotation sense of the head's angle in the vehicle frame
    sense: float = -1.0
    #: deg, the vehicle-frame bearing of head angle 0
    zero_deg: float = 244.0
    #: line sets per 360-deg turn: 1 (a whole 13.8-s turn) or 2 (half turns, ~6.9 s each, as
    #: the thesis's ~6 s line sets); the sectors do not overlap, so no echo is used twice
    sectors_per_turn: int = 1
    #: keep a line only if the previous line set has a compatible line (NIS gate below): a
    #: causal "seen twice" clutter filter in the frontend (the backends cannot hold a landmark
    #: back until confirmed); 0 disables
    confirm_gate: float = 0.0
    #: the wall-line extractor (frontend ``msis_hough``); defaults and their reasons are there
    lines: MsisHoughParams = field(default_factory=MsisHoughParams)

    def __post_init__(self) -> None:
        check_choice("scan", "sense", self.sense, (1.0, -1.0))
        check_fields(self, "scan", {
            "zero_deg": symmetric(MAX_MOUNT_ANGLE_DEG, "deg", "one turn either way"),
            "sectors_per_turn": Range(1, 200, "", "a sector needs one of the turn's 200 pings"),
            "confirm_gate": non_negative(reason="a NIS gate; 0 disables"),
        })


def head_to_vehicle(head_angle: np.ndarray, r: np.ndarray, cfg: ScanConfig) -> np.ndarray:
    """Points in V at their own ping time: ``r (cos beta, sin beta)``, ``beta = s a + a0``."""
    b = cfg.sense * head_angle + np.deg2rad(cfg.zero_deg)
    return np.column_stack([r * np.cos(b), r * np.sin(b)])


def scan_lines(points: np.ndarray, params: MsisHoughParams = MsisHoughParams(),
               pings: np.ndarray | None = None, ping_bearings: np.ndarray | None = None) -> tuple[LineObservation, ...]:
    """Wall lines of one compensated scan ``points`` (P, 2) in V, as observations for a
    :class:`LineScan` (the frontend's ``msis_hough``; module docstring). ``pings`` (P,): the
    ping number of each point (for ``params.min_pings``); ``ping_bearings`` (P,): the V
    bearing each echo was measured at, before compensation (for ``params.min_bearing_span_deg``)."""
    bearings = np.arctan2(points[:, 1], points[:, 0])
    ranges = np.hypot(points[:, 0], points[:, 1])
    lines = extract_lines(bearings, ranges, method="msis_hough", xy=points, pings=pings,
                          ping_bearings=ping_bearings, **asdict(params))
    return tuple(LineObservation.from_segment(ln.segment, ln.cov) for ln in lines)


def scan_events(scans, point_t: np.ndarray, track_t: np.ndarray, track: np.ndarray,
                cfg: ScanConfig = ScanConfig(), scan_indices=None) -> tuple[list[LineScan], dict]:
    """One :class:`LineScan` per 360-deg scan whose pings all lie inside the navigation log.

    ``point_t`` (P,) ping time of every point; ``track`` dead-reckoned poses at ``track_t``.
    Returns the events and the compensated points per scan (for plots, keyed by scan index).
    """
    events, clouds = [], {}
    idx = range(len(scans)) if scan_indices is None else scan_indices
    theta, rng = scans.theta, scans.range
    for i in idx:
        sl = scans.scan(i)
        tp_all = point_t[sl]
        if tp_all.size == 0 or tp_all.min() < track_t[0] or tp_all.max() > track_t[-1]:
            continue
        # ping number j = 1..200 within the turn from the beam index (j = 200 - k, k = 0 -> 200;
        # SOURCE.txt), so the sectors split the turn's pings evenly, not its echoes
        j = np.where(scans.beam[sl] == 0, 200, 200 - scans.beam[sl].astype(np.int64))
        sector = (j - 1) * cfg.sectors_per_turn // 200
        for k in range(cfg.sectors_per_turn):
            sel = sector == k
            tp = tp_all[sel]
            if tp.size == 0:
                continue
            t_ref = float(tp.max())
            q = head_to_vehicle(theta[sl][sel], rng[sl][sel], cfg)
            poses = interpolate_poses(tp, track_t, track, ends="hold", angle="circular")
            ref = interpolate_poses(np.array([t_ref]), track_t, track, ends="hold", angle="circular")[0]
            qc = compensate(q, poses, ref)
            clouds[(i, k) if cfg.sectors_per_turn > 1 else i] = qc
            measured = cfg.sense * theta[sl][sel] + np.deg2rad(cfg.zero_deg)
            events.append(LineScan(t_ref, scan_lines(qc, cfg.lines, j[sel], measured)))
    events = confirm_lines(events, track_t, track, cfg.confirm_gate)
    return events, clouds


def confirm_lines(events: list, track_t: np.ndarray, track: np.ndarray, gate: float) -> list:
    """Keep only lines that a compatible line of the previous line set confirms.

    Line ``z_b`` of set ``b`` is confirmed when some ``z_a`` of the previous set ``a``, moved
    into b's frame through the dead-reckoned relative pose ``T_a^-1 T_b``, gives
    ``v^T (H R_a H^T + R_b)^-1 v < gate`` (``v`` the four-configuration line residual) and
    their extents overlap to within 1 m. The first set is kept whole. Causal: only the past.
    """
    from linegraph.geometry import between, interval_gap, project_interval, transform_points
    from linegraph.line_model import linearise

    if gate <= 0 or len(events) < 2:
        return events
    out = [events[0]]
    poses = interpolate_poses(np.array([e.t for e in events]), track_t, track, ends="hold", angle="circular")
    for n in range(1, len(events)):
        a, b = events[n - 1], events[n]
        rel = between(poses[n - 1], poses[n])
        keep = []
        for lb in b.lines:
            for la in a.lines:
                v, _, Hm = linearise(rel, la.z, lb.z)
                S = Hm @ la.R @ Hm.T + lb.R
                if float(v @ np.linalg.solve(S, v)) >= gate:
                    continue
                ea = project_interval(la.z, la.endpoints())
                eb = project_interval(la.z, transform_points(rel, lb.endpoints()))
                if interval_gap(ea, eb) <= 1.0:
                    keep.append(lb)
                    break
        out.append(LineScan(b.t, tuple(keep)))
    return out
