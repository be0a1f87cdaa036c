"""Split-and-merge line extraction (docs/METHOD.md §4.4), the extractor to use online.

Steps, head frame throughout, everything per beam (a beam's points are summed into one atom
first, :func:`fitting.beam_atoms`):

1. one representative point per beam, the atom's centroid, in bearing order;
2. neighbour distances, smoothed by a moving average of ``smooth_window``; cut the sequence
   where the smoothed distance exceeds ``max_gap`` (at the largest raw gap of each such run);
3. iterative end-point fit: split a run at its point farthest from the chord while that
   distance exceeds ``split_threshold``; runs with < ``min_points`` beams are dropped;
4. assign every beam to its nearest candidate segment;
5-8. weighted TLS, extents, collinear merge, covariance (:func:`fitting.finish_lines`).
"""

from __future__ import annotations

import numpy as np

from linegraph.frontend.fitting import ExtractedLine, LineParams, Points, beam_atoms, check_param, lines_from_runs
from linegraph.limits import MAX_RANGE


def gap_runs(xr: np.ndarray, yr: np.ndarray, max_gap: float, smooth_window: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: inclusive index runs ``lo[k] .. hi[k]`` of the bearing-ordered points between gaps.

    With raw gaps ``g_i = |p_{i+1} - p_i|`` and their moving average ``gbar_i`` (window
    ``smooth_window``, centred), a stretch of ``gbar_i > max_gap`` or ``g_i > smooth_window
    max_gap`` is cut once, between the points of its largest raw gap."""
    m = len(xr)
    if m < 2:
        return np.zeros(min(m, 1), dtype=np.intp), np.full(min(m, 1), m - 1, dtype=np.intp)
    gaps = np.hypot(xr[1:] - xr[:-1], yr[1:] - yr[:-1])
    if 1 < smooth_window <= len(gaps):  # (a longer window cannot smooth, and 'same' would pad)
        sm = np.convolve(gaps, np.full(smooth_window, 1.0 / smooth_window), mode="same")
    else:
        sm = gaps
    # also cut on any single gap far beyond max_gap (a jump the average could hide at the
    # ends of the sequence, where 'same' convolution pads with zeros)
    above = (sm > max_gap) | (gaps > smooth_window * max_gap)
    edges = (np.concatenate(([False], above)) != np.concatenate((above, [False]))).nonzero()[0]
    cuts = [a + int(gaps[a:b].argmax()) for a, b in zip(edges[0::2].tolist(), edges[1::2].tolist())]
    cut = np.array(cuts, dtype=np.intp)            # a cut between point c and c + 1
    return np.concatenate(([0], cut + 1)), np.concatenate((cut, [m - 1]))


def endpoint_fit(xr: np.ndarray, yr: np.ndarray, lo: np.ndarray, hi: np.ndarray, split_threshold: float,
                 min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: iterative end-point fit of the runs ``lo .. hi``; the split point ends the left
    part and starts the right one (it is a corner and the later assignment decides where it
    goes). A run's distances from its chord ``p_lo -> p_hi`` are
    ``|(p - p_lo) x (p_hi - p_lo)| / |p_hi - p_lo|`` (``|p - p_lo|`` for a degenerate chord)."""
    out, stack = [], [(a, b) for a, b in zip(lo.tolist(), hi.tolist()) if b - a + 1 >= min_points]
    xs, ys = xr.tolist(), yr.tolist()
    while stack:
        a, b = stack.pop()
        vx, vy = xs[b] - xs[a], ys[b] - ys[a]
        dx, dy = xr[a:b + 1] - xs[a], yr[a:b + 1] - ys[a]
        norm = np.hypot(vx, vy)
        d = np.abs(dx * vy - dy * vx) / norm if norm >= 1e-9 else np.hypot(dx, dy)
        k = int(d.argmax())
        if d[k] > split_threshold and 0 < k < b - a:
            stack.extend(p for p in ((a, a + k), (a + k, b)) if p[1] - p[0] + 1 >= min_points)
        else:
            out.append((a, b))
    out.sort()
    runs = np.array(out, dtype=np.intp).reshape(-1, 2)
    return runs[:, 0], runs[:, 1]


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
    atoms = beam_atoms(points)
    lo, hi = gap_runs(atoms.x, atoms.y, params.max_gap, smooth_window)
    lo, hi = endpoint_fit(atoms.x, atoms.y, lo, hi, split_threshold, params.min_points)
    return lines_from_runs(atoms, lo, hi, params)
