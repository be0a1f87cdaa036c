"""MSIS scans: motion compensation and wall-line extraction, as :class:`LineScan` events.

Motion compensation. A point with head angle ``a`` and range ``r`` from a ping at time
``t_p`` lies in V at ``q = r (cos beta, sin beta)``, ``beta = s*a + a0`` (mounting from
:mod:`linegraph.marina.calibration`). With the dead-reckoned poses ``T(t)`` (SE(2)), the
point in V at the scan's reference time ``t_ref`` (its last ping, so the scan is available
causally) is::

    q_ref = T(t_ref)^-1 T(t_p) q

Only the relative pose over one 13.8 s turn enters, where compass dead reckoning drifts by
centimetres.

Line extraction (one line set per 360-deg turn): a Hough transform on the compensated
Cartesian points (``rho`` signed, ``theta`` in [0, pi)); repeatedly take the strongest cell,
gather the points within ``inlier`` of its line, refine by total least squares, split the
support at gaps along the line, keep segments with enough points and length, remove their
points and their votes. Covariance of a TLS line from ``N`` points with residual variance
``s^2`` (inflated by ``cov_inflation`` since neighbouring cells of one echo are not
independent), centroid ``c``, tangent ``t`` and along-line spread ``S = sum (p_i - c).t)^2``::

    var(theta) = k s^2 / S,   var_perp = k s^2 / N,   drho/dtheta = c . t
    R = [[var_perp + (c.t)^2 var(theta), (c.t) var(theta)], [(c.t) var(theta), var(theta)]]

plus floors ``sigma_rho_min``, ``sigma_theta_min`` (the walls are rough, the echoes wide).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.geometry import Segment
from linegraph.stream import LineObservation, LineScan


@dataclass(frozen=True)
class ScanConfig:
    """Mounting and extraction parameters (reasons in docs/MARINA.md)."""

    sense: float = -1.0
    zero_deg: float = 244.0
    max_range: float = 50.0
    rho_cell: float = 0.3
    theta_cell_deg: float = 1.0
    min_votes: int = 40
    inlier: float = 1.0
    #: half-width (m) of the band of points each line removes (None: ``inlier``). A wall's
    #: MSIS echo is thicker than the fitting band (40-deg vertical beam, 3-deg horizontal beam
    #: at oblique incidence); what is left behind that band comes back as a parallel twin line
    #: about 1.2 m behind the first (docs/MARINA.md, "Echo twins")
    consume: float | None = 4.0
    max_gap: float = 3.0
    min_points: int = 40
    #: chosen by map entropy (``python -m linegraph.marina.select``; docs/MARINA.md)
    min_length: float = 6.0
    max_lines: int = 8
    cov_inflation: float = 10.0
    #: scan-to-scan NIS (``python -m linegraph.marina.consistency``): mean 1.92 inside the 99 %
    #: gate, chi2(2) truncated there has 1.90 (docs/MARINA.md item 4)
    sigma_rho_min: float = 0.40
    sigma_theta_min_deg: float = 1.8
    #: line sets per 360-deg turn: 1 (a whole 13.8-s turn) or 2 (half turns, ~6.9 s each, as
    #: the thesis's ~6 s line sets); the sectors do not overlap, so no echo is used twice
    sectors_per_turn: int = 1
    #: keep a line only if the previous line set has a compatible line (NIS gate below): a
    #: causal "seen twice" clutter filter in the frontend (the backends cannot hold a landmark
    #: back until confirmed); 0 disables
    confirm_gate: float = 0.0


def compensate(q: np.ndarray, poses_p: np.ndarray, pose_ref: np.ndarray) -> np.ndarray:
    """``q_ref = T_ref^-1 T_p q`` for points ``q`` (P, 2) in V at their ping poses (P, 3)."""
    c, s = np.cos(poses_p[:, 2]), np.sin(poses_p[:, 2])
    wx = poses_p[:, 0] + c * q[:, 0] - s * q[:, 1]
    wy = poses_p[:, 1] + s * q[:, 0] + c * q[:, 1]
    dx, dy = wx - pose_ref[0], wy - pose_ref[1]
    cr, sr = np.cos(pose_ref[2]), np.sin(pose_ref[2])
    return np.column_stack([cr * dx + sr * dy, -sr * dx + cr * dy])


def head_to_vehicle(head_angle: np.ndarray, r: np.ndarray, cfg: ScanConfig) -> np.ndarray:
    """Points in V at their own ping time: ``r (cos beta, sin beta)``, ``beta = s a + a0``."""
    b = cfg.sense * head_angle + np.deg2rad(cfg.zero_deg)
    return np.column_stack([r * np.cos(b), r * np.sin(b)])


def tls_line(p: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Total least squares line ``(rho, theta)`` (rho may be negative) and the centroid."""
    c = p.mean(0)
    d = p - c
    sxx, syy, sxy = (d[:, 0] ** 2).sum(), (d[:, 1] ** 2).sum(), (d[:, 0] * d[:, 1]).sum()
    theta = 0.5 * np.arctan2(-2 * sxy, syy - sxx)
    return float(c[0] * np.cos(theta) + c[1] * np.sin(theta)), float(theta), c


