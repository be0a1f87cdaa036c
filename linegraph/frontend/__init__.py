"""Sonar frontend: sensor models, image simulation, image processing, line extraction and
line uncertainty (docs/METHOD.md §4).

Public entry point::

    extract_lines(bearings, ranges, intensities=None, method="split_merge", *, xy=None, **params)
        -> list[ExtractedLine]

Modules (imported lazily; nothing heavy happens when this package is imported):

* :mod:`.sensors` -- MB2250, P900-2250 (900 kHz, 2.25 MHz), MSIS models as data
* :mod:`.simulate` -- 2D ray-cast polar images with artefacts, line-space simulation
* :mod:`.simulate3d` -- the same over a 3D triangle mesh with Open3D (pan and tilt)
* :mod:`.image` -- polar image -> points, categories a / b / c (the thesis's fixed threshold)
* :mod:`.sonar_image` -- a real sonar image (bins x beams, any scale) -> points, thresholds from
  the image's own statistics (robust background, ringing, seabed, blobs, side lobes) or CFAR
* :mod:`.simulate_artefacts` -- speckle, falling gain, seabed, ringing, fish, side lobes and
  intensity scales on top of :mod:`.simulate`'s images
* :mod:`.split_merge`, :mod:`.incremental`, :mod:`.hough` -- the three multibeam extractors
* :mod:`.msis_hough` -- Hough on the points of a 360-deg MSIS turn (:class:`~.msis_hough.MsisHoughParams`)
* :mod:`.fitting` -- :class:`~.fitting.ExtractedLine`, weighted TLS, merge, covariance
* :mod:`.uncertainty` -- constant and Hough-accumulator covariance, ``d_F`` / ``d_B``

Benchmarks, their arenas and the frontend figure live above this layer
(:mod:`linegraph.apps.bench`, :mod:`linegraph.apps.studies`); nothing here imports them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.limits import MAX_ANGLE, MAX_INTENSITY, MIN_WEIGHT

if TYPE_CHECKING:  # pragma: no cover
    from linegraph.frontend.fitting import ExtractedLine

#: the extractors for fan-shaped multibeam scans (one ray per beam, first returns)
MULTIBEAM_METHODS = ("split_merge", "incremental", "hough")
#: every method: the multibeam ones and the point Hough for 360-deg MSIS turns
METHODS = MULTIBEAM_METHODS + ("msis_hough",)

# LineParams fields may be passed straight to extract_lines; anything else goes to the method.
_SHARED = ("min_points", "min_length", "max_gap", "assign_distance", "merge_angle", "merge_distance",
           "merge_gap", "merge_sigma", "representative", "line_points", "covariance", "sigma_rho", "sigma_theta",
           "max_incidence", "max_range")


def _flat(name: str, a) -> np.ndarray:
    try:
        flat = np.asarray(a, dtype=float).ravel()
    except (TypeError, ValueError):
        raise DataError(f"extract_lines: {name} must be numeric, got {type(a).__name__}") from None
    # numba types a read-only array apart and would compile the kernels again for it (seconds,
    # once per machine): read-only input (np.frombuffer of a message, say) is copied instead
    return flat if flat.flags.writeable else flat.copy()


def _validate(bearings, ranges, intensities, xy, max_range: float, beyond: str):
    """Flat float arrays ``(b, r, w, xy)``, checked; zero-weight points dropped. Returns beyond
    ``max_range`` are refused (``beyond="refuse"``) or dropped (``"drop"``)."""
    b, r = _flat("bearings", bearings), _flat("ranges", ranges)
    if b.shape != r.shape:
        raise DataError(f"extract_lines: bearings and ranges must have the same length ({b.size} vs {r.size})")
    w = None
    if intensities is not None:
        w = _flat("intensities", intensities)
        if w.shape != r.shape:
            raise DataError(f"extract_lines: intensities must match ranges in length ({w.size} vs {r.size})")
    if xy is None and _plainly_valid(b, r, w, max_range):
        return b, r, w, None
    return _checked(b, r, w, xy, max_range, beyond)


def _plainly_valid(b: np.ndarray, r: np.ndarray, w, max_range: float) -> bool:
    """True when the input needs neither a message nor a mask: every value within its bounds
    (``0 <= r <= max_range``, ``|b| <= MAX_ANGLE``, ``MIN_WEIGHT <= w <= MAX_INTENSITY``).
    Six reductions; a NaN fails every comparison, so non-finite input takes the full checks
    of :func:`_checked` (which name the problem)."""
    if not r.size:
        return False
    ok = r.min() >= 0 and r.max() <= max_range and b.min() >= -MAX_ANGLE and b.max() <= MAX_ANGLE
    return bool(ok and (w is None or (w.min() >= MIN_WEIGHT and w.max() <= MAX_INTENSITY)))


def _checked(b: np.ndarray, r: np.ndarray, w, xy, max_range: float, beyond: str):
    """The full checks of :func:`_validate`: a one-line :class:`DataError` for bad input, else
    the arrays with the points beyond ``max_range`` (``beyond="drop"``) or of zero weight left
    out."""
    for name, a in (("bearing", b), ("range", r), ("intensity", w)):
        bad = 0 if a is None else a.size - int(np.count_nonzero(np.isfinite(a)))
        if bad:
            raise DataError(f"extract_lines: {bad} non-finite {name} value(s) of {a.size}; "
                            "drop them before extracting lines")
    if r.size and r.min() < 0:
        raise DataError(f"extract_lines: ranges must be >= 0 (smallest {float(r.min()):.6g} m)")
    if b.size and np.abs(b).max() > MAX_ANGLE:
        raise DataError(f"extract_lines: bearings beyond +-{MAX_ANGLE:g} rad (largest |bearing| "
                        f"{float(np.abs(b).max()):.6g}; linegraph.limits.MAX_ANGLE)")
    if w is not None and w.size:
        tiny = (w > 0) & (w < MIN_WEIGHT)
        if not (w.min() >= 0 and w.max() <= MAX_INTENSITY) or tiny.any():
            raise DataError(f"extract_lines: intensities (weights) must be 0 or in [{MIN_WEIGHT:g}, {MAX_INTENSITY:g}]"
                            f" (got {float(w.min()):.6g} .. {float(w.max()):.6g}, {int(tiny.sum())} tiny; "
                            "linegraph.limits.MIN_WEIGHT, MAX_INTENSITY)")
    if xy is not None:
        xy = _validate_xy(xy, b, r)
    keep = None
    if r.size and r.max() > max_range:
        far = int(np.count_nonzero(r > max_range))
        if beyond == "refuse":
            raise DataError(f"extract_lines: {far} range(s) beyond max_range = {max_range:g} m (largest "
                            f"{float(r.max()):.6g} m); a return beyond the sensor's range is corrupt: drop it, or "
                            "pass the sensor's max_range")
        keep = r <= max_range
    if w is not None:
        keep = (w > 0) if keep is None else keep & (w > 0)  # zero weight: no information in a weighted fit
    if keep is not None:
        b, r = b[keep], r[keep]
        w = None if w is None else w[keep]
        xy = None if xy is None else xy[keep]
    return b, r, w, xy


def _validate_xy(xy, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``xy`` as an ``(N, 2)`` float array, checked to be the points ``r (cos b, sin b)``.

    The tolerance (1e-9 relative to the largest range, plus 1e-9 m) admits the rounding of
    either conversion and nothing a different point set could produce."""
    try:
        xy = np.asarray(xy, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"extract_lines: xy must be numeric, got {type(xy).__name__}") from None
    if xy.shape != (r.size, 2):
        raise DataError(f"extract_lines: xy must have shape ({r.size}, 2) like the ranges, got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise DataError("extract_lines: xy has non-finite coordinates")
    if r.size:
        err = np.abs(xy - r[:, None] * np.column_stack([np.cos(b), np.sin(b)])).max()
        if err > 1e-9 * (1.0 + float(r.max())):
            raise DataError(f"extract_lines: xy is not the points given by bearings/ranges (off by up to {err:.3g} m)")
    return xy


def _ping_labels(pings, ranges, max_range: float) -> np.ndarray:
    """``pings`` as a flat integer array, one label per point, checked; the labels of the points
    ``_validate`` keeps (``ranges <= max_range``)."""
    r = _flat("ranges", ranges)
    p = _flat("pings", pings)
    if p.shape != r.shape:
        raise DataError(f"extract_lines: pings must have one label per point ({p.size} vs {r.size})")
    if not (np.all(np.isfinite(p)) and np.all(p == np.round(p))):
        raise DataError("extract_lines: pings must be integer labels (the ping each echo came from)")
    return p[r <= max_range].astype(np.int64)


def _ping_bearings(ping_bearings, ranges, max_range: float) -> np.ndarray:
    """``ping_bearings`` as a flat float array of the points kept within ``max_range``,
    checked: one finite bearing (rad) per point."""
    r = _flat("ranges", ranges)
    b = _flat("ping_bearings", ping_bearings)
    if b.shape != r.shape:
        raise DataError(f"extract_lines: ping_bearings must have one bearing per point ({b.size} vs {r.size})")
    if not np.all(np.isfinite(b)):
        raise DataError("extract_lines: ping_bearings must be finite (the bearing each echo was measured at, rad)")
    return b[r <= max_range].astype(float)


def _run(method: str, bearings, ranges, intensities, xy, params: dict, pings=None, ping_bearings=None):
    """Build the method's parameters, check the input against them, build the points and
    call the method."""
    from linegraph.frontend.fitting import LineParams, make_points

    if method == "msis_hough":
        from linegraph.frontend.msis_hough import MsisHoughParams, msis_hough

        if intensities is not None:
            raise DataError("extract_lines: msis_hough counts every echo the same; pass intensities=None")
        cfg = MsisHoughParams(**params)
        # an MSIS turn's echoes beyond the configured range are left out (documented there)
        b, r, w, xy = _validate(bearings, ranges, None, xy, cfg.max_range, "drop")
        if len(r) < 2:
            return []
        labels = None if pings is None else _ping_labels(pings, ranges, cfg.max_range)
        measured = None if ping_bearings is None else _ping_bearings(ping_bearings, ranges, cfg.max_range)
        if labels is not None or measured is not None:
            # sorted here as make_points would sort, so the labels stay with their points
            order = np.argsort(b, kind="stable")
            b, r = b[order], r[order]
            labels = None if labels is None else labels[order]
            measured = None if measured is None else measured[order]
            xy = None if xy is None else xy[order]
        return msis_hough(make_points(b, r, None, xy), cfg, labels, measured)
    if pings is not None or ping_bearings is not None:
        raise ConfigError(f"extract_lines: pings and ping_bearings are for method='msis_hough', not {method!r}")
    line_params = LineParams(**{k: params.pop(k) for k in list(params) if k in _SHARED})
    b, r, w, xy = _validate(bearings, ranges, intensities, xy, line_params.max_range, "refuse")
    if len(r) < 2:
        return []
    if method == "split_merge":
        from linegraph.frontend.split_merge import split_merge as fn
    elif method == "incremental":
        from linegraph.frontend.incremental import incremental as fn
    else:
        from linegraph.frontend.hough import hough as fn
    return fn(make_points(b, r, w, xy), params=line_params, **params)


def extract_lines(bearings, ranges, intensities=None, method: str = "split_merge", *, xy=None, pings=None,
                  ping_bearings=None, **params) -> list["ExtractedLine"]:
    """Line segments from sonar returns given as flat polar arrays (head frame).

    ``bearings`` (rad, CCW from the boresight) and ``ranges`` (m) have one entry per point,
    any number of points per beam (points of one beam share the exact same bearing value).
    ``intensities``, when given, weight the fits (category c) and pick each beam's peak;
    without them every point counts the same (categories a and b).

    ``xy`` (optional, ``(N, 2)``): the same points in Cartesian coordinates, when the caller
    has them exactly (motion-compensated points, for instance); they are used instead of
    ``r (cos b, sin b)``, whose round trip would re-round every coordinate. They must agree
    with ``bearings``/``ranges`` (to 1e-9 relative), else ``ValueError``.

    ``method``: ``"split_merge"`` (default, fastest and most accurate), ``"incremental"`` or
    ``"hough"`` for multibeam fans; ``"msis_hough"`` for the points of a 360-deg MSIS turn.
    ``params``: for the multibeam methods any :class:`~linegraph.frontend.fitting.LineParams`
    field (``min_points=10`` beams, ``min_length=0.10`` m, ``max_gap=0.10`` m, ``covariance=
    "constant"``, ``sigma_rho``, ``sigma_theta``, ...) or a method's own keyword
    (``split_threshold`` for split and merge; ``line_threshold``, ``max_outliers`` for
    incremental; ``rho_res``, ``theta_res``, ``beta_max``, ``min_votes`` ... for Hough);
    defaults tuned for MB2250-like scans (1 cm bins, 0.18 deg beams, <= 10 m). For
    ``"msis_hough"`` the fields of :class:`~linegraph.frontend.msis_hough.MsisHoughParams`
    (its own ``min_points``, ``min_length``, ``max_gap``, covariance floors...; defaults of the
    marina log's 50-m Miniking), no intensities; ``pings`` (optional, ``(N,)`` integer labels)
    says which ping each echo came from, so that a line's ``n_beams`` counts pings and
    ``min_pings`` can require several (motion-compensated echoes no longer share a bearing);
    ``ping_bearings`` (optional, ``(N,)`` rad) the bearing each echo was measured at, for
    ``min_bearing_span_deg`` (a streak's echoes share one; without it the points' bearings).

    ``max_range`` bounds the data: the multibeam methods refuse returns beyond
    ``LineParams.max_range`` (100 m by default; pass the sensor's), ``"msis_hough"`` leaves out
    the echoes beyond ``MsisHoughParams.max_range`` (its configured range). Either way no
    allocation grows with the data's largest value (the Hough accumulators are sized by the
    range).

    Returns a list of :class:`~linegraph.frontend.fitting.ExtractedLine` (canonical
    ``Segment`` with ``rho >= 0`` in the head frame, 2x2 covariance over ``(rho, theta)``),
    ordered by bearing (``"msis_hough"``: in the order found, strongest first). Empty, too
    small or degenerate input (all points coincident) gives ``[]``. Bad input raises a one-line
    :class:`~linegraph.errors.DataError` (a ``ValueError``; this function does not silently drop
    data): non-finite values, negative ranges or weights, ranges beyond ``max_range``, bearings
    beyond ``MAX_ANGLE`` and weights beyond ``MAX_INTENSITY`` (:mod:`linegraph.limits`); bad
    parameters a :class:`~linegraph.errors.ConfigError` naming them.
    """
    if method not in METHODS:
        raise ConfigError(f"extract_lines: unknown method {method!r}; use one of {METHODS}")
    try:
        return _run(method, bearings, ranges, intensities, xy, dict(params), pings, ping_bearings)
    except TypeError as exc:  # an unknown keyword: say which method rejected it
        if "unexpected keyword" in str(exc):
            raise ConfigError(f"{method}: {exc}") from None
        raise


__all__ = ["extract_lines", "METHODS", "MULTIBEAM_METHODS"]
