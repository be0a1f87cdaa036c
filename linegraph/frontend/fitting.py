"""Shared pieces of the line extractors: result type, weighted total least squares, point
assignment, collinear merging and the line covariance.

Everything is in the sonar head frame (x forward, y left, metres; angles radians).

Weighted total least squares (docs/METHOD.md §4.4 step 5), closed form: with weights ``w_i``,
centroid ``(xbar, ybar)`` and scatter ``Sxx = sum w (x - xbar)^2``, ``Syy``, ``Sxy``::

    theta = 0.5 atan2(-2 Sxy, Syy - Sxx),   rho = xbar cos theta + ybar sin theta

(the normal is the scatter's minor eigenvector), then canonicalised to ``rho >= 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.errors import ConfigError
from linegraph.geometry import Segment, wrap_angle
from linegraph.limits import MAX_RANGE, SIGMA_ANGLE_MAX, SIGMA_MIN, SIGMA_RHO_MAX


@dataclass(frozen=True)
class ExtractedLine:
    """One extracted line segment with its uncertainty.

    ``segment``: canonical :class:`~linegraph.geometry.Segment` ``(rho, theta, l, d)`` in the
    head frame. ``cov``: 2x2 covariance over ``(rho, theta)`` (m^2, m rad, rad^2).
    ``n_points``: points used in the final fit; ``n_beams``: distinct bearings among them
    (what the ``min_points`` rule counts); ``residual``: weighted RMS orthogonal residual (m).
    """

    segment: Segment
    cov: np.ndarray
    n_points: int
    n_beams: int
    residual: float

    @property
    def rho(self) -> float:
        return self.segment.rho

    @property
    def theta(self) -> float:
        return self.segment.theta

    def as_array(self) -> np.ndarray:
        return np.array([self.segment.rho, self.segment.theta])


@dataclass(frozen=True)
class Fit:
    """A weighted TLS fit: canonical line, centroid position along ``t``, extent, stats."""

    rho: float
    theta: float
    s_min: float
    s_max: float
    s_mean: float
    sigma2: float
    n_eff: float
    var_s: float


def tls_fit(x: np.ndarray, y: np.ndarray, w: np.ndarray | None = None) -> Fit | None:
    """Weighted TLS line through points ``(x, y)``; ``None`` when degenerate (< 2 points,
    zero total weight, or all points coincident)."""
    n = len(x)
    if n < 2:
        return None
    if w is None:
        w = np.ones(n)
    W = float(w.sum())
    if not W > 0:
        return None
    xb = float(w @ x) / W
    yb = float(w @ y) / W
    dx, dy = x - xb, y - yb
    sxx = float(w @ (dx * dx))
    syy = float(w @ (dy * dy))
    sxy = float(w @ (dx * dy))
    if sxx + syy <= 1e-18:
        return None
    theta = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
    c, s = np.cos(theta), np.sin(theta)
    rho = xb * c + yb * s
    if rho < 0:  # canonical form; flipping the normal also flips t
        rho, theta, c, s = -rho, theta + np.pi, -c, -s
    t_proj = -x * s + y * c
    resid = dx * c + dy * s
    n_eff = W * W / float(w @ w)
    s_mean = float(w @ t_proj) / W
    var_s = float(w @ (t_proj - s_mean) ** 2) / W
    sigma2 = float(w @ resid ** 2) / W * (n_eff / max(n_eff - 2.0, 1.0))
    return Fit(float(rho), float(wrap_angle(theta)), float(t_proj.min()), float(t_proj.max()), s_mean,
               sigma2, n_eff, var_s)


def fit_covariance(fit: Fit, sigma_floor: float = 0.002) -> np.ndarray:
    """First-order covariance of a TLS fit over ``(rho, theta)``.

    With residual variance ``sigma^2`` (floored at ``sigma_floor^2``: range quantisation),
    effective point count ``N`` and spread ``var_s`` along the line::

        var_theta = sigma^2 / (N var_s),  var_rho = sigma^2 / N + s_bar^2 var_theta,
        cov = s_bar var_theta          (rho = rho_centroid + s_bar dtheta)

    It assumes independent points, which adjacent bins of one beam are not, so it is
    optimistic for categories b/c; the constant covariance is the default for that reason.
    """
    s2 = max(fit.sigma2, sigma_floor ** 2)
    var_t = s2 / (fit.n_eff * max(fit.var_s, 1e-12))
    return np.array([[s2 / fit.n_eff + fit.s_mean ** 2 * var_t, fit.s_mean * var_t],
                     [fit.s_mean * var_t, var_t]])


@dataclass(frozen=True)
class LineParams:
    """Parameters shared by every extractor (thesis benchmark values as defaults).

    ``min_points`` counts beams (distinct bearings), so it means the same for one point per
    beam (category a) and for whole peak regions (b, c). ``covariance`` is ``"constant"``
    (``sigma_rho`` m, ``sigma_theta`` rad, docs/METHOD.md §4.5, the default) or ``"fit"``
    (:func:`fit_covariance`). ``max_incidence`` (rad): segments seen at a steeper angle
    between the ray to their midpoint and their normal are rejected -- a sonar gets no return
    there, so such "lines" are radial streaks of noise. ``max_range`` (m): the sensor's range;
    ``extract_lines`` refuses returns beyond it and the Hough accumulator covers
    ``rho in [0, max_range)`` whatever the data (default: the longest-range multibeam modelled,
    the P900 at 900 kHz, 100 m; the MB2250 needs 10). Out-of-range values raise
    :class:`~linegraph.errors.ConfigError` naming the field.
    """

    min_points: int = 10
    min_length: float = 0.10
    max_gap: float = 0.10
    assign_distance: float = 0.08
    merge_angle: float = float(np.deg2rad(3.0))
    merge_distance: float = 0.05
    merge_gap: float = 0.30
    covariance: str = "constant"
    sigma_rho: float = 0.03
    sigma_theta: float = float(np.deg2rad(1.0))
    max_incidence: float = float(np.deg2rad(80.0))
    max_range: float = 100.0

    def __post_init__(self) -> None:
        if self.covariance not in ("constant", "fit"):
            raise ConfigError(f"LineParams: covariance must be 'constant' or 'fit', got {str(self.covariance)!r}")
        check_param("LineParams", "min_points", self.min_points, 2, 1e9, integer=True)
        for name in ("min_length", "merge_distance", "merge_gap"):
            check_param("LineParams", name, getattr(self, name), 0.0, MAX_RANGE)
        for name in ("max_gap", "assign_distance", "max_range"):
            check_param("LineParams", name, getattr(self, name), 0.0, MAX_RANGE, open_lo=True)
        for name in ("merge_angle", "max_incidence"):
            check_param("LineParams", name, getattr(self, name), 0.0, np.pi)
        # the constant covariance must be one the events accept (linegraph.stream)
        check_param("LineParams", "sigma_rho", self.sigma_rho, SIGMA_MIN, SIGMA_RHO_MAX)
        check_param("LineParams", "sigma_theta", self.sigma_theta, SIGMA_MIN, SIGMA_ANGLE_MAX)


def check_param(owner: str, name: str, value, lo: float, hi: float, *, open_lo: bool = False,
                integer: bool = False) -> None:
    """A finite parameter in ``[lo, hi]`` (``(lo, hi]`` when ``open_lo``), an integer when
    ``integer``; else a one-line :class:`ConfigError` naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}: {name} must be a number, got {type(value).__name__}") from None
    if not ((lo < v if open_lo else lo <= v) and v <= hi and np.isfinite(v)) or (integer and v != int(v)):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{owner}: {name} = {v:.6g} must be {kind} in {'(' if open_lo else '['}{lo:g}, {hi:g}]")