def line_covariance(p: np.ndarray, rho: float, theta: float, c: np.ndarray, cfg: ScanConfig) -> np.ndarray:
    """TLS covariance over ``(rho, theta)`` (module docstring), with floors."""
    n = np.array([np.cos(theta), np.sin(theta)])
    t = np.array([-np.sin(theta), np.cos(theta)])
    res = p @ n - rho
    s2 = cfg.cov_inflation * max(float(np.mean(res ** 2)), 1e-4)
    along = (p - c) @ t
    vth = max(s2 / max(float((along ** 2).sum()), 1e-9), np.deg2rad(cfg.sigma_theta_min_deg) ** 2)
    vperp = max(s2 / len(p), cfg.sigma_rho_min ** 2)
    ct = float(c @ t)
    return np.array([[vperp + ct * ct * vth, ct * vth], [ct * vth, vth]])


def extract_lines(points: np.ndarray, cfg: ScanConfig = ScanConfig()) -> list[LineObservation]:
    """Wall lines from one compensated scan (P, 2) in V (see module docstring)."""
    r = np.hypot(points[:, 0], points[:, 1])
    pts = points[r <= cfg.max_range]
    if len(pts) < cfg.min_points:
        return []
    thetas = np.deg2rad(np.arange(0.0, 180.0, cfg.theta_cell_deg))
    ct, st = np.cos(thetas), np.sin(thetas)
    n_rho = int(np.ceil(2 * cfg.max_range / cfg.rho_cell)) + 1
    # vote index of every (point, theta): rows are points
    ridx = np.floor((pts[:, :1] * ct + pts[:, 1:] * st + cfg.max_range) / cfg.rho_cell).astype(np.int64)
    cols = np.arange(len(thetas)) * n_rho
    flat = ridx + cols
    acc = np.bincount(flat.ravel(), minlength=len(thetas) * n_rho).astype(np.int64)
    alive = np.ones(len(pts), bool)
    out: list[LineObservation] = []
    for _ in range(cfg.max_lines * 3):
        if len(out) >= cfg.max_lines:
            break
        best = int(np.argmax(acc))
        if acc[best] < cfg.min_votes:
            break
        ti, ri = divmod(best, n_rho)
        th, rho = thetas[ti], (ri + 0.5) * cfg.rho_cell - cfg.max_range
        d = pts @ np.array([np.cos(th), np.sin(th)]) - rho
        inl = alive & (np.abs(d) < cfg.inlier)
        if inl.sum() < cfg.min_points:
            acc[best] = 0  # nothing left to support this cell
            continue
        rho_f, th_f, _ = tls_line(pts[inl])
        nf = np.array([np.cos(th_f), np.sin(th_f)])
        dist = np.abs(pts @ nf - rho_f)
        inl = alive & (dist < cfg.inlier)
        # the whole support is consumed (also pieces too short to keep), so a cell never repeats;
        # with the rest of the wall's echo band, so it does not come back as a twin
        gone = alive & (dist < (cfg.inlier if cfg.consume is None else max(cfg.consume, cfg.inlier)))
        acc -= np.bincount(flat[gone].ravel(), minlength=acc.size)
        alive &= ~gone
        idx = np.flatnonzero(inl)
        tf = np.array([-np.sin(th_f), np.cos(th_f)])
        s = pts[idx] @ tf
        order = np.argsort(s)
        idx, s = idx[order], s[order]
        for run in np.split(np.arange(len(idx)), np.flatnonzero(np.diff(s) > cfg.max_gap) + 1):
            if len(run) < cfg.min_points or s[run[-1]] - s[run[0]] < cfg.min_length:
                continue
            p = pts[idx[run]]
            rho_s, th_s, c = tls_line(p)
            ts = np.array([-np.sin(th_s), np.cos(th_s)])
            along = (p - c) @ ts
            ns = np.array([np.cos(th_s), np.sin(th_s)])
            foot = c - ((c @ ns) - rho_s) * ns
            seg = Segment.from_endpoints(foot + along.min() * ts, foot + along.max() * ts)
            R = line_covariance(p, rho_s, th_s, c, cfg)
            if np.cos(seg.theta - th_s) < 0:  # canonical (-rho, theta + pi): cross term flips sign
                R = R * np.array([[1.0, -1.0], [-1.0, 1.0]])
            out.append(LineObservation.from_segment(seg, R))
    return out


def scan_events(scans, point_t: np.ndarray, track_t: np.ndarray, track: np.ndarray,
                cfg: ScanConfig = ScanConfig(), scan_indices=None) -> tuple[list[LineScan], dict]:
    """One :class:`LineScan` per 360-deg scan whose pings all lie inside the navigation log.

    ``point_t`` (P,) ping time of every point; ``track`` dead-reckoned poses at ``track_t``.
    Returns the events and the compensated points per scan (for plots, keyed by scan index).
    """
    from linegraph.marina.navigation import interpolate_track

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
            poses = interpolate_track(tp, track_t, track)
            ref = interpolate_track(np.array([t_ref]), track_t, track)[0]
            qc = compensate(q, poses, ref)
            clouds[(i, k) if cfg.sectors_per_turn > 1 else i] = qc
            events.append(LineScan(t_ref, tuple(extract_lines(qc, cfg))))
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
    from linegraph.marina.navigation import interpolate_track

    if gate <= 0 or len(events) < 2:
        return events
    out = [events[0]]
    poses = interpolate_track(np.array([e.t for e in events]), track_t, track)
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
