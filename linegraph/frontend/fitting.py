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


#: the choices of ``LineParams.representative``
REPRESENTATIVES = ("centroid", "peak")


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
    the P900 at 900 kHz, 100 m; the MB2250 needs 10). ``merge_sigma`` (m, 0: off): neighbours
    within ``merge_gap`` also merge when their union's residual standard deviation is at most
    this (a noise-based collinearity test; ``frame_thresholds`` sets it from the measured
    range noise). ``representative``: each beam's point in the candidate steps (gap cut,
    end-point fit, candidate lines; docs/METHOD.md §4.4 step 1) of split and merge and
    incremental -- ``"centroid"`` (the default), the beam atom's weighted centroid, or
    ``"peak"``, its strongest point when the points are weighted (one vote a beam), the
    centroid when not. Why both: a beam of a speckled image has points off the wall too,
    and their weighted centroid lies between the wall and them, so the candidate steps see a
    rough wall that they split; the peak stays on the wall. The default keeps the
    documented simulator figures (the multibeam loop, tank, pier, closed loop) as they were
    measured; ``frame_thresholds`` (data nobody tuned: bags) sets ``"peak"``. The final fits
    (steps 5-8) use the atoms' weighted moments either way. Out-of-range values raise
    :class:`~linegraph.errors.ConfigError` naming the field.
    """

    min_points: int = 10
    min_length: float = 0.10
    max_gap: float = 0.10
    assign_distance: float = 0.08
    merge_angle: float = float(np.deg2rad(3.0))
    merge_distance: float = 0.05
    merge_gap: float = 0.30
    #: m, 0 = off: the noise-based merge (off by default: the documented figures predate it)
    merge_sigma: float = 0.0
    #: "centroid" or "peak": each beam's point in the candidate steps (see above)
    representative: str = "centroid"
    #: beams a final line needs, after merging (0: ``min_points``; the parts before the merge
    #: keep ``min_points``, so a wall cut into short parts can still be joined)
    line_points: int = 0
    covariance: str = "constant"
    sigma_rho: float = 0.03
    sigma_theta: float = float(np.deg2rad(1.0))
    max_incidence: float = float(np.deg2rad(80.0))
    max_range: float = 100.0

    def __post_init__(self) -> None:
        if self.covariance not in ("constant", "fit"):
            raise ConfigError(f"LineParams: covariance must be 'constant' or 'fit', got {str(self.covariance)!r}")
        if self.representative not in REPRESENTATIVES:
            raise ConfigError(f"LineParams: representative must be 'centroid' or 'peak', "
                              f"got {str(self.representative)!r}")
        check_param("LineParams", "min_points", self.min_points, 2, 1e9, integer=True)
        check_param("LineParams", "line_points", self.line_points, 0, 1e9, integer=True)
        for name in ("min_length", "merge_distance", "merge_gap", "merge_sigma"):
            check_param("LineParams", name, getattr(self, name), 0.0, MAX_RANGE)
        for name in ("max_gap", "assign_distance", "max_range"):
            check_param("LineParams", name, getattr(self, name), 0.0, MAX_RANGE, open_lo=True)
        for name in ("merge_angle", "max_incidence"):
            check_param("LineParams", name, getattr(self, name), 0.0, np.pi)
        # the constant covariance must be one the events accept (linegraph.stream)
        check_param("LineParams", "sigma_rho", self.sigma_rho, SIGMA_MIN, SIGMA_RHO_MAX)
        check_param("LineParams", "sigma_theta", self.sigma_theta, SIGMA_MIN, SIGMA_ANGLE_MAX)

    @cached_property
    def constant_cov(self) -> np.ndarray:
        """``diag(sigma_rho^2, sigma_theta^2)``, every line's covariance when ``covariance`` is
        ``"constant"`` (each line gets a copy)."""
        return np.diag([self.sigma_rho ** 2, self.sigma_theta ** 2])

    @cached_property
    def kernel_params(self) -> tuple[float, ...]:
        """The fields the compiled steps read (:mod:`linegraph.frontend.kernels`), in their
        order: ``min_points, min_length, max_gap, assign_distance, merge_angle, merge_distance,
        merge_gap, max_incidence, merge_sigma, peak, line_points`` (``peak``: 1.0 when
        ``representative`` is ``"peak"``, else 0.0; ``line_points``: ``min_points`` when 0)."""
        return tuple(float(v) for v in (self.min_points, self.min_length, self.max_gap, self.assign_distance,
                                        self.merge_angle, self.merge_distance, self.merge_gap, self.max_incidence,
                                        self.merge_sigma, self.representative == "peak",
                                        max(self.line_points, self.min_points)))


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
    # (nonzero of the boolean array: numpy's float nonzero is ~5x slower on 5000 points)
    starts = (step != 0).nonzero()[0] + 1 if len(bearings) else np.zeros(0, dtype=np.intp)
    starts = np.concatenate(([0], starts)) if len(bearings) else starts
    return Points(bearings, ranges, weights, starts, xy)


# ---- atoms and the shared steps ------------------------------------------------------------
# The steps themselves are compiled (linegraph.frontend.kernels, imported on first use so that
# numba loads only when lines are extracted); these functions adapt the extractors' data.

NO_ARRAY = np.empty(0)                                 # "no weights" / "one atom per beam"
NO_INDEX = np.empty(0, dtype=np.int64)


def point_moments(x: np.ndarray, y: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """``(P, 7)`` raw weighted moments ``[W, Sx, Sy, Sxx, Sxy, Syy, W2]`` of single points
    (``W2 = sum w^2``; the moments of a union are the sums of the parts' moments)."""
    ww = np.ones(len(x)) if w is None else w
    wx, wy = ww * x, ww * y
    return np.column_stack((ww, wx, wy, wx * x, wx * y, wy * y, ww * ww))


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
    """One atom per beam, its moments summed along the beam's ray
    (:func:`linegraph.frontend.kernels.beam_atoms`)."""
    import linegraph.frontend.kernels as kernels

    M, x, y = kernels.beam_atoms(p.range, NO_ARRAY if p.weight is None else p.weight, p.starts, *p.beam_cos_sin)
    return Atoms(M, x, y, p.bearing[p.starts], p.counts)


def beam_representatives(p: Points, atoms: Atoms, representative: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each beam's representative point ``(x, y)`` for the candidate steps and the moments the
    candidate lines fit, ``(x, y, M)``: with ``"centroid"`` the atoms' own (weighted centroid,
    weighted moments); with ``"peak"`` the strongest point when weighted, else the centroid
    (:func:`linegraph.frontend.kernels.beam_peaks`), with unit moments (one vote a beam)."""
    import linegraph.frontend.kernels as kernels

    if representative == "centroid":
        return atoms.x, atoms.y, atoms.M
    x, y = kernels.beam_peaks(p.range, NO_ARRAY if p.weight is None else p.weight, p.starts, *p.beam_cos_sin,
                              atoms.x, atoms.y)
    return x, y, kernels.unit_moments(x, y)


def point_atoms(p: Points) -> Atoms:
    return Atoms(point_moments(p.x, p.y, p.weight), p.x, p.y, p.bearing, np.ones(len(p.x), dtype=np.int64), p.beam)


def finish_lines(atoms: Atoms, labels: np.ndarray, n_groups: int, params: LineParams) -> list[ExtractedLine]:
    """Steps 5-8 of split and merge (docs/METHOD.md §4.4), shared by all extractors.

    ``labels`` gives each atom's group (-1 = none). Fit every group by weighted TLS, drop
    atoms farther than ``assign_distance / 2`` from the fit and fit again, compute extents,
    merge collinear neighbours in one pass, drop short, sparse or grazing segments
    (:func:`linegraph.frontend.kernels.finish_lines`) and attach covariances (:func:`emit_lines`).
    """
    import linegraph.frontend.kernels as kernels

    if n_groups == 0:
        return []
    beam = NO_INDEX if atoms.beam is None else atoms.beam
    rows = kernels.finish_lines(atoms.M, atoms.x, atoms.y, atoms.bearing, atoms.n, beam, labels,
                                params.kernel_params)
    return emit_lines(rows, params)


def emit_lines(rows: np.ndarray, params: LineParams) -> list[ExtractedLine]:
    """:class:`ExtractedLine` of every row ``[rho, theta, length, mid, s0, s1, n, nb, sigma2,
    n_eff, var_s, s_mean]`` of :func:`linegraph.frontend.kernels.emit`, with the constant
    covariance or :func:`fit_covariance` (docs/METHOD.md §4.5)."""
    out = []
    for rho, theta, ln, d, s0, s1, n, nb, s2, ne, vs, sm in rows.tolist():
        if params.covariance == "constant":
            cov = params.constant_cov.copy()
        else:
            cov = fit_covariance(Fit(rho, theta, s0, s1, sm, s2, ne, vs))
        out.append(ExtractedLine(Segment(rho, theta, ln, d), cov, int(n), int(nb), math.sqrt(s2)))
    return out


def lines_from_runs(atoms: Atoms, lo: np.ndarray, hi: np.ndarray, params: LineParams,
                    rep_moments: np.ndarray) -> list[ExtractedLine]:
    """Steps 4-8 shared by the run-based extractors: a TLS line per run of the beams'
    representatives' moments ``rep_moments`` (:func:`beam_representatives`), every beam
    assigned to its nearest run line
    (:func:`linegraph.frontend.kernels.run_labels`), then :func:`finish_lines`."""
    import linegraph.frontend.kernels as kernels

    if len(lo) == 0:
        return []
    labels = kernels.run_labels(rep_moments, atoms.x, atoms.y, lo, hi, params.assign_distance)
    return finish_lines(atoms, labels, len(lo), params)
