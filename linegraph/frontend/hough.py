"""Hough-transform line extraction voting from polar points directly (docs/METHOD.md §4.4).

A return at ``(r_i, b_i)`` (head frame) can only come from a line whose normal lies within
``beta_max`` of the beam (a sonar sees no surface at grazing incidence). So for every cell
angle ``theta_k`` with ``|theta_k - b_i| <= beta_max``::

    rho = r_i cos(theta_k - b_i)

gets a vote of 1 (categories a, b) or the point's intensity (c). The accumulator covers
``theta`` in ``[-pi, pi)`` (wrapping, so full-circle MSIS scans work too) and ``rho`` in
``[0, max_range)``: its size is set by the sensor's range (``LineParams.max_range``), never by
the data, so one far return cannot make it grow (``extract_lines`` refuses returns beyond the
range). Peaks: take the strongest cell above ``min_votes``, suppress every cell within
``peak_rho_sep`` and ``peak_theta_sep``, repeat. Each peak's supporting points are cut at gaps
and refined like the other extractors (:func:`fitting.finish_lines`).
"""

from __future__ import annotations

import numpy as np

from linegraph.errors import ConfigError
from linegraph.frontend.fitting import (
    ExtractedLine, LineParams, Points, check_param, finish_lines, point_atoms, tls_fit,
)
from linegraph.geometry import wrap_angle
from linegraph.limits import MAX_ACCUMULATOR_CELLS, MAX_RANGE


def accumulator_shape(rho_res: float, theta_res: float, max_range: float) -> tuple[int, int]:
    """``(n_theta, n_rho)`` of the accumulator over ``[-pi, pi) x [0, max_range)``, refused
    (:class:`ConfigError`) beyond :data:`~linegraph.limits.MAX_ACCUMULATOR_CELLS`."""
    check_param("hough", "rho_res", rho_res, 0.0, MAX_RANGE, open_lo=True)
    check_param("hough", "theta_res", theta_res, 0.0, np.pi, open_lo=True)
    check_param("hough", "max_range", max_range, 0.0, MAX_RANGE, open_lo=True)
    n_theta = max(int(round(2 * np.pi / theta_res)), 4)
    n_rho = int(np.ceil(max_range / rho_res)) + 1
    if n_theta * n_rho > MAX_ACCUMULATOR_CELLS:
        raise ConfigError(f"hough: a {n_theta} x {n_rho} accumulator (max_range {max_range:g} m at rho_res "
                          f"{rho_res:g} m, theta_res {theta_res:g} rad) exceeds {MAX_ACCUMULATOR_CELLS} cells; "
                          "use coarser cells (linegraph.limits.MAX_ACCUMULATOR_CELLS)")
    return n_theta, n_rho


