"""Sonar frontend: sensor models, image simulation, image processing, line extraction and
line uncertainty (SPEC section 4).

Public entry point::

    extract_lines(bearings, ranges, intensities=None, method="split_merge", **params)
        -> list[ExtractedLine]

Modules (imported lazily; nothing heavy happens when this package is imported):

* :mod:`.sensors` -- MB2250, P900-2250 (900 kHz, 2.25 MHz), MSIS models as data
* :mod:`.simulate` -- 2D ray-cast polar images with artefacts, line-space simulation
* :mod:`.simulate3d` -- the same over a 3D triangle mesh with Open3D (pan and tilt)
* :mod:`.image` -- polar image -> points, categories a / b / c
* :mod:`.split_merge`, :mod:`.incremental`, :mod:`.hough` -- the three extractors
* :mod:`.fitting` -- :class:`ExtractedLine`, weighted TLS, merge, covariance
* :mod:`.uncertainty` -- constant and Hough-accumulator covariance, ``d_F`` / ``d_B``
* :mod:`.bench` -- ``linegraph bench extraction`` / ``uncertainty``
* :mod:`.picture` -- the frontend figure
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from linegraph.frontend.fitting import ExtractedLine

METHODS = ("split_merge", "incremental", "hough")

# LineParams fields may be passed straight to extract_lines; anything else goes to the method.
_SHARED = ("min_points", "min_length", "max_gap", "assign_distance", "merge_angle", "merge_distance",
           "merge_gap", "covariance", "sigma_rho", "sigma_theta", "max_incidence")


def _validate(bearings, ranges, intensities):
    b = np.asarray(bearings, dtype=float).ravel()
    r = np.asarray(ranges, dtype=float).ravel()
    if b.shape != r.shape:
        raise ValueError(f"bearings and ranges must have the same length ({b.size} vs {r.size})")
    w = None
    if intensities is not None:
        w = np.asarray(intensities, dtype=float).ravel()
        if w.shape != r.shape:
            raise ValueError(f"intensities must match ranges in length ({w.size} vs {r.size})")
    finite = np.isfinite(b) & np.isfinite(r) & (True if w is None else np.isfinite(w))
    if not np.all(finite):
        raise ValueError(f"{int((~finite).sum())} non-finite bearing/range/intensity values; "
                         "drop them before extracting lines")
    if np.any(r < 0):
        raise ValueError("ranges must be >= 0")
    if w is not None:
        if np.any(w < 0):
            raise ValueError("intensities (weights) must be >= 0")
        keep = w > 0  # zero-weight points carry no information for a weighted fit
        b, r, w = b[keep], r[keep], w[keep]
    return b, r, w


def extract_lines(bearings, ranges, intensities=None, method: str = "split_merge", **params) -> list["ExtractedLine"]:
    """Line segments from sonar returns given as flat polar arrays (head frame).

    ``bearings`` (rad, CCW from the boresight) and ``ranges`` (m) have one entry per point,
    any number of points per beam (points of one beam share the exact same bearing value).
    ``intensities``, when given, weight the fits (category c) and pick each beam's peak;
    without them every point counts the same (categories a and b).

    ``method``: ``"split_merge"`` (default, fastest and most accurate), ``"incremental"`` or
    ``"hough"``. ``params``: any :class:`~linegraph.frontend.fitting.LineParams` field
    (``min_points=10`` beams, ``min_length=0.10`` m, ``max_gap=0.10`` m, ``covariance=
    "constant"``, ``sigma_rho``, ``sigma_theta``, ...) or a method's own keyword
    (``split_threshold`` for split and merge; ``line_threshold``, ``max_outliers`` for
    incremental; ``rho_res``, ``theta_res``, ``beta_max``, ``min_votes`` ... for Hough).
    Defaults are tuned for MB2250-like scans (1 cm bins, 0.18 deg beams, <= 10 m).

    Returns a list of :class:`~linegraph.frontend.fitting.ExtractedLine` (canonical
    ``Segment`` with ``rho >= 0`` in the head frame, 2x2 covariance over ``(rho, theta)``),
    ordered by bearing. Empty or too small input gives ``[]``. Non-finite input raises
    ``ValueError`` (this function does not silently drop data); so do negative ranges or
    weights and unknown parameters.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {METHODS}")
    from linegraph.frontend.fitting import LineParams, make_points

    shared = {k: params.pop(k) for k in list(params) if k in _SHARED}
    line_params = LineParams(**shared)
    b, r, w = _validate(bearings, ranges, intensities)
    if len(r) < 2:
        return []
    if method == "split_merge":
        from linegraph.frontend.split_merge import split_merge as fn
    elif method == "incremental":
        from linegraph.frontend.incremental import incremental as fn
    else:
        from linegraph.frontend.hough import hough as fn
    try:
        return fn(make_points(b, r, w), params=line_params, **params)
    except TypeError as exc:  # an unknown keyword: say which method rejected it
        if "unexpected keyword" in str(exc):
            raise ValueError(f"{method}: {exc}") from None
        raise


__all__ = ["extract_lines", "METHODS"]