@dataclass
class Points:
    """Flat polar points sorted by bearing, with Cartesian coordinates and beam grouping.

    ``beam`` is the index (0..n_beams-1) of each point's distinct bearing; ``starts`` the first
    point of every beam. Built once per call by :func:`make_points`.
    """

    bearing: np.ndarray
    range: np.ndarray
    weight: np.ndarray | None
    x: np.ndarray
    y: np.ndarray
    beam: np.ndarray
    starts: np.ndarray

    @property
    def n_beams(self) -> int:
        return len(self.starts)


def make_points(bearings: np.ndarray, ranges: np.ndarray, weights: np.ndarray | None,
                xy: np.ndarray | None = None) -> Points:
    """Sort by bearing (stable: a beam's points keep their order) and group by beam.

    ``xy`` ``(N, 2)``: the points' exact Cartesian coordinates when the caller has them
    (checked by ``extract_lines``); otherwise ``x = r cos b``, ``y = r sin b``."""
    if len(bearings) > 1 and np.any(bearings[1:] < bearings[:-1]):
        order = np.argsort(bearings, kind="stable")
        bearings, ranges = bearings[order], ranges[order]
        weights = None if weights is None else weights[order]
        xy = None if xy is None else xy[order]
    new = np.concatenate([[True], bearings[1:] != bearings[:-1]]) if len(bearings) else np.zeros(0, bool)
    starts = np.flatnonzero(new)
    beam = np.cumsum(new) - 1
    if xy is None:
        x, y = ranges * np.cos(bearings), ranges * np.sin(bearings)
    else:
        x, y = np.array(xy[:, 0]), np.array(xy[:, 1])
    return Points(bearings, ranges, weights, x, y, beam, starts)


