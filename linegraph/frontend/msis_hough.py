"""Hough extraction on the points of a full 360-deg MSIS turn (docs/METHOD.md §4.4, §7).

A mechanically scanned sonar's turn is a cloud of echoes all around the vehicle, some metres
thick where a wall is (docs/MARINA.md, "Echo twins"), not a fan of beams with one first
return each; so this extractor votes with the Cartesian points themselves. Input: the points
of :func:`linegraph.frontend.extract_lines` (``method="msis_hough"``), normally with their
exact Cartesian coordinates passed as ``xy`` (motion-compensated points have no exact polar
form: converting them to bearings/ranges and back re-rounds every coordinate).

Accumulator: ``theta`` in ``[0, pi)`` (cells of ``theta_cell_deg``), signed
``rho = x cos theta + y sin theta`` in ``[-max_range, max_range]`` (cells of ``rho_cell``);
one vote per point and cell. Then, repeatedly: take the strongest cell (stop below
``min_votes``); gather the live points within ``inlier`` of its line, refine by total least
squares (:func:`signed_tls_line`) and gather again around the refined line; remove the points
within ``max(consume, inlier)`` and their votes (the whole echo band, so the rest of a thick
wall echo does not come back as a parallel twin line); split the support at gaps along the
line (:func:`linegraph.frontend.hough.split_at_gaps`); keep runs with ``min_points`` points
spanning ``min_length``, each refitted by TLS, with the covariance of
:func:`floored_tls_covariance`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.errors import ConfigError
from linegraph.frontend.fitting import ExtractedLine, Points
from linegraph.frontend.hough import split_at_gaps
from linegraph.geometry import Segment
from linegraph.limits import MAX_ACCUMULATOR_CELLS, MAX_RANGE, Range, check_fields, non_negative, positive


@dataclass(frozen=True)
class MsisHoughParams:
    """Parameters of :func:`msis_hough`; defaults are the marina log's (Tritech Miniking,
    50 m, 1.8-deg steps; reasons and how each was chosen: docs/MARINA.md, parameter table)."""

    #: the sonar's range; far lines are as consistent as near ones (docs/MARINA.md item 4)
    max_range: float = 50.0
    #: ~3 range bins
    rho_cell: float = 0.3
    #: below the 1.8-deg step of the head
    theta_cell_deg: float = 1.0
    #: a real wall over 6 m gives hundreds of cells; clutter blobs fewer
    min_votes: int = 40
    #: the fitting band: the dense part of a wall's echo (the whole band is up to ~4 m thick)
    inlier: float = 1.0
    #: half-width (m) of the band of points each line removes (None: ``inlier``). A wall's
    #: MSIS echo is thicker than the fitting band (40-deg vertical beam, 3-deg horizontal beam
    #: at oblique incidence); what is left behind that band comes back as a parallel twin line
    #: about 1.2 m behind the first (docs/MARINA.md, "Echo twins")
    consume: float | None = 4.0
    #: split collinear walls with gaps (marina berths)
    max_gap: float = 3.0
    #: points (not beams) a kept segment needs, like ``min_votes``
    min_points: int = 40
    #: chosen by map entropy (``python -m linegraph.apps.studies.marina_select``; docs/MARINA.md)
    min_length: float = 6.0
    #: the marina shows a handful of walls per turn
    max_lines: int = 8
    #: neighbouring echo cells are correlated, so ``N`` points carry less than ``N``
    #: independent residuals; the floors dominate anyway
    cov_inflation: float = 10.0
    #: floors that make the scan-to-scan NIS (``python -m linegraph.apps.studies.marina_consistency``)
    #: inside the 99 % gate match chi2(2) truncated there (docs/MARINA.md item 4)
    sigma_rho_min: float = 0.40
    sigma_theta_min_deg: float = 1.8
    #: distinct pings a kept segment needs (counted when the caller gives each echo's ping,
    #: else distinct bearings); 0: any. One ping's echo of a wall is a radial streak metres
    #: long, which the Hough can take for a wall where few pings reach it. Sensor-specific, so
    #: 0 here; the marina sets its streak test per backend family (MarinaJobConfig.walls)
    min_pings: int = 0
    #: degrees of bearing a kept segment's echoes must span, measured at their pings (the
    #: caller's ``ping_bearings``, else the points' own bearings); 0: any. A streak is one
    #: ping's echo along its beam, so its echoes share one bearing, while a wall's lie on a
    #: line across bearings; the test generalises ``min_pings`` by geometry (pings far apart
    #: count by the angle between them). Sensor-specific, so 0 here: the marina sets it in
    #: multiples of its 3-deg horizontal beam (linegraph.sources.marina.scans.ScanConfig)
    min_bearing_span_deg: float = 0.0

    def __post_init__(self) -> None:
        metres = positive(MAX_RANGE, "m", "within the sonar's range: linegraph.limits.MAX_RANGE")
        count = Range(0, 10 ** 9, "")
        check_fields(self, "msis_hough", {
            "max_range": metres, "rho_cell": metres, "inlier": metres, "max_gap": metres,
            "consume": non_negative(MAX_RANGE, "m", "within the sonar's range: linegraph.limits.MAX_RANGE"),
            "min_length": non_negative(MAX_RANGE, "m", "within the sonar's range: linegraph.limits.MAX_RANGE"),
            "theta_cell_deg": Range(0.0, 180.0, "deg", "the accumulator spans 180 deg", lo_open=True),
            "min_votes": count, "max_lines": count, "min_pings": count,
            "min_points": Range(2, 10 ** 9, "", "a line needs two points"),
            "cov_inflation": positive(1e6, "", "a factor on the fit's covariance"),
            "sigma_rho_min": non_negative(MAX_RANGE, "m", "a floor within the sonar's range"),
            "sigma_theta_min_deg": non_negative(180.0, "deg", "beyond half a turn an angle says nothing"),
            "min_bearing_span_deg": Range(0.0, 360.0, "deg", "a span of bearings within one turn", hi_open=True),
        })
        cells = len(_thetas(self)) * _n_rho(self)
        if cells > MAX_ACCUMULATOR_CELLS:
            raise ConfigError(f"MsisHoughParams: the accumulator (max_range {self.max_range:g} m at rho_cell "
                              f"{self.rho_cell:g} m, theta_cell_deg {self.theta_cell_deg:g}) would have {cells} cells, "
                              f"over {MAX_ACCUMULATOR_CELLS}; use coarser cells (linegraph.limits.MAX_ACCUMULATOR_CELLS)")


def _thetas(params: MsisHoughParams) -> np.ndarray:
    """Cell angles ``[0, 180)`` deg in steps of ``theta_cell_deg``, in radians."""
    return np.deg2rad(np.arange(0.0, 180.0, params.theta_cell_deg))


def _n_rho(params: MsisHoughParams) -> int:
    """Signed-rho cells over ``[-max_range, max_range]`` (set by the sensor's range, not the data)."""
    return int(np.ceil(2 * params.max_range / params.rho_cell)) + 1


def signed_tls_line(p: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Unweighted total least squares line through ``p`` (P, 2) and its centroid ``c``.

    With the centred scatter ``Sxx, Syy, Sxy``: ``theta = 0.5 atan2(-2 Sxy, Syy - Sxx)``,
    ``rho = c . (cos theta, sin theta)``; ``theta`` stays in ``(-pi/2, pi/2]`` and ``rho`` may
    be negative (not canonical: the caller canonicalises the finished segment).
    """
    c = p.mean(0)
    d = p - c
    sxx, syy, sxy = (d[:, 0] ** 2).sum(), (d[:, 1] ** 2).sum(), (d[:, 0] * d[:, 1]).sum()
    theta = 0.5 * np.arctan2(-2 * sxy, syy - sxx)
    return float(c[0] * np.cos(theta) + c[1] * np.sin(theta)), float(theta), c


def floored_tls_covariance(p: np.ndarray, rho: float, theta: float, c: np.ndarray,
                           params: MsisHoughParams) -> np.ndarray:
    """Covariance over ``(rho, theta)`` of the TLS line of ``N`` points ``p``, inflated and floored.

    Residual variance ``s^2 = k max(mean(r_i^2), 1e-4)`` (``k = cov_inflation``), tangent ``t``,
    along-line spread ``S = sum ((p_i - c) . t)^2``::

        var(theta) = max(s^2 / S, sigma_theta_min^2),   var_perp = max(s^2 / N, sigma_rho_min^2)
        R = [[var_perp + (c.t)^2 var(theta), (c.t) var(theta)], [(c.t) var(theta), var(theta)]]

    (``drho/dtheta = c . t``). Not :func:`linegraph.frontend.fitting.fit_covariance`: that one
    has no inflation, floors the residual instead of each variance and corrects by
    ``N / (N - 2)``; the marina's floors were set by NIS on this form.
    """
    n = np.array([np.cos(theta), np.sin(theta)])
    t = np.array([-np.sin(theta), np.cos(theta)])
    res = p @ n - rho
    s2 = params.cov_inflation * max(float(np.mean(res ** 2)), 1e-4)
    along = (p - c) @ t
    vth = max(s2 / max(float((along ** 2).sum()), 1e-9), np.deg2rad(params.sigma_theta_min_deg) ** 2)
    vperp = max(s2 / len(p), params.sigma_rho_min ** 2)
    ct = float(c @ t)
    return np.array([[vperp + ct * ct * vth, ct * vth], [ct * vth, vth]])


def bearing_span(bearings: np.ndarray) -> float:
    """The smallest arc (rad) that holds every bearing: ``2 pi - max gap`` between consecutive
    bearings taken on the circle (0 for one bearing, so a wrap at +-pi costs nothing)."""
    a = np.sort(np.mod(np.asarray(bearings, dtype=float), 2 * np.pi))
    if a.size < 2:
        return 0.0
    gaps = np.diff(np.append(a, a[0] + 2 * np.pi))
    return float(2 * np.pi - gaps.max())


def _votes(pts: np.ndarray, params: MsisHoughParams):
    """``(flat, acc, thetas, n_rho)``: each point's cell index per theta (rows are points) and
    the vote count of every cell ``theta_index * n_rho + rho_index``."""
    thetas = _thetas(params)
    ct, st = np.cos(thetas), np.sin(thetas)
    n_rho = _n_rho(params)
    ridx = np.floor((pts[:, :1] * ct + pts[:, 1:] * st + params.max_range) / params.rho_cell).astype(np.int64)
    # a point kept at exactly max_range may sit a rounding beyond it in xy (extract_lines admits
    # 1e-9 relative): keep its votes in the edge cells rather than in another angle's row
    np.clip(ridx, 0, n_rho - 1, out=ridx)
    flat = ridx + np.arange(len(thetas)) * n_rho
    acc = np.bincount(flat.ravel(), minlength=len(thetas) * n_rho).astype(np.int64)
    return flat, acc, thetas, n_rho


def _segment_line(p: np.ndarray, beams: np.ndarray, params: MsisHoughParams) -> ExtractedLine:
    """TLS refit of one kept run ``p`` (along-line order) into a canonical segment spanning its
    points' projections, with the covariance in the canonical ``(rho, theta)``."""
    rho_s, th_s, c = signed_tls_line(p)
    ts = np.array([-np.sin(th_s), np.cos(th_s)])
    along = (p - c) @ ts
    ns = np.array([np.cos(th_s), np.sin(th_s)])
    foot = c - ((c @ ns) - rho_s) * ns
    seg = Segment.from_endpoints(foot + along.min() * ts, foot + along.max() * ts)
    R = floored_tls_covariance(p, rho_s, th_s, c, params)
    if np.cos(seg.theta - th_s) < 0:  # canonical (-rho, theta + pi): cross term flips sign
        R = R * np.array([[1.0, -1.0], [-1.0, 1.0]])
    residual = float(np.sqrt(np.mean((p @ ns - rho_s) ** 2)))
    return ExtractedLine(seg, R, len(p), int(np.unique(beams).size), residual)


def msis_hough(points: Points, params: MsisHoughParams = MsisHoughParams(),
               pings: np.ndarray | None = None, ping_bearings: np.ndarray | None = None) -> list[ExtractedLine]:
    """Wall lines of one MSIS turn (module docstring), in the order found (strongest first).

    ``points``: built and validated by ``extract_lines``; unweighted (every echo counts the
    same). Points beyond ``max_range`` are dropped first. ``pings`` (P,): each point's ping
    label, in ``points``' order; a segment's ``n_beams`` then counts its pings, and one of
    fewer than ``min_pings`` is not kept. ``ping_bearings`` (P,, rad): the bearing each echo
    was measured at (its ping's head angle), in ``points``' order; without it the points' own
    bearings. A segment whose echoes span less than ``min_bearing_span_deg`` of it
    (:func:`bearing_span`) is a streak and is not kept.
    """
    keep = points.range <= params.max_range
    pts = np.column_stack([points.x, points.y])[keep]
    beam = (points.beam if pings is None else np.asarray(pings))[keep]
    measured = (points.bearing if ping_bearings is None else np.asarray(ping_bearings, dtype=float))[keep]
    min_span = float(np.deg2rad(params.min_bearing_span_deg))
    if len(pts) < params.min_points:
        return []
    flat, acc, thetas, n_rho = _votes(pts, params)
    band = params.inlier if params.consume is None else max(params.consume, params.inlier)
    alive = np.ones(len(pts), bool)
    out: list[ExtractedLine] = []
    for _ in range(params.max_lines * 3):
        if len(out) >= params.max_lines:
            break
        best = int(np.argmax(acc))
        if acc[best] < params.min_votes:
            break
        ti, ri = divmod(best, n_rho)
        th, rho = thetas[ti], (ri + 0.5) * params.rho_cell - params.max_range
        d = pts @ np.array([np.cos(th), np.sin(th)]) - rho
        inl = alive & (np.abs(d) < params.inlier)
        if inl.sum() < params.min_points:
            acc[best] = 0  # nothing left to support this cell
            continue
        rho_f, th_f, _ = signed_tls_line(pts[inl])
        dist = np.abs(pts @ np.array([np.cos(th_f), np.sin(th_f)]) - rho_f)
        inl = alive & (dist < params.inlier)
        # the whole support is consumed (also pieces too short to keep), so a cell never
        # repeats; with the rest of the wall's echo band, so it does not come back as a twin
        gone = alive & (dist < band)
        acc -= np.bincount(flat[gone].ravel(), minlength=acc.size)
        alive &= ~gone
        idx = np.flatnonzero(inl)
        s = np.empty(len(pts))  # position along the refined line, by point index
        s[idx] = pts[idx] @ np.array([-np.sin(th_f), np.cos(th_f)])
        for run in split_at_gaps(s[idx], idx, params.max_gap):
            # a run shorter than a micrometre (coincident points) has no direction: no wall
            if len(run) < params.min_points or s[run[-1]] - s[run[0]] < max(params.min_length, 1e-6):
                continue
            line = _segment_line(pts[run], beam[run], params)
            if line.n_beams >= params.min_pings and (min_span == 0 or bearing_span(measured[run]) >= min_span):
                out.append(line)
    return out
