"""Shared pieces of the line extractors: result type, weighted total least squares, point
assignment, collinear merging and the line covariance.

Everything is in the sonar head frame (x forward, y left, metres; angles radians).

Weighted total least squares (docs/METHOD.md §4.4 step 5), closed form: with weights ``w_i``,
centroid ``(xbar, ybar)`` and scatter ``Sxx = sum w (x - xbar)^2``, ``Syy``, ``Sxy``::

    theta = 0.5 atan2(-2 Sxy, Syy - Sxx),   rho = xbar cos theta + ybar sin theta

(the normal is the scatter's minor eigenvector), then canonicalised to ``rho >= 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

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
    if not ((lo < v if open_lo else lo <= v) and v <= hi and math.isfinite(v)) or (integer and v != int(v)):
        kind = "an integer" if integer else "a number"
        raise ConfigError(f"{owner}: {name} = {v:.6g} must be {kind} in {'(' if open_lo else '['}{lo:g}, {hi:g}]")


@dataclass
class Points:
    """Flat polar points sorted by bearing, grouped by beam (distinct bearing).

    ``starts``: the first point of every beam; ``xy``: the caller's exact Cartesian
    coordinates, or ``None`` for ``r (cos b, sin b)``. Everything else is derived on first use
    (split and merge and incremental work per beam and never need per-point ``x, y``). Built
    once per call by :func:`make_points`.
    """

    bearing: np.ndarray
    range: np.ndarray
    weight: np.ndarray | None
    starts: np.ndarray
    xy: np.ndarray | None = None

    @property
    def n_beams(self) -> int:
        return len(self.starts)

    @cached_property
    def counts(self) -> np.ndarray:
        """Points per beam."""
        return group_sizes(self.starts, len(self.range))

    @cached_property
    def beam(self) -> np.ndarray:
        """Beam index (0..n_beams-1) of every point."""
        return np.repeat(np.arange(self.n_beams), self.counts)

    @cached_property
    def beam_cos_sin(self) -> tuple[np.ndarray, np.ndarray]:
        """``cos b, sin b`` of every beam's bearing (one evaluation per beam, not per point)."""
        b = self.bearing[self.starts]
        return np.cos(b), np.sin(b)

    @cached_property
    def x(self) -> np.ndarray:
        return np.array(self.xy[:, 0]) if self.xy is not None else self.range * np.repeat(self.beam_cos_sin[0], self.counts)

    @cached_property
    def y(self) -> np.ndarray:
        return np.array(self.xy[:, 1]) if self.xy is not None else self.range * np.repeat(self.beam_cos_sin[1], self.counts)


def group_sizes(starts: np.ndarray, n: int) -> np.ndarray:
    """Lengths of the consecutive groups of ``n`` items that begin at ``starts``."""
    return np.concatenate((starts[1:], [n])) - starts


def make_points(bearings: np.ndarray, ranges: np.ndarray, weights: np.ndarray | None,
                xy: np.ndarray | None = None) -> Points:
    """Sort by bearing (stable: a beam's points keep their order) and group by beam.

    ``xy`` ``(N, 2)``: the points' exact Cartesian coordinates when the caller has them
    (checked by ``extract_lines``); otherwise ``x = r cos b``, ``y = r sin b``."""
    step = bearings[1:] - bearings[:-1]   # (the C subtraction; np.diff adds a Python layer)
    if (step < 0).any():
        order = np.argsort(bearings, kind="stable")
        bearings, ranges = bearings[order], ranges[order]
        weights = None if weights is None else weights[order]
        xy = None if xy is None else xy[order]
        step = bearings[1:] - bearings[:-1]
    starts = step.nonzero()[0] + 1 if len(bearings) else np.zeros(0, dtype=np.intp)
    starts = np.concatenate(([0], starts)) if len(bearings) else starts
    return Points(bearings, ranges, weights, starts, xy)


# ---- vectorised weighted TLS over many groups at once -------------------------------------
# Anything fitted is summarised by its raw weighted moments [W, Sx, Sy, Sxx, Sxy, Syy, W2]:
# the TLS line, residual variance and spread follow in closed form, and the moments of a
# union are the sums of the parts' moments (merging needs no refit over points).

