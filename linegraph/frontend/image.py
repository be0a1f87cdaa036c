"""Polar sonar image -> points ``(bearing, range, intensity)`` (docs/METHOD.md §4.3), three categories.

Pipeline, all on the polar image (beams x bins) directly:

1. 3x3 median filter (``cv2.medianBlur``): removes salt-and-pepper speckle, which a Gaussian
   alone would only spread into 3x3 blobs above threshold;
2. 3x3 Gaussian smoothing (``cv2.GaussianBlur``);
3. threshold at ``threshold`` (fraction of full scale, default 0.01) and ignore ranges below
   the sensor's minimum range;
4. per beam, keep only the *first* region above threshold and drop everything behind it
   (ghosts / multipath returns arrive later than the true first surface).

Point categories (docs/METHOD.md §4.4): **a** one point per beam, the maximum of the first region;
**b** every bin of the first region; **c** as b with the smoothed intensity as weight.
Bearings are head-frame radians, ranges metres (bin centres).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.frontend.fitting import check_param
from linegraph.limits import MAX_ANGLE, MAX_CARTESIAN_PIXELS, MAX_INTENSITY, MAX_RANGE

CATEGORIES = ("a", "b", "c")


@dataclass
class ScanPoints:
    """Points of one image. ``bearing, range, intensity, beam`` hold every first-region bin
    (categories b/c, sorted by beam then range); ``bin`` is each point's range-bin index;
    ``peak`` indexes the per-beam maxima (category a) into those arrays."""

    bearing: np.ndarray
    range: np.ndarray
    intensity: np.ndarray
    beam: np.ndarray
    bin: np.ndarray
    peak: np.ndarray

    def category(self, cat: str):
        """``(bearings, ranges, intensities_or_None)`` for ``extract_lines``.

        a: peaks, no weights; b: all region points, no weights; c: all points, weighted.
        """
        if cat == "a":
            return self.bearing[self.peak], self.range[self.peak], None
        if cat == "b":
            return self.bearing, self.range, None
        if cat == "c":
            return self.bearing, self.range, self.intensity
        raise ConfigError(f"ScanPoints.category: unknown point category {cat!r}; use one of {CATEGORIES}")

    def __len__(self) -> int:
        return len(self.range)


def smooth(intensity: np.ndarray, median: bool = True, gaussian: bool = True) -> np.ndarray:
    """Median 3x3 (optional) then Gaussian 3x3 (optional) of a float image (float32)."""
    import cv2  # local: keep the package import cheap

    img = np.ascontiguousarray(intensity, dtype=np.float32)
    if median:
        img = cv2.medianBlur(img, 3)
    return cv2.GaussianBlur(img, (3, 3), 0) if gaussian else img


def first_region_mask(smoothed: np.ndarray, threshold: float, min_bin: int = 0, window: int = 64):
    """Per beam, the first run of bins above ``threshold`` at or after ``min_bin``.

    Returns ``(start, stop, has)``: ``[start, stop)`` bin range per beam and whether the
    beam has a return at all. Vectorised: ``argmax`` over boolean rows finds the first True;
    the end is searched in a ``window`` of bins after the start (a gather of beams x window
    instead of another full-image pass), falling back to the whole row for longer regions.
    """
    above = smoothed > threshold
    if min_bin > 0:
        above[:, :min_bin] = False
    n_beams, n_bins = above.shape
    start = np.argmax(above, axis=1)
    rows = np.arange(n_beams)
    has = above[rows, start]
    cols = start[:, None] + np.arange(window)[None, :]
    flat = rows[:, None] * n_bins + np.minimum(cols, n_bins - 1)   # one flat index: 2x a 2-D gather
    sub = ~above.ravel()[flat] | (cols >= n_bins)
    found = sub.any(axis=1)
    stop = np.where(found, start + np.argmax(sub, axis=1), n_bins)
    for i in np.flatnonzero(~found & has):  # rare: a region longer than the window
        rest = np.flatnonzero(~above[i, start[i]:])
        stop[i] = start[i] + rest[0] if len(rest) else n_bins
    return start, stop, has


def _region_points(smoothed: np.ndarray, start, stop, has):
    """Flat (beam, bin) indices of the first regions, their intensities and per-beam peaks."""
    rows = np.flatnonzero(has)
    lengths = (stop - start)[rows]
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    beam = np.repeat(rows, lengths)
    k = np.repeat(start[rows] - offsets, lengths) + np.arange(int(lengths.sum()))
    inten = smoothed[beam, k]
    if len(rows) == 0:
        return beam, k, inten, np.zeros(0, dtype=int)
    gmax = np.maximum.reduceat(inten, offsets)
    is_max = np.flatnonzero(inten == np.repeat(gmax, lengths))
    _, first = np.unique(beam[is_max], return_index=True)
    return beam, k, inten, is_max[first]


def extract_points(intensity: np.ndarray, bearings: np.ndarray, ranges: np.ndarray, threshold: float = 0.01,
                   min_range: float = 0.0, median: bool = True, min_region_bins: int = 2,
                   gaussian: bool = True, max_region: float | None = 0.5) -> ScanPoints:
    """Image processing of docs/METHOD.md §4.3: smoothed, thresholded first-peak points of every beam.

    ``min_region_bins`` drops first regions shorter than that many bins (left-over speckle;
    a wall return is several bins long since sigma >= 2 cm). ``median`` / ``gaussian`` switch
    the filters off (line-space images of docs/METHOD.md §4.2 are counts and must not be smoothed).
    ``max_region`` (m): a first region longer than this is no surface return (saturation,
    near-field ringing; a wall's peak region is ~10 cm even at grazing incidence) and its beam
    is dropped; ``None`` keeps it.
    """
    intensity, bearings, ranges = _checked_image(intensity, bearings, ranges)
    check_param("extract_points", "threshold", threshold, -MAX_INTENSITY, MAX_INTENSITY)
    check_param("extract_points", "min_range", min_range, -MAX_RANGE, MAX_RANGE)
    check_param("extract_points", "min_region_bins", min_region_bins, 0, 1e9, integer=True)
    if max_region is not None:
        check_param("extract_points", "max_region", max_region, 0.0, MAX_RANGE, open_lo=True)
    if not np.isfinite(intensity).all():  # treat corrupt pixels as no return (cheap check first)
        intensity = np.nan_to_num(intensity, nan=0.0, posinf=0.0, neginf=0.0)
    sm = smooth(intensity, median=median, gaussian=gaussian)
    min_bin = int(np.searchsorted(ranges, min_range))
    start, stop, has = first_region_mask(sm, threshold, min_bin)
    has &= (stop - start) >= min_region_bins
    if max_region is not None and len(ranges) > 1:
        has &= (stop - start) * (ranges[1] - ranges[0]) <= max_region
    beam, k, inten, peak = _region_points(sm, start, stop, has)
    return ScanPoints(bearings[beam], ranges[k], inten.astype(float), beam, k, peak.astype(int))


def _checked_image(intensity, bearings, ranges):
    """The image (numeric, beams x bins, any dtype cv2 takes as float32) and its axes (finite;
    ranges non-negative and increasing, as bins are), else a one-line :class:`DataError`."""
    intensity = np.asarray(intensity)
    if intensity.dtype.kind not in "uif":
        raise DataError(f"extract_points: intensity must be a numeric image, got dtype {intensity.dtype}")
    try:
        bearings = np.asarray(bearings, dtype=float)
        ranges = np.asarray(ranges, dtype=float)
    except (TypeError, ValueError):
        raise DataError("extract_points: bearings and ranges must be numeric") from None
    if bearings.ndim != 1 or ranges.ndim != 1 or intensity.shape != (len(bearings), len(ranges)):
        raise DataError(f"extract_points: image shape {intensity.shape} does not match {bearings.size} beams x "
                        f"{ranges.size} bins")
    if not (np.all(np.isfinite(bearings)) and np.all(np.isfinite(ranges))):
        raise DataError("extract_points: bearings and ranges must be finite")
    if ranges.size and (ranges[0] < 0 or np.any(np.diff(ranges) <= 0) or ranges[-1] > MAX_RANGE):
        raise DataError(f"extract_points: ranges must increase from >= 0 to <= {MAX_RANGE:g} m (bin centres; "
                        "linegraph.limits.MAX_RANGE)")
    if np.abs(bearings).max(initial=0.0) > MAX_ANGLE:
        raise DataError(f"extract_points: bearings beyond +-{MAX_ANGLE:g} rad (linegraph.limits.MAX_ANGLE)")
    if intensity.dtype.itemsize > 4 and intensity.size:
        # values beyond float32 become inf in the filters (and garbage weights downstream)
        big = float(np.nanmax(np.abs(np.where(np.isfinite(intensity), intensity, 0))))
        if big > MAX_INTENSITY:
            raise DataError(f"extract_points: intensity up to {big:.3g}, beyond {MAX_INTENSITY:g} "
                            "(linegraph.limits.MAX_INTENSITY)")
    return intensity, bearings, ranges


@lru_cache(maxsize=8)
def _cartesian_maps(b0: float, db: float, n_beams: int, r0: float, dr: float, n_bins: int, pixel: float):
    r_max = r0 + dr * n_bins
    half_fov = max(abs(b0), abs(b0 + db * (n_beams - 1)))
    x_min = min(0.0, r_max * np.cos(half_fov)) if half_fov > np.pi / 2 else 0.0
    y_max = r_max * (np.sin(half_fov) if half_fov < np.pi / 2 else 1.0)
    width = int(np.ceil((r_max - x_min) / pixel))
    height = int(np.ceil(2 * y_max / pixel))
    if width * height > MAX_CARTESIAN_PIXELS:
        raise DataError(f"polar_to_cartesian: a {width} x {height} image ({r_max:.6g} m at {pixel:g} m pixels) exceeds "
                        f"{MAX_CARTESIAN_PIXELS} pixels; use coarser pixels (linegraph.limits.MAX_CARTESIAN_PIXELS)")
    u = (np.arange(width) + 0.5) * pixel + x_min
    v = (np.arange(height) + 0.5) * pixel - y_max
    X, Y = np.meshgrid(u, v)
    R = np.hypot(X, Y)
    Bm = np.arctan2(Y, X)
    map_x = ((R - r0) / dr).astype(np.float32)          # source column = range bin
    map_y = ((Bm - b0) / db).astype(np.float32)         # source row = beam index
    outside = (map_y < -0.5) | (map_y > n_beams - 0.5) | (map_x < -0.5) | (map_x > n_bins - 0.5)
    map_x[outside] = -10.0
    map_y[outside] = -10.0
    return map_x, map_y, x_min, -y_max


def polar_to_cartesian(image: np.ndarray, bearings, ranges, pixel: float = 0.02, nearest: bool = True):
    """Resample a polar image onto a Cartesian grid (head frame) with ``cv2.remap``.

    Column ``u`` is ``x = x0 + (u + 0.5) pixel`` (forward), row ``v`` is
    ``y = y0 + (v + 0.5) pixel`` (left). Bearings must be evenly spaced. Returns
    ``(cartesian_image, (x0, y0))``. The remap tables are cached per geometry.
    """
    import cv2

    image, bearings, ranges = _checked_image(image, bearings, ranges)
    if len(bearings) < 2 or len(ranges) < 2:
        raise DataError("polar_to_cartesian: needs at least 2 beams and 2 range bins")
    check_param("polar_to_cartesian", "pixel", pixel, 0.0, MAX_RANGE, open_lo=True)
    db = float(bearings[1] - bearings[0])
    dr = float(ranges[1] - ranges[0])
    mx, my, x0, y0 = _cartesian_maps(float(bearings[0]), db, len(bearings), float(ranges[0]), dr, len(ranges), pixel)
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    out = cv2.remap(np.ascontiguousarray(image), mx, my, interp, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out, (x0, y0)