def hough_votes(bearings, ranges, weights=None, rho_res: float = 0.15, theta_res: float = np.deg2rad(2.0),
                beta_max: float = np.deg2rad(60.0), max_range: float = LineParams.max_range):
    """Accumulator ``(n_theta, n_rho)`` over ``rho in [0, max_range)``; cell ``(k, j)`` is
    ``theta = -pi + (k + 0.5) theta_res``, ``rho = (j + 0.5) rho_res``. Returns
    ``(acc, rho_res, theta_res, j_end)`` with the resolutions actually used (``theta_res``
    rounded so the cells tile the circle) and ``j_end``, one past the last ``rho`` column with a
    vote (the peak search need not look further). Votes at ``rho >= max_range`` are dropped."""
    bearings = np.asarray(bearings, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    n_theta, n_rho = accumulator_shape(rho_res, theta_res, max_range)
    theta_res = 2 * np.pi / n_theta
    if len(ranges) == 0:
        return np.zeros((n_theta, n_rho)), rho_res, theta_res, 0
    J = int(np.floor(2 * beta_max / theta_res)) + 2
    k_lo = np.ceil((bearings - beta_max + np.pi) / theta_res - 0.5).astype(int)
    ks = k_lo[:, None] + np.arange(J)[None, :]
    beta = -np.pi + (ks + 0.5) * theta_res - bearings[:, None]
    ok = np.abs(beta) <= beta_max
    rho = ranges[:, None] * np.cos(beta)
    j = np.floor(rho / rho_res).astype(int)
    ok &= (j >= 0) & (j < n_rho)
    flat = (ks % n_theta) * n_rho + j
    w = np.broadcast_to((np.ones(len(ranges)) if weights is None else weights)[:, None], ok.shape)
    acc = np.bincount(flat[ok], weights=w[ok], minlength=n_theta * n_rho).astype(float, copy=False)
    j_end = int(j[ok].max()) + 1 if ok.any() else 0
    return acc.reshape(n_theta, n_rho), rho_res, theta_res, j_end


def hough_peaks(acc: np.ndarray, rho_res: float, theta_res: float, min_votes: float,
                peak_rho_sep: float = 1.0, peak_theta_sep: float = np.deg2rad(20.0), max_lines: int = 50):
    """Greedy non-maximum suppression; returns ``[(rho, theta, votes, k, j), ...]``."""
    if acc.size == 0:
        return []
    a = acc.copy()
    n_theta, n_rho = a.shape
    kk = np.arange(n_theta)
    jj = np.arange(n_rho)
    out = []
    while len(out) < max_lines:
        flat = int(np.argmax(a))
        k, j = divmod(flat, n_rho)
        v = a[k, j]
        if not v >= min_votes or v <= 0:
            break
        out.append((float((j + 0.5) * rho_res), float(-np.pi + (k + 0.5) * theta_res), float(v), k, j))
        dk = np.abs(wrap_angle((kk - k) * theta_res)) < peak_theta_sep
        dj = np.abs(jj - j) * rho_res < peak_rho_sep
        a[np.ix_(dk, dj)] = 0.0
    return out


def split_at_gaps(s: np.ndarray, idx: np.ndarray, max_gap: float) -> list[np.ndarray]:
    """Cut the points ``idx`` (positions ``s`` along the line) wherever consecutive sorted
    positions are more than ``max_gap`` apart."""
    order = np.argsort(s)
    cuts = np.flatnonzero(np.diff(s[order]) > max_gap) + 1
    return [idx[order[p]] for p in np.split(np.arange(len(order)), cuts)]


def _check_hough(beta_max, min_votes, vote_beams, peak_rho_sep, peak_theta_sep, support_distance) -> None:
    """The Hough keywords in range, else a :class:`ConfigError` naming the keyword."""
    check_param("hough", "beta_max", beta_max, 0.0, 0.5 * np.pi, open_lo=True)  # no echo beyond grazing
    if min_votes is not None:
        check_param("hough", "min_votes", min_votes, 0.0, np.inf)
    check_param("hough", "vote_beams", vote_beams, 0.0, 1e9, open_lo=True)
    check_param("hough", "peak_rho_sep", peak_rho_sep, 0.0, MAX_RANGE)
    check_param("hough", "peak_theta_sep", peak_theta_sep, 0.0, np.pi)
    if support_distance is not None:
        check_param("hough", "support_distance", support_distance, 0.0, MAX_RANGE, open_lo=True)


def hough(points: Points, *,
          rho_res: float = 0.15, theta_res: float = np.deg2rad(2.0), beta_max: float = np.deg2rad(60.0),
          min_votes: float | None = None, vote_beams: float = 20.0, peak_rho_sep: float = 1.0,
          peak_theta_sep: float = np.deg2rad(20.0), support_distance: float | None = None,
          params: LineParams = LineParams()) -> list[ExtractedLine]:
    """Hough lines from bearing-sorted points (built and validated by ``extract_lines``, which
    refuses returns beyond ``params.max_range``, the accumulator's extent).

    ``min_votes=None`` scales the threshold to the data: ``vote_beams`` times the median vote
    mass of one beam (1 point for category a, the region size for b, its intensity sum for
    c), i.e. "a line needs about ``vote_beams`` beams of support" whatever the category. The
    thesis used fixed 80 / 1900 / 600 for its own intensity scale.
    """
    _check_hough(beta_max, min_votes, vote_beams, peak_rho_sep, peak_theta_sep, support_distance)
    if points.n_beams < params.min_points:
        return []
    bearings, ranges, weights = points.bearing, points.range, points.weight
    acc, rho_res, theta_res, j_end = hough_votes(bearings, ranges, weights, rho_res, theta_res, beta_max,
                                                 params.max_range)
    if min_votes is None:
        per_beam = np.bincount(points.beam, weights=weights)
        min_votes = vote_beams * float(np.median(per_beam))
    # the columns beyond the farthest vote are empty: searching them changes no peak (the
    # order of the cells, theta-major, is the same) but costs time on a 100-m accumulator
    peaks = hough_peaks(acc[:, :j_end], rho_res, theta_res, min_votes, peak_rho_sep, peak_theta_sep)
    x, y = points.x, points.y
    band = rho_res if support_distance is None else support_distance
    groups = []
    # a point supports one line only: spurious peaks (sinusoids of region points crossing
    # away from the true cell) would otherwise refine onto an already found wall
    claimed = np.zeros(len(x), dtype=bool)
    for rho, theta, _, _, _ in peaks:
        c, s = np.cos(theta), np.sin(theta)
        near = np.abs(x * c + y * s - rho) < band
        near &= np.abs(wrap_angle(bearings - theta)) <= beta_max + theta_res
        idx = np.flatnonzero(near)
        # the cell centre is off by up to half a cell in rho and theta: re-select the support
        # around a TLS fit of the band (twice) so points far along the wall are not lost
        for _ in range(2):
            f = tls_fit(x[idx], y[idx], None if weights is None else weights[idx]) if len(idx) >= 2 else None
            if f is None:
                break
            c, s = np.cos(f.theta), np.sin(f.theta)
            near = np.abs(x * c + y * s - f.rho) < 0.5 * params.assign_distance
            near &= np.abs(wrap_angle(bearings - f.theta)) <= beta_max + theta_res
            idx = np.flatnonzero(near)
        idx = idx[~claimed[idx]]
        # f is None when the support is degenerate (coincident points: all ranges zero)
        if f is None or len(idx) < 2 or len(np.unique(points.beam[idx])) < params.min_points:
            continue
        # claim a band twice as wide as the fit's: the tails of wide peak regions (category
        # b/c) must not seed a parallel duplicate a few centimetres off
        c, s = np.cos(f.theta), np.sin(f.theta)
        claimed |= (np.abs(x * c + y * s - f.rho) < params.assign_distance) & \
            (np.abs(wrap_angle(bearings - f.theta)) <= beta_max + theta_res)
        groups.extend(g for g in split_at_gaps(-x[idx] * s + y[idx] * c, idx, params.max_gap) if len(g) >= 2)
    labels = np.full(len(x), -1)
    for k, g in enumerate(groups):  # groups are disjoint: each point is claimed once
        labels[g] = k
    return finish_lines(point_atoms(points), labels, len(groups), params)