def point_moments(x: np.ndarray, y: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """``(P, 7)`` moments of single points."""
    ww = np.ones(len(x)) if w is None else w
    wx, wy = ww * x, ww * y
    return np.column_stack((ww, wx, wy, wx * x, wx * y, wy * y, ww * ww))


def moment_lines(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Canonical ``rho, theta`` (``rho >= 0``, ``theta in (-pi, pi]``) of each moment row.

    Centred scatter per unit weight ``cxx, cxy, cyy`` about the centroid ``(xbar, ybar)``::

        theta = 0.5 atan2(-2 cxy, cyy - cxx),   rho = xbar cos theta + ybar sin theta

    (the minor eigenvector of the scatter), flipped by pi where ``rho < 0``."""
    W = np.maximum(M[:, 0], 1e-300)
    xb, yb = M[:, 1] / W, M[:, 2] / W
    theta = 0.5 * np.arctan2(-2.0 * (M[:, 4] / W - xb * yb), (M[:, 5] / W - yb * yb) - (M[:, 3] / W - xb * xb))
    rho = xb * np.cos(theta) + yb * np.sin(theta)
    flip = rho < 0
    if flip.any():  # theta in [-pi/2, pi/2]: theta + pi wrapped into (-pi, pi]
        theta = np.where(flip, np.where(theta > 0, theta - np.pi, theta + np.pi), theta)
    return np.abs(rho), theta


def moment_stats(M: np.ndarray, theta: np.ndarray):
    """``sigma2, n_eff, var_s, s_mean`` of each moment row fitted by the line of normal ``theta``.

    With the scatter's eigenvalues ``lambda_min <= lambda_max`` (residual and along-line
    variance per unit weight) and ``n_eff = W^2 / W2``::

        sigma2 = lambda_min n_eff / max(n_eff - 2, 1),   var_s = lambda_max,
        s_mean = -xbar sin theta + ybar cos theta
    """
    W = np.maximum(M[:, 0], 1e-300)
    xb, yb = M[:, 1] / W, M[:, 2] / W
    cxx, cxy, cyy = M[:, 3] / W - xb * xb, M[:, 4] / W - xb * yb, M[:, 5] / W - yb * yb
    disc = np.sqrt(np.maximum(0.25 * (cxx - cyy) ** 2 + cxy ** 2, 0.0))
    half_tr = 0.5 * (cxx + cyy)
    n_eff = M[:, 0] ** 2 / np.maximum(M[:, 6], 1e-300)
    sigma2 = np.maximum(half_tr - disc, 0.0) * n_eff / np.maximum(n_eff - 2.0, 1.0)
    return sigma2, n_eff, half_tr + disc, -xb * np.sin(theta) + yb * np.cos(theta)


@dataclass
class Atoms:
    """Units that are assigned to lines as a whole, with their moments.

    Split and merge and incremental use whole beams (a beam's first-peak region goes to one
    line: its points lie within a few centimetres along one ray, and summing them per beam
    first makes the rest of the work per beam instead of per point); Hough uses single
    points. ``x, y``: weighted centroid (head frame, m); ``bearing``: non-decreasing; ``n``:
    points in the atom; ``beam``: beam index of every atom, ``None`` for one atom per beam.
    """

    M: np.ndarray
    x: np.ndarray
    y: np.ndarray
    bearing: np.ndarray
    n: np.ndarray
    beam: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.x)


def beam_atoms(p: Points) -> Atoms:
    """One atom per beam, its moments summed along the beam's ray. With ``c, s = cos b, sin b``
    and the beam's sums ``W = sum w``, ``R1 = sum w r``, ``R2 = sum w r^2``, ``W2 = sum w^2``
    (``w = 1`` unweighted)::

        M = [W, c R1, s R1, c^2 R2, c s R2, s^2 R2, W2],   centroid = (c, s) R1 / W

    (exact: a beam's points share its bearing), so the per-point work is three products and
    four sums per beam. The centroid is the beam's representative in split and merge and
    incremental (docs/METHOD.md §4.4 step 1): the point itself in category a, the mean range in
    b, the intensity-weighted mean range in c.
    """
    r, w, st = p.range, p.weight, p.starts
    if w is None:
        sums = [r, r * r]
    else:
        wr = w * r
        sums = [wr, wr * r, w, w * w]
    if len(st) < len(r):                              # several points in some beam
        sums = [np.add.reduceat(a, st) for a in sums]
    R1, R2 = sums[:2]
    W, W2 = (p.counts.astype(float),) * 2 if w is None else sums[2:]
    c, s = p.beam_cos_sin
    r_bar = R1 / W
    M = np.column_stack((W, c * R1, s * R1, (c * c) * R2, (c * s) * R2, (s * s) * R2, W2))
    return Atoms(M, c * r_bar, s * r_bar, p.bearing[st], p.counts)


def point_atoms(p: Points) -> Atoms:
    return Atoms(point_moments(p.x, p.y, p.weight), p.x, p.y, p.bearing, np.ones(len(p.x), dtype=int), p.beam)


@dataclass
class Groups:
    """Fitted groups of atoms in bearing order: moments ``M`` ``(G, 7)``, the TLS line
    ``rho, theta`` of each (:func:`moment_lines`), its extent ``[s0, s1]`` along
    ``t = (-sin theta, cos theta)``, points ``n`` and beams ``nb``."""

    M: np.ndarray
    rho: np.ndarray
    theta: np.ndarray
    s0: np.ndarray
    s1: np.ndarray
    n: np.ndarray
    nb: np.ndarray

    def take(self, idx) -> "Groups":
        return Groups(self.M[idx], self.rho[idx], self.theta[idx], self.s0[idx], self.s1[idx], self.n[idx],
                      self.nb[idx])


def finish_lines(atoms: Atoms, labels: np.ndarray, n_groups: int, params: LineParams) -> list[ExtractedLine]:
    """Steps 5-8 of split and merge (docs/METHOD.md §4.4), shared by all extractors.

    ``labels`` gives each atom's group (-1 = none). Fit every group by weighted TLS, drop
    atoms farther than ``assign_distance / 2`` from the fit and fit again, compute extents
    (:func:`group_fits`), merge collinear neighbours in one pass (:func:`merge_neighbours`),
    drop short, sparse or grazing segments and attach covariances (:func:`emit_lines`).
    """
    if n_groups == 0:
        return []
    g = group_fits(atoms, labels, params)
    if g is None:
        return []
    return emit_lines(merge_neighbours(g, params), params)


def _sorted_groups(labels: np.ndarray):
    """``(ok, starts, gi)``: the labelled atoms sorted by label (stable; no sort when already
    sorted, as for the run-based extractors), the first of every group and each one's group."""
    ok = (labels >= 0).nonzero()[0]
    lab = labels[ok]
    step = lab[1:] - lab[:-1]
    if (step < 0).any():                               # Hough: groups in any order
        order = np.argsort(lab, kind="stable")
        ok, lab = ok[order], lab[order]
        step = lab[1:] - lab[:-1]
    starts = np.concatenate(([0], step.nonzero()[0] + 1))
    return ok, starts, np.repeat(np.arange(len(starts)), group_sizes(starts, len(ok)))


def group_fits(atoms: Atoms, labels: np.ndarray, params: LineParams) -> Groups | None:
    """Steps 5-6: weighted TLS of every group, the ``assign_distance / 2`` residual gate and
    the refit, extents of the kept atoms; groups of >= 2 beams, ordered by mean bearing.
    ``reduceat`` for every per-group sum, minimum and maximum."""
    if np.count_nonzero(labels >= 0) < 2:
        return None
    ok, starts, gi = _sorted_groups(labels)
    x, y, Ma = atoms.x[ok], atoms.y[ok], atoms.M[ok]
    M = np.add.reduceat(Ma, starts, axis=0)
    rho, theta = moment_lines(M)
    c, s = np.cos(theta)[gi], np.sin(theta)[gi]
    keep = np.abs(x * c + y * s - rho[gi]) < 0.5 * params.assign_distance
    if not keep.all():  # zeroed rows contribute nothing to the sums
        M = np.add.reduceat(Ma * keep[:, None], starts, axis=0)
        rho, theta = moment_lines(M)
        c, s = np.cos(theta)[gi], np.sin(theta)[gi]
    s_along = -x * s + y * c
    s0 = np.minimum.reduceat(np.where(keep, s_along, np.inf), starts)
    s1 = np.maximum.reduceat(np.where(keep, s_along, -np.inf), starts)
    n = np.add.reduceat(atoms.n[ok] * keep, starts)
    if atoms.beam is None:                             # one atom per beam
        nb = np.add.reduceat(keep.astype(np.intp), starts)
    else:
        kg, kb = gi[keep], atoms.beam[ok][keep]
        first = np.concatenate(([True], (kg[1:] != kg[:-1]) | (kb[1:] != kb[:-1]))) if len(kg) else np.zeros(0, bool)
        nb = np.bincount(kg[first], minlength=len(starts))
    g = Groups(M, rho, theta, s0, s1, n, nb)
    mean_b = np.add.reduceat(np.where(keep, atoms.bearing[ok], 0.0), starts) / np.maximum(nb, 1)
    order = np.argsort(mean_b)
    order = order[(nb[order] >= 2) & (M[order, 0] > 0)]
    return g if len(order) == len(nb) and (order[1:] > order[:-1]).all() else g.take(order)


def merge_neighbours(g: Groups, params: LineParams) -> Groups:
    """Step 7 in one pass: neighbours ``i, i + 1`` (bearing order) join when collinear --
    normals agree (mod pi) within ``merge_angle``, each one's end points lie within
    ``merge_distance`` of the other's line, and the gap between them along ``i``'s line is below
    ``merge_gap``; runs of joined neighbours become one segment. Moments add, so each merged
    segment is fitted once from the summed moments, and its extent spans its parts' end
    points projected on the new line. End points: ``rho n + s0 t`` and ``rho n + s1 t``."""
    if len(g.n) < 2:
        return g
    c, s = np.cos(g.theta), np.sin(g.theta)
    fx, fy = g.rho * c, g.rho * s
    ex, ey = (np.concatenate((fx - g.s0 * s, fx - g.s1 * s)), np.concatenate((fy + g.s0 * c, fy + g.s1 * c)))
    G = len(g.n)
    a, b = np.arange(G - 1), np.arange(1, G)
    pa, pb = np.concatenate((a, a)), np.concatenate((b, b))       # the two end points of each
    ia, ib = np.concatenate((a, a + G)), np.concatenate((b, b + G))
    near = np.maximum(np.abs(ex[ib] * c[pa] + ey[ib] * s[pa] - g.rho[pa]),   # b's ends from a's line
                      np.abs(ex[ia] * c[pb] + ey[ia] * s[pb] - g.rho[pb]))   # and a's from b's
    near = np.maximum(near[:G - 1], near[G - 1:])
    sb = -ex[ib] * s[pa] + ey[ib] * c[pa]                          # b's ends along a's line
    sb0, sb1 = sb[:G - 1], sb[G - 1:]
    gap = np.maximum(g.s0[a], np.minimum(sb0, sb1)) - np.minimum(g.s1[a], np.maximum(sb0, sb1))
    join = ((np.abs(wrap_angle(2.0 * (g.theta[a] - g.theta[b]))) / 2.0 <= params.merge_angle)
            & (near <= params.merge_distance) & (gap <= params.merge_gap))
    if not join.any():
        return g
    starts = np.concatenate(([0], (~join).nonzero()[0] + 1))
    M = np.add.reduceat(g.M, starts, axis=0)
    rho, theta = moment_lines(M)
    ci = np.repeat(np.arange(len(starts)), group_sizes(starts, G))
    ci = np.concatenate((ci, ci))
    p = -ex * np.sin(theta)[ci] + ey * np.cos(theta)[ci]
    p0, p1 = np.minimum(p[:G], p[G:]), np.maximum(p[:G], p[G:])
    return Groups(M, rho, theta, np.minimum.reduceat(p0, starts), np.maximum.reduceat(p1, starts),
                  np.add.reduceat(g.n, starts), np.add.reduceat(g.nb, starts))


def emit_lines(g: Groups, params: LineParams) -> list[ExtractedLine]:
    """Step 8: keep segments of >= ``min_points`` beams and ``min_length``, seen at no more
    than ``max_incidence`` (angle between the ray to the midpoint and the normal), with their
    covariance (docs/METHOD.md §4.5)."""
    length, mid = g.s1 - g.s0, 0.5 * (g.s0 + g.s1)
    c, s = np.cos(g.theta), np.sin(g.theta)
    incidence = np.abs(wrap_angle(np.arctan2(g.rho * s + mid * c, g.rho * c - mid * s) - g.theta))
    ok = np.flatnonzero((g.nb >= params.min_points) & (length >= params.min_length)
                        & (incidence <= params.max_incidence))
    if len(ok) == 0:
        return []
    sigma2, n_eff, var_s, s_mean = moment_stats(g.M[ok], g.theta[ok])
    const = np.diag([params.sigma_rho ** 2, params.sigma_theta ** 2])
    out = []
    cols = zip(g.rho[ok].tolist(), g.theta[ok].tolist(), length[ok].tolist(), mid[ok].tolist(), g.s0[ok].tolist(),
               g.s1[ok].tolist(), g.n[ok].tolist(), g.nb[ok].tolist(), sigma2.tolist(), n_eff.tolist(),
               var_s.tolist(), s_mean.tolist())
    for rho, theta, ln, d, s0, s1, n, nb, s2, ne, vs, sm in cols:
        if params.covariance == "constant":
            cov = const.copy()
        else:
            cov = fit_covariance(Fit(rho, theta, s0, s1, sm, s2, ne, vs))
        out.append(ExtractedLine(Segment(rho, theta, ln, d), cov, int(n), int(nb), math.sqrt(s2)))
    return out


def run_lines(M: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted TLS line ``(rho, theta)`` of the atoms (moments ``M``) of each inclusive run
    ``[lo, hi]``: differences of cumulative moments, one pass for all runs."""
    csum = np.cumsum(M, axis=0)
    sums = csum[hi] - csum[lo] + M[lo]
    return moment_lines(sums)


def assign_by_runs(atoms: Atoms, lo: np.ndarray, hi: np.ndarray, rho: np.ndarray, theta: np.ndarray,
                   max_distance: float) -> np.ndarray:
    """Step 4 for beam atoms: each beam goes to the nearer (perpendicular distance of its
    centroid) of the candidate lines of the first and last run containing it -- two at a split
    point shared by adjacent runs -- if closer than ``max_distance``. Beams in no run stay
    unassigned (-1). Returns labels."""
    n_b = len(atoms)
    c_lo = np.full(n_b, -1)
    c_hi = np.full(n_b, -1)
    for k, (a, b) in enumerate(zip(lo.tolist(), hi.tolist())):
        c_hi[a:b + 1] = k
        part = c_lo[a:b + 1]
        part[part < 0] = k
    labels = np.full(n_b, -1)
    idx = (c_hi >= 0).nonzero()[0]
    k0, k1 = c_lo[idx], c_hi[idx]
    ct, st = np.cos(theta), np.sin(theta)
    px, py = atoms.x[idx], atoms.y[idx]
    d0 = np.abs(px * ct[k0] + py * st[k0] - rho[k0])
    d1 = np.abs(px * ct[k1] + py * st[k1] - rho[k1])
    ok = np.minimum(d0, d1) < max_distance
    labels[idx[ok]] = np.where(d1 < d0, k1, k0)[ok]
    return labels


def lines_from_runs(atoms: Atoms, lo: np.ndarray, hi: np.ndarray, params: LineParams) -> list[ExtractedLine]:
    """Steps 4-8 shared by the run-based extractors: a weighted TLS line per run of beam
    atoms, every beam assigned to its nearest run line, then the refinement, merge and
    covariance of :func:`finish_lines`."""
    if len(lo) == 0:
        return []
    rho, theta = run_lines(atoms.M, lo, hi)
    labels = assign_by_runs(atoms, lo, hi, rho, theta, params.assign_distance)
    return finish_lines(atoms, labels, len(lo), params)