def representatives(p: Points) -> tuple[np.ndarray, np.ndarray]:
    """One point per beam, in bearing order: the max-weight point when weighted, else the
    mean range of the beam's points. Returns Cartesian ``(x, y)`` of the representatives."""
    if p.weight is None:
        counts = np.diff(np.append(p.starts, len(p.range)))
        r = np.add.reduceat(p.range, p.starts) / counts
    else:
        gmax = np.maximum.reduceat(p.weight, p.starts)
        hit = np.flatnonzero(p.weight == gmax[p.beam])
        first = hit[np.concatenate([[True], p.beam[hit][1:] != p.beam[hit][:-1]])]
        r = p.range[first]
    b = p.bearing[p.starts]
    return r * np.cos(b), r * np.sin(b)


# ---- vectorised weighted TLS over many groups at once -------------------------------------
# Anything fitted is summarised by its raw weighted moments [W, Sx, Sy, Sxx, Sxy, Syy, W2]:
# the TLS line, residual variance and spread follow in closed form, and the moments of a
# union are the sums of the parts' moments (merging needs no refit over points).

def point_moments(x: np.ndarray, y: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """``(P, 7)`` moments of single points."""
    ww = np.ones(len(x)) if w is None else w
    wx, wy = ww * x, ww * y
    return np.column_stack((ww, wx, wy, wx * x, wx * y, wy * y, ww * ww))


def lines_from_moments(M: np.ndarray):
    """Canonical ``rho, theta`` plus ``sigma2, n_eff, var_s, s_mean`` for each moment row.

    Centred scatter per unit weight ``cxx, cxy, cyy``; ``theta = 0.5 atan2(-2 cxy, cyy - cxx)``;
    its eigenvalues give the residual (``lambda_min``) and along-line (``lambda_max``) variances.
    """
    M = np.atleast_2d(M)
    W = np.maximum(M[:, 0], 1e-300)
    xb, yb = M[:, 1] / W, M[:, 2] / W
    cxx = M[:, 3] / W - xb * xb
    cxy = M[:, 4] / W - xb * yb
    cyy = M[:, 5] / W - yb * yb
    theta = 0.5 * np.arctan2(-2.0 * cxy, cyy - cxx)
    c, s = np.cos(theta), np.sin(theta)
    rho = xb * c + yb * s
    flip = rho < 0
    rho = np.where(flip, -rho, rho)
    theta = wrap_angle(np.where(flip, theta + np.pi, theta))
    half_tr = 0.5 * (cxx + cyy)
    disc = np.sqrt(np.maximum(0.25 * (cxx - cyy) ** 2 + cxy ** 2, 0.0))
    lam_min = np.maximum(half_tr - disc, 0.0)
    lam_max = half_tr + disc
    n_eff = M[:, 0] ** 2 / np.maximum(M[:, 6], 1e-300)
    sigma2 = lam_min * n_eff / np.maximum(n_eff - 2.0, 1.0)
    s_mean = -xb * np.sin(theta) + yb * np.cos(theta)
    return rho, theta, sigma2, n_eff, lam_max, s_mean


@dataclass
class Atoms:
    """Units that are assigned to lines as a whole, with their moments.

    Split and merge and incremental use whole beams (a beam's first-peak region goes to one
    line: its points lie within a few centimetres along one ray, and summing them per beam
    first makes the rest of the work per beam instead of per point); Hough uses single
    points. ``x, y``: weighted centroid (head frame, m); ``beam``: beam index,
    non-decreasing; ``n``: points in the atom.
    """

    M: np.ndarray
    x: np.ndarray
    y: np.ndarray
    beam: np.ndarray
    bearing: np.ndarray
    n: np.ndarray

    def __len__(self) -> int:
        return len(self.x)


def beam_atoms(p: Points) -> Atoms:
    M = np.add.reduceat(point_moments(p.x, p.y, p.weight), p.starts, axis=0)
    W = np.maximum(M[:, 0], 1e-300)
    return Atoms(M, M[:, 1] / W, M[:, 2] / W, np.arange(p.n_beams), p.bearing[p.starts],
                 np.diff(np.append(p.starts, len(p.x))))


def point_atoms(p: Points) -> Atoms:
    return Atoms(point_moments(p.x, p.y, p.weight), p.x, p.y, p.beam, p.bearing, np.ones(len(p.x), dtype=int))


def finish_lines(atoms: Atoms, labels: np.ndarray, n_groups: int, params: LineParams) -> list[ExtractedLine]:
    """Steps 5-8 of split and merge, shared by all extractors.

    ``labels`` gives each atom's group (-1 = none). Fit every group by weighted TLS, drop
    atoms whose centroid is farther than ``assign_distance / 2`` from the fit and fit again
    (robust to the few outliers assignment lets through), compute extents, merge collinear
    neighbours in bearing order, drop short or sparse segments, attach covariances. One
    label sort, then ``reduceat`` for every per-group sum, min and max.
    """
    ok = np.flatnonzero(labels >= 0)
    if n_groups == 0 or len(ok) < 2:
        return []
    lab = labels[ok]
    if np.any(lab[1:] < lab[:-1]):
        order = np.argsort(lab, kind="stable")
        ok, lab = ok[order], lab[order]
    x, y, Ma = atoms.x[ok], atoms.y[ok], atoms.M[ok]
    change = np.concatenate([[True], lab[1:] != lab[:-1]])
    starts = np.flatnonzero(change)
    gi = np.cumsum(change) - 1                       # group of each atom, 0..G-1
    M = np.add.reduceat(Ma, starts, axis=0)
    rho, theta, *_ = lines_from_moments(M)
    resid = np.abs(x * np.cos(theta)[gi] + y * np.sin(theta)[gi] - rho[gi])
    keep = resid < 0.5 * params.assign_distance
    if not keep.all():  # zeroed rows contribute nothing to the sums
        M = np.add.reduceat(Ma * keep[:, None], starts, axis=0)
        rho, theta, *_ = lines_from_moments(M)
    s_along = -x * np.sin(theta)[gi] + y * np.cos(theta)[gi]
    s_min = np.minimum.reduceat(np.where(keep, s_along, np.inf), starts)
    s_max = np.maximum.reduceat(np.where(keep, s_along, -np.inf), starts)
    counts = np.add.reduceat(atoms.n[ok] * keep, starts)
    kg, kb = gi[keep], atoms.beam[ok][keep]
    first = np.concatenate([[True], (kg[1:] != kg[:-1]) | (kb[1:] != kb[:-1])]) if len(kg) else np.zeros(0, bool)
    n_beams = np.bincount(kg[first], minlength=len(starts))
    mean_b = np.add.reduceat(np.where(keep, atoms.bearing[ok], 0.0), starts) / np.maximum(n_beams, 1)

    groups = [g for g in np.argsort(mean_b) if n_beams[g] >= 2 and M[g, 0] > 0]
    segs = [dict(M=M[g], rho=rho[g], theta=theta[g], s0=s_min[g], s1=s_max[g], n=int(counts[g]),
                 nb=int(n_beams[g])) for g in groups]
    i = 0
    while i < len(segs) - 1:
        merged = _try_merge(segs[i], segs[i + 1], params)
        if merged is not None:
            segs[i] = merged
            del segs[i + 1]
            i = max(i - 1, 0)
        else:
            i += 1

    segs = [sg for sg in segs if sg["nb"] >= params.min_points and sg["s1"] - sg["s0"] >= params.min_length
            and _incidence(sg) <= params.max_incidence]
    if not segs:
        return []
    fr = lines_from_moments(np.stack([sg["M"] for sg in segs]))
    out = []
    const = np.diag([params.sigma_rho ** 2, params.sigma_theta ** 2])
    for i, sg in enumerate(segs):
        r, t, s2, ne, vs, sm = (float(v[i]) for v in fr)
        seg = Segment(r, t, float(sg["s1"] - sg["s0"]), float(0.5 * (sg["s0"] + sg["s1"])))
        if params.covariance == "constant":
            cov = const.copy()
        else:
            cov = fit_covariance(Fit(r, t, sg["s0"], sg["s1"], sm, s2, ne, vs))
        out.append(ExtractedLine(seg, cov, sg["n"], sg["nb"], float(np.sqrt(s2))))
    return out


def _incidence(sg: dict) -> float:
    """Angle between the ray to the segment's midpoint and the segment's normal (rad)."""
    mid = _endpoints(sg["rho"], sg["theta"], sg["s0"], sg["s1"]).mean(axis=0)
    return float(abs(wrap_angle(np.arctan2(mid[1], mid[0]) - sg["theta"])))


def _endpoints(rho, theta, s0, s1) -> np.ndarray:
    n = np.array([np.cos(theta), np.sin(theta)])
    t = np.array([-n[1], n[0]])
    return np.stack([rho * n + s0 * t, rho * n + s1 * t])


def _try_merge(a: dict, b: dict, params: LineParams) -> dict | None:
    """Merge two neighbouring groups when collinear: normals agree (mod pi) within
    ``merge_angle``, each one's endpoints lie within ``merge_distance`` of the other's line and
    the gap between them along the line is below ``merge_gap``."""
    if abs(wrap_angle(2.0 * (a["theta"] - b["theta"]))) / 2.0 > params.merge_angle:
        return None
    ea = _endpoints(a["rho"], a["theta"], a["s0"], a["s1"])
    eb = _endpoints(b["rho"], b["theta"], b["s0"], b["s1"])
    na = np.array([np.cos(a["theta"]), np.sin(a["theta"])])
    nb = np.array([np.cos(b["theta"]), np.sin(b["theta"])])
    if max(np.abs(eb @ na - a["rho"]).max(), np.abs(ea @ nb - b["rho"]).max()) > params.merge_distance:
        return None
    ta = np.array([-na[1], na[0]])
    sb = eb @ ta
    if max(a["s0"], sb.min()) - min(a["s1"], sb.max()) > params.merge_gap:
        return None
    M = a["M"] + b["M"]
    r, t, *_ = (float(v[0]) for v in lines_from_moments(M))
    tt = np.array([-np.sin(t), np.cos(t)])
    s = np.concatenate([ea @ tt, eb @ tt])
    return dict(M=M, rho=r, theta=t, s0=float(s.min()), s1=float(s.max()), n=a["n"] + b["n"], nb=a["nb"] + b["nb"])


def run_lines(xr: np.ndarray, yr: np.ndarray, runs: list[tuple[int, int]]):
    """TLS line ``(rho, theta)`` of each inclusive run ``[lo, hi]`` of representatives."""
    Mp = point_moments(xr, yr, None)
    csum = np.vstack([np.zeros(7), np.cumsum(Mp, axis=0)])
    lo = np.array([r[0] for r in runs])
    hi = np.array([r[1] for r in runs])
    rho, theta, *_ = lines_from_moments(csum[hi + 1] - csum[lo])
    return rho, theta


def assign_by_runs(atoms: Atoms, runs: list[tuple[int, int]], rho: np.ndarray, theta: np.ndarray,
                   max_distance: float) -> np.ndarray:
    """Step 4 for beam atoms: each beam goes to the nearer (perpendicular distance of its
    centroid) of the candidate lines of the run(s) containing it -- two at a split point
    shared by adjacent runs -- if closer than ``max_distance``. Beams in no run stay
    unassigned (-1). Returns labels."""
    n_b = len(atoms)
    c_lo = np.full(n_b, -1)
    c_hi = np.full(n_b, -1)
    for k, (lo, hi) in enumerate(runs):
        c_hi[lo:hi + 1] = k
        part = c_lo[lo:hi + 1]
        part[part < 0] = k
    labels = np.full(n_b, -1)
    idx = np.flatnonzero(c_hi >= 0)
    if len(idx) == 0:
        return labels
    k0, k1 = c_lo[idx], c_hi[idx]
    ct, st = np.cos(theta), np.sin(theta)
    px, py = atoms.x[idx], atoms.y[idx]
    d0 = np.abs(px * ct[k0] + py * st[k0] - rho[k0])
    d1 = np.abs(px * ct[k1] + py * st[k1] - rho[k1])
    best = np.where(d1 < d0, k1, k0)
    ok = np.minimum(d0, d1) < max_distance
    labels[idx[ok]] = best[ok]
    return labels


def lines_from_runs(points: Points, xr: np.ndarray, yr: np.ndarray, runs: list[tuple[int, int]],
                    params: LineParams) -> list[ExtractedLine]:
    """Steps 4-8 shared by the run-based extractors: a line per run of per-beam
    representatives, every beam assigned to its nearest run line, then the weighted TLS
    refinement, merge and covariance of :func:`finish_lines`."""
    if not runs:
        return []
    rho, theta = run_lines(xr, yr, runs)
    atoms = beam_atoms(points)
    labels = assign_by_runs(atoms, runs, rho, theta, params.assign_distance)
    return finish_lines(atoms, labels, len(runs), params)
