"""Split-and-merge line extraction (docs/METHOD.md §4.4), the extractor to use online.

Steps, head frame throughout, everything per beam (a beam's points are summed into one atom
first, :func:`kernels.beam_atoms`):

1. one representative point per beam in bearing order: the atom's centroid, or its strongest
   point (``LineParams.representative``);
2. neighbour distances, smoothed by a moving average of ``smooth_window``; cut the sequence
   where the smoothed distance exceeds ``max_gap`` (at the largest raw gap of each such run);
3. iterative end-point fit: split a run at its point farthest from the chord while that
   distance exceeds ``split_threshold``; runs with < ``min_points`` beams are dropped;
4. assign every beam to its nearest candidate segment;
5. to 8. weighted TLS, extents, collinear merge (:func:`kernels.finish_lines`), covariance
   (:func:`fitting.emit_lines`).
"""

from __future__ import annotations

from linegraph.frontend.fitting import NO_ARRAY, ExtractedLine, LineParams, Points, check_param, emit_lines
from linegraph.limits import MAX_RANGE


def split_merge(points: Points, *, split_threshold: float = 0.05, smooth_window: int = 3,
                params: LineParams = LineParams()) -> list[ExtractedLine]:
    """Split-and-merge lines from bearing-sorted points (built and validated by ``extract_lines``).

    ``split_threshold`` (m): largest allowed distance of a point from its run's chord;
    ``smooth_window``: moving-average length (beams) of the neighbour distances. The steps run
    compiled, in one call (:func:`linegraph.frontend.kernels.split_merge`).
    """
    import linegraph.frontend.kernels as kernels

    check_param("split_merge", "split_threshold", split_threshold, 0.0, MAX_RANGE)
    check_param("split_merge", "smooth_window", smooth_window, 1, 1e6, integer=True)
    if points.n_beams < params.min_points:
        return []
    weight = NO_ARRAY if points.weight is None else points.weight
    rows = kernels.split_merge(points.bearing, points.range, weight, points.starts, *points.beam_cos_sin,
                               float(split_threshold), int(smooth_window), params.kernel_params)
    return emit_lines(rows, params)
