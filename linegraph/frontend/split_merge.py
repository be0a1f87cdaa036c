"""Split-and-merge line extraction (docs/METHOD.md §4.4), the extractor to use online.

Steps, head frame throughout:

1. one representative point per beam (the peak), ordered by bearing;
2. neighbour distances, smoothed by a moving average of ``smooth_window``; cut the sequence
   where the smoothed distance exceeds ``max_gap`` (at the largest raw gap of each such run);
3. iterative end-point fit: split a run at its point farthest from the chord while that
   distance exceeds ``split_threshold``; runs with < ``min_points`` beams are dropped;
4. assign every point of the category to its nearest candidate segment;
5-8. weighted TLS, extents, collinear merge, covariance (:func:`fitting.finish_lines`).
"""

from __future__ import annotations

import numpy as np

from linegraph.frontend.fitting import (
    ExtractedLine, LineParams, Points, check_param, lines_from_runs, representatives,
)
from linegraph.limits import MAX_RANGE


def gap_runs(xr: np.ndarray, yr: np.ndarray, max_gap: float, smooth_window: int = 3) -> list[tuple[int, int]]:
    """Step 2: inclusive index runs ``[lo, hi]`` of the bearing-ordered points between gaps."""
    m = len(xr)
    if m < 2:
        return [(0, m - 1)] if m else []
    gaps = np.hypot(np.diff(xr), np.diff(yr))
    if 1 < smooth_window <= len(gaps):  # (a longer window cannot smooth, and 'same' would pad)
        sm = np.convolve(gaps, np.ones(smooth_window) / smooth_window, mode="same")
    else:
        sm = gaps
    above = sm > max_gap
    # also cut on any single gap far beyond max_gap (a jump the average could hide at the
    # ends of the sequence, where 'same' convolution pads with zeros)
    above |= gaps > smooth_window * max_gap
    cuts = []
    if above.any():
        edges = np.diff(np.concatenate([[0], above.astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        for a, b in zip(starts, stops):
            cuts.append(a + int(np.argmax(gaps[a:b])))
    runs, lo = [], 0
    for c in cuts:  # cut between point c and c + 1
        runs.append((lo, c))
        lo = c + 1
    runs.append((lo, m - 1))
    return runs


def endpoint_fit(xr: np.ndarray, yr: np.ndarray, runs, split_threshold: float, min_points: int):
    """Step 3: iterative end-point fit; the split point ends the left part and starts the
    right one (it is a corner and the later assignment decides where it goes)."""
    out = []
    stack = [r for r in runs if r[1] - r[0] + 1 >= min_points]
    while stack:
        lo, hi = stack.pop()
        x, y = xr[lo:hi + 1], yr[lo:hi + 1]
        vx, vy = x[-1] - x[0], y[-1] - y[0]
        norm = np.hypot(vx, vy)
        if norm < 1e-9:
            d = np.hypot(x - x[0], y - y[0])
        else:
            d = np.abs((x - x[0]) * vy - (y - y[0]) * vx) / norm
        k = int(np.argmax(d))
        if d[k] > split_threshold and 0 < k < len(x) - 1:
            for part in ((lo, lo + k), (lo + k, hi)):
                if part[1] - part[0] + 1 >= min_points:
                    stack.append(part)
        else:
            out.append((lo, hi))
    out.sort()
    return out


def split_merge(points: Points, *, split_threshold: float = 0.05, smooth_window: int = 3,
                params: LineParams = LineParams()) -> list[ExtractedLine]:
    """Split-and-merge lines from bearing-sorted points (built and validated by ``extract_lines``).

    ``split_threshold`` (m): largest allowed distance of a point from its run's chord;
    ``smooth_window``: moving-average length (beams) of the neighbour distances.
    """
    check_param("split_merge", "split_threshold", split_threshold, 0.0, MAX_RANGE)
    check_param("split_merge", "smooth_window", smooth_window, 1, 1e6, integer=True)
    if points.n_beams < params.min_points:
        return []
    xr, yr = representatives(points)
    runs = gap_runs(xr, yr, params.max_gap, smooth_window)
    runs = endpoint_fit(xr, yr, runs, split_threshold, params.min_points)
    return lines_from_runs(points, xr, yr, runs, params)
