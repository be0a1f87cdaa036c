"""Incremental (line-tracking) extraction with outlier tolerance (docs/METHOD.md §4.4).

Walk the per-beam representative points in bearing order. A line starts from two
neighbours closer than ``max_gap``; each next point joins when it is within ``max_gap`` (times
the number of beams skipped) of the last accepted point and within ``line_threshold`` of the
running TLS line. A rejected point increments an outlier counter; after ``max_outliers``
consecutive rejections the segment is closed at its last accepted point and a new one starts
at the first rejected point. The running fit keeps the sums ``n, Sx, Sy, Sxx, Sxy, Syy`` so
each step is O(1). Point assignment, weighted refinement, merge and covariance are shared
with split and merge (:func:`fitting.finish_lines`).
"""

from __future__ import annotations

import math

import numpy as np

from linegraph.frontend.fitting import (
    ExtractedLine, LineParams, Points, beam_atoms, beam_representatives, check_param, lines_from_runs,
)
from linegraph.limits import MAX_RANGE


def _track(xs: list[float], ys: list[float], max_gap: float, line_threshold: float, max_outliers: int,
           min_points: int) -> list[tuple[int, int]]:
    runs = []
    m = len(xs)
    i = 0
    while i < m - 1:
        if math.hypot(xs[i + 1] - xs[i], ys[i + 1] - ys[i]) > max_gap:
            i += 1
            continue
        n, sx, sy, sxx, sxy, syy = 0, 0.0, 0.0, 0.0, 0.0, 0.0
        for k in (i, i + 1):
            n += 1
            sx += xs[k]; sy += ys[k]; sxx += xs[k] * xs[k]; sxy += xs[k] * ys[k]; syy += ys[k] * ys[k]
        last, j, outliers, first_rejected = i + 1, i + 2, 0, -1
        while j < m:
            xb, yb = sx / n, sy / n
            cxx, cxy, cyy = sxx / n - xb * xb, sxy / n - xb * yb, syy / n - yb * yb
            th = 0.5 * math.atan2(-2.0 * cxy, cyy - cxx)
            c, s = math.cos(th), math.sin(th)
            dist_line = abs((xs[j] - xb) * c + (ys[j] - yb) * s)
            dist_last = math.hypot(xs[j] - xs[last], ys[j] - ys[last])
            if dist_last <= max_gap * (j - last) and dist_line <= line_threshold:
                n += 1
                sx += xs[j]; sy += ys[j]; sxx += xs[j] * xs[j]; sxy += xs[j] * ys[j]; syy += ys[j] * ys[j]
                last, outliers, first_rejected = j, 0, -1
            else:
                if first_rejected < 0:
                    first_rejected = j
                outliers += 1
                if outliers > max_outliers:
                    break
            j += 1
        if n >= min_points:
            runs.append((i, last))
        # restart at the first rejected point (it may start the next wall), else after the end
        i = last + 1 if first_rejected < 0 else first_rejected
    return runs


def incremental(points: Points, *, line_threshold: float = 0.04, max_outliers: int = 3,
                params: LineParams = LineParams()) -> list[ExtractedLine]:
    """Incremental lines from bearing-sorted points (built and validated by ``extract_lines``).

    ``line_threshold`` (m): largest distance of a new point from the running line;
    ``max_outliers``: consecutive rejected points tolerated before a segment is closed.
    """
    check_param("incremental", "line_threshold", line_threshold, 0.0, MAX_RANGE)
    check_param("incremental", "max_outliers", max_outliers, 0, 1e6, integer=True)
    if points.n_beams < params.min_points:
        return []
    atoms = beam_atoms(points)
    xr, yr, Mr = beam_representatives(points, atoms, params.representative)
    runs = _track(xr.tolist(), yr.tolist(), params.max_gap, line_threshold, max_outliers, params.min_points)
    runs = np.array(runs, dtype=np.intp).reshape(-1, 2)
    return lines_from_runs(atoms, runs[:, 0], runs[:, 1], params, Mr)
