"""A real sonar image -> weighted first-return points, with thresholds the image sets itself.

Input is the polar layout of every sonar-image message (``intensity`` of shape
``(bins, beams)``: one row per range bin, values as the sensor gave them: 8- or 16-bit
counts, linear floats or dB), ``ranges`` (m, increasing) and ``bearings`` (rad). Nothing
assumes a full scale: every threshold comes from the image's own statistics, so scaling the
image by any ``c > 0`` (or, for dB images, adding any offset) gives the same points.

A dB image (``scale="db"``) is first turned into power relative to its peak,
``x = 10^((I - max I) / 10)``, so every detector works on power (an offset in dB is a gain).

Detectors (:attr:`ImageChainParams.detector`):

* ``"adaptive"`` (default), on the smoothed image ``s`` (3x3 median + 3x3 Gaussian; 3x1 along
  range for beams coarser than ``smooth_across_deg``, which share no return): per range
  row ``r`` a robust background ``m_r = median s`` and spread ``sigma_r = 1.4826 median |s - m_r|``
  over the pixels of its 4-bin range band (rows, because the gain varies with range),
  and a detection where ``s > m_r + k sigma_r``;
* ``"ca_cfar"``: cell-averaging CFAR along range per beam on the raw power ``x``: ``N`` training
  cells (``train`` each side, beyond ``guard`` guard cells), detection where
  ``x > alpha mean(training)``, ``alpha = N (Pfa^(-1/N) - 1)`` (exponential, square-law noise);
* ``"os_cfar"``: ordered-statistic CFAR: the ``k``-th smallest of the ``N`` training cells
  ``x_(k)`` instead of the mean, ``alpha`` solving (Rohling 1983)
  ``Pfa = prod_{i=0}^{k-1} (N - i) / (N - i + alpha)``; ``k = 3N/4`` by default (a quarter of
  the training cells may hold other targets without masking the cell under test);
* ``"thesis"``: today's chain (:func:`linegraph.frontend.image.extract_points`: a fixed
  threshold at a fraction of full scale), kept for comparison; it assumes a 0..1 image.

Shared by the first three, after detection:

* near-field ringing: the leading run of *band rows* (below) from the first bin is masked;
* seabed band: band rows past it keep only pixels above their own row's ``m_r + k sigma_r``
  (the band's median is its own background, so the seabed drops out and a brighter wall
  standing in it stays); a band row is one whose median lies ``band_k`` noise spreads above
  the image's noise floor, a robust fit over range (the median beam is bright: a band with
  no bearing structure);
* side lobes: a detection must also exceed ``sidelobe`` times the row's strongest pixel within
  ``sidelobe_deg`` (for every detector: CFAR along range cannot see structure along a row);
* quantised images (8- or 16-bit counts, found by :func:`quantum`): the spread is never below
  half a step, else a dark 8-bit image (median and MAD 0) would detect every scattered count;
* fish and other blobs: 8-connected components narrower across bearing than ``blob_size``
  (m) or, up to ``blob_max_width``, deeper in range per beam than ``blob_depth`` (m) are
  removed (a wall is thin in range per beam and long across bearing);
* then, per beam, the first region (:func:`linegraph.frontend.image.first_region_mask`),
  regions of fewer than ``min_region_bins`` or longer than ``max_region`` dropped, and the
  points of categories a/b/c with weight ``w = s - m_r`` (intensity above the background).

Before all of it, an image whose range bins are finer than half of ``range_cell`` (5 cm) is
averaged in power over groups of bins to that cell (:func:`multilook`; the vehicle's frame
path does it), since the windows above count bins.

All of it is vectorised numpy/OpenCV: no Python loop over pixels or beams.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.frontend.image import ScanPoints, extract_points, first_region_mask
from linegraph.frontend.fitting import check_param
from linegraph.limits import MAX_ANGLE, MAX_INTENSITY, MAX_RANGE, check_fields

DETECTORS = ("adaptive", "ca_cfar", "os_cfar", "thesis")
SCALES = ("linear", "db")
_MAD = 1.4826          # Gaussian consistency of the median absolute deviation
_BAND_ROWS = 4         # rows of one range band for its median and MAD (4 cm at 1 cm bins)
_STAT_SAMPLES = 128    # pixels sampled per band (a 1000 x 512 frame: 0.2 ms)
_BAND_PIXELS = 1024    # pixels of a band at least (16 beams: 64 rows, over 4 times a wall's return)


#: bounds of ImageChainParams' numbers (a wrong unit or a typo, beyond them)
_RANGES = {"k": (0.0, 1e3), "smooth_across_deg": (0.0, 360.0), "pfa": (1e-12, 0.5), "train": (1, 1e4),
           "guard": (0, 1e4), "os_rank": (0.0, 1.0), "os_stride": (1, 1e4), "band_k": (0.0, 1e6),
           "seabed_min_width": (0.0, MAX_RANGE), "sidelobe": (0.0, 1.0), "sidelobe_deg": (0.0, 360.0),
           "blob_size": (0.0, MAX_RANGE), "blob_max_width": (0.0, MAX_RANGE), "blob_depth": (0.0, MAX_RANGE),
           "min_region_bins": (0, 1e9), "max_region": (0.0, MAX_RANGE), "min_range": (0.0, MAX_RANGE),
           "thesis_threshold": (-MAX_INTENSITY, MAX_INTENSITY), "range_cell": (0.0, MAX_RANGE)}
_INTEGERS = ("train", "guard", "os_stride", "min_region_bins")


@dataclass(frozen=True)
class ImageChainParams:
    """Settings of :func:`image_points`; every threshold is relative to the image's statistics."""

    #: "adaptive" (robust per-row background), "ca_cfar", "os_cfar", or "thesis" (fixed fraction)
    detector: str = "adaptive"
    #: "linear" (power / intensity, any unit) or "db" (10 log10 of power, turned into power first:
    #: CFAR's alpha holds for power, and weights in dB would flatten the intensity weighting)
    scale: str = "linear"
    #: beams closer than this (deg) are smoothed across too (they oversample a ~1-deg beam: an
    #: MB2250's 0.18 deg); coarser ones along range only (a 3x3 median across 0.7-deg beams moves
    #: an oblique wall's peak by several bins: its range changes r tan(beta) dtheta per beam)
    smooth_across_deg: float = 0.25
    #: detection at background + k spreads. Gaussian noise would give 1e-6 a pixel at k = 4.75
    #: (under one false pixel in a 512 x 1000 frame), but smoothed exponential noise has a heavier
    #: tail: measured on it, 8e-4 at 4.75 and 1e-4 at 6 (~50 pixels a frame, single pixels and
    #: pairs the blob filter and the 2-bin region rule remove)
    k: float = 6.0
    #: CFAR false-alarm probability per cell: 5e5 cells give ~50 raw crossings a frame, nearly
    #: all single cells the blob filter removes
    pfa: float = 1e-4
    #: CFAR training cells on each side of the cell under test (N = 2 train = 32 noise samples)
    train: int = 16
    #: CFAR guard cells on each side: a wall's return is +-2 sigma ~ +-5 cm = +-5 bins wide
    guard: int = 5
    #: OS-CFAR order statistic as a fraction of N (Rohling: 3/4)
    os_rank: float = 0.75
    #: OS-CFAR computes the order statistic every this many bins (< guard, so the cell under test
    #: never enters its own training cells); 1 = exact, 4x slower
    os_stride: int = 4
    #: a row is a band row (ringing, seabed) when its median is this many spreads above the floor
    band_k: float = 4.0
    #: band rows past the ringing are a seabed only in runs at least this long (m): a wall across
    #: a narrow fan is also bright in most beams, but its return is ~10 cm deep
    seabed_min_width: float = 0.3
    #: side lobes: a pixel must exceed this fraction of the row's strongest pixel nearby
    #: (a uniform array's first side lobe is -13 dB in amplitude, -26 dB = 0.0025 in power;
    #: 0.03 leaves 11 dB for the near lobes of shaded arrays)
    sidelobe: float = 0.03
    #: ... within this many degrees of bearing (the lobes of a 1-deg beam decay within ~10 deg)
    sidelobe_deg: float = 10.0
    #: blobs narrower across bearing than this (m) are no wall (fish, speckle clusters): no line
    #: is shorter (LineParams.min_length)
    blob_size: float = 0.10
    #: blobs up to this width (m) whose mean range depth per beam exceeds ``blob_depth`` are removed
    blob_max_width: float = 1.0
    #: mean range depth per beam (m) above which a compact component is a blob: a wall's first
    #: region is ~10 cm even at grazing incidence (METHOD §4.3)
    blob_depth: float = 0.15
    #: first regions shorter than this many bins are left-over speckle (as image.extract_points)
    min_region_bins: int = 2
    #: first regions longer than this (m) are no surface return (saturation, ringing)
    max_region: float = 0.5
    #: ranges below this (m) are ignored (the sensor's minimum range; 0: trust the ringing mask)
    min_range: float = 0.0
    #: the thesis detector's threshold, a fraction of full scale (only for detector="thesis")
    thesis_threshold: float = 0.01
    #: range cell (m) the chain's windows were sized for (the 3-bin smoothing, the 4-bin row
    #: band, 2-bin regions: 5-6-cm bins); an image with bins under half of it is first averaged
    #: in power over whole groups of bins to at least this (multilook), so its windows span the
    #: same metres and its speckle averages as a coarser sonar's does; 0: never
    range_cell: float = 0.05

    def __post_init__(self) -> None:
        check_fields(self, "image_chain", {})  # every float finite, named by its key in a config file
        if self.detector not in DETECTORS:
            raise ConfigError(f"ImageChainParams: detector {self.detector!r} is not one of {DETECTORS}")
        if self.scale not in SCALES:
            raise ConfigError(f"ImageChainParams: scale {self.scale!r} is not one of {SCALES}")
        for name, (lo, hi) in _RANGES.items():
            check_param("ImageChainParams", name, getattr(self, name), lo, hi, integer=name in _INTEGERS)
        if self.detector == "os_cfar" and self.os_stride > 1 and self.os_stride // 2 >= self.guard:
            raise ConfigError(f"ImageChainParams: os_stride {self.os_stride} needs guard > {self.os_stride // 2} "
                              "(the cell under test would enter its own training cells)")


@dataclass(frozen=True)
class ImageStats:
    """What the chain measured on one image (per range row) and which rows it masked."""

    background: np.ndarray    #: ``m_r`` per row (bins,)
    spread: np.ndarray        #: ``sigma_r`` per row (bins,)
    ringing: np.ndarray       #: bool per row: near-field ringing, masked
    seabed: np.ndarray        #: bool per row: a band bright across most beams past the ringing


def checked_image(intensity, ranges, bearings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(intensity float32 (bins, beams), ranges, bearings)``, else a one-line :class:`DataError`."""
    try:
        img = np.asarray(intensity, dtype=np.float32)   # values beyond float32 become inf: refused below
        ranges = np.asarray(ranges, dtype=float)
        bearings = np.asarray(bearings, dtype=float)
    except (TypeError, ValueError):
        raise DataError("image_points: intensity, ranges and bearings must be numeric arrays") from None
    if img.ndim != 2 or ranges.ndim != 1 or bearings.ndim != 1 or img.shape != (ranges.size, bearings.size):
        raise DataError(f"image_points: intensity shape {img.shape} must be (bins, beams) = "
                        f"({ranges.size}, {bearings.size}) for the ranges and bearings given")
    if not (np.isfinite(ranges).all() and np.isfinite(bearings).all()):
        raise DataError("image_points: ranges and bearings must be finite")
    if ranges.size and (ranges[0] <= 0 or ranges[-1] > MAX_RANGE or np.any(np.diff(ranges) <= 0)):
        raise DataError(f"image_points: ranges must increase strictly from > 0 to <= {MAX_RANGE:g} m "
                        "(bin centres; linegraph.limits.MAX_RANGE)")
    db = np.diff(bearings)
    if bearings.size > 1 and not (np.all(db > 0) or np.all(db < 0)):
        raise DataError("image_points: bearings must be strictly monotonic")
    if np.abs(bearings).max(initial=0.0) > MAX_ANGLE:
        raise DataError(f"image_points: bearings beyond +-{MAX_ANGLE:g} rad (linegraph.limits.MAX_ANGLE)")
    lo, hi = (float(img.min()), float(img.max())) if img.size else (0.0, 0.0)   # NaN propagates
    if not (math.isfinite(lo) and math.isfinite(hi)) and np.isnan(np.asarray(intensity, dtype=float)).any():
        bad = int(np.count_nonzero(np.isnan(np.asarray(intensity, dtype=float))))
        raise DataError(f"image_points: intensity has {bad} NaN pixels")
    if not max(-lo, hi) <= MAX_INTENSITY:
        big = float(np.abs(np.asarray(intensity, dtype=float)).max())
        raise DataError(f"image_points: intensity up to {big:.3g}, beyond {MAX_INTENSITY:g} "
                        "(linegraph.limits.MAX_INTENSITY)")
    return np.ascontiguousarray(img), ranges, bearings


def _median3_along_range(img: np.ndarray) -> np.ndarray:
    """3-bin median along range, ``median(a, b, c) = max(min(a, b), min(max(a, b), c))``
    (the ends kept): removes single-pixel salt as the 3x3 median does, without mixing beams."""
    out = img.copy()
    a, b, c = img[:-2], img[1:-1], img[2:]
    out[1:-1] = np.maximum(np.minimum(a, b), np.minimum(np.maximum(a, b), c))
    return out


def smooth(img: np.ndarray, across: bool = True) -> np.ndarray:
    """3x3 median (salt-and-pepper speckle) then 3x3 Gaussian, as the thesis chain; with
    ``across=False`` 3x1 along range only (beams too coarse to share a return)."""
    import cv2

    med = cv2.medianBlur(img, 3) if across else _median3_along_range(img)
    return cv2.GaussianBlur(med, (3, 3) if across else (1, 3), 0, dst=med)   # in place: one image less


def smooths_across(bearings: np.ndarray, p: "ImageChainParams") -> bool:
    """Whether the beams are fine enough (spacing <= ``smooth_across_deg``) to smooth across."""
    if len(bearings) < 2:
        return False
    spacing = abs(float(bearings[-1] - bearings[0])) / (len(bearings) - 1)
    return bool(np.rad2deg(spacing) <= p.smooth_across_deg)


def quantum(img: np.ndarray) -> float:
    """1 when the image holds whole numbers (8- or 16-bit counts: checked on a strided sample),
    else 0: the step below which a quantised image cannot resolve its noise."""
    sample = img[:: max(1, img.shape[0] // 64), :: max(1, img.shape[1] // 64)]
    return 1.0 if sample.size and np.array_equal(sample, np.round(sample)) else 0.0


def row_statistics(sm: np.ndarray, band: int = _BAND_ROWS,
                   quantum_step: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Per row: ``m_r = median s``, ``sigma_r = 1.4826 median |s - m_r|`` over the pixels of
    the row's range band (``band`` rows, more when ``band x beams < 1024``: with few beams a wall
    may fill whole rows, and must stay under half its band; at most 128 evenly strided samples: the median of 128
    is within ~0.1 sigma of the band's), interpolated between band centres.

    The spread is never below half a step ``q / 2`` of a quantised image (``q`` its
    :func:`quantum`), nor 1e-6 of the image's largest magnitude, so thresholds stay above the
    background. Where the noise lies below one count, most pixels read the same count and the
    median absolute deviation is 0, yet the noise still shows as scattered steps of one or
    two: the rounding noise after the 3x3 Gaussian (``0.375 q / sqrt(12)``, the floor this
    replaced) let ``k`` times that, under one count, detect them. On the harbour FLS survey in
    uint8 with no artefacts, 1584 of 2653 first returns lay off the walls; with ``q / 2``, 1 of
    2012 (and at the default artefacts 716 of 1856 -> 120 of 1381).
    """
    import cv2

    bins, beams = sm.shape
    band = max(1, min(max(band, -(-_BAND_PIXELS // max(beams, 1))), bins))   # few beams: taller bands
    step = max(1, (beams * band) // _STAT_SAMPLES)
    nb = bins // band
    head = sm[: nb * band, ::step].reshape(nb, -1) if nb else np.zeros((0, 1), np.float32)
    parts = [head] + ([sm[nb * band:, ::step].reshape(1, -1)] if bins > nb * band else [])
    med, spread, centre = [], [], []
    for k, block in enumerate(parts):     # at most two blocks of rows: the full bands and the rest
        n = block.shape[1]
        m = np.partition(block, n // 2, axis=1)[:, n // 2]
        mad = np.partition(np.abs(block - m[:, None]), n // 2, axis=1)[:, n // 2]
        sp = _MAD * mad.astype(float)
        med.append(m.astype(float))
        spread.append(sp)
        centre.append(np.arange(len(m)) * band + (band - 1) / 2 if k == 0 else [(nb * band + bins - 1) / 2])
    med, spread, centre = np.concatenate(med), np.concatenate(spread), np.concatenate(centre)
    lo, hi = cv2.minMaxLoc(sm)[:2] if sm.size else (0.0, 0.0)   # max |s| in one pass, no copy
    peak = max(-lo, hi)
    floor = max(1e-6 * max(peak, 1e-30), 0.5 * quantum_step)
    rows = np.arange(bins)
    return np.interp(rows, centre, med), np.interp(rows, centre, np.maximum(spread, floor))


def _robust_trends(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Quadratics in ``x`` fitted to each column of ``y`` by least squares, twice: the second
    time on the rows no column puts 3 MADs above its first fit (one-sided: band rows only ever
    lie above the floor). The noise floor's smooth change with range."""
    A = np.stack([np.ones_like(x), x, x * x], axis=1)
    coef = np.linalg.lstsq(A, y, rcond=None)[0]
    res = y - A @ coef
    mad = _MAD * np.median(np.abs(res), axis=0) + 1e-12
    keep = np.all(res < 3.0 * mad, axis=1)
    if keep.sum() >= 4:
        coef = np.linalg.lstsq(A[keep], y[keep], rcond=None)[0]
    return A @ coef


def band_rows(med: np.ndarray, spread: np.ndarray, band_k: float,
              min_rows: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``(ringing, seabed)`` bool per row. A band row has ``m_r - L_r > band_k S_r``, ``L`` and
    ``S`` the robust trends of ``m`` and ``sigma`` over range (:func:`_robust_trends`, on every
    band's centre row, in log where positive: a gain falling exponentially with range is a
    straight line there). Ringing is the leading run of band rows from the first bin, the
    seabed every later run of at least ``min_rows`` band rows (a shorter one is a wall across
    a narrow fan: its return is ~10 cm, a seabed band metres)."""
    n = len(med)
    if n < 8:
        z = np.zeros(n, dtype=bool)
        return z, z
    x = np.linspace(0.0, 1.0, n)
    sub = slice(_BAND_ROWS // 2, None, _BAND_ROWS)
    log_level = bool(med.min() > 0)
    y = np.stack([np.log(med[sub]) if log_level else med[sub], np.log(spread[sub])], axis=1)
    fit = _robust_trends(y, x[sub])
    level = np.interp(x, x[sub], np.exp(fit[:, 0]) if log_level else fit[:, 0])
    noise = np.interp(x, x[sub], np.exp(fit[:, 1]))
    band = (med - level) > band_k * noise
    lead = int(np.argmin(band)) if not band.all() else n   # first non-band row
    ringing = np.zeros(n, dtype=bool)
    ringing[:lead] = True
    seabed = band & ~ringing
    if min_rows > 1 and seabed.any():
        edges = np.flatnonzero(np.diff(np.r_[0, seabed.astype(np.int8), 0]))
        starts, stops = edges[::2], edges[1::2]
        for a, b in zip(starts[stops - starts < min_rows], stops[stops - starts < min_rows]):
            seabed[a:b] = False     # a loop over short runs (a few a frame), not over rows
    return ringing, seabed


def _box_along_range(x: np.ndarray, half: int) -> np.ndarray:
    """``sum_{j=-half}^{half} x[i + j, b]`` (reflected at the ends), a running sum along range."""
    import cv2

    return cv2.boxFilter(x, -1, (1, 2 * half + 1), normalize=False, borderType=cv2.BORDER_REFLECT_101)


def ca_cfar_alpha(n: int, pfa: float) -> float:
    """``alpha = N (Pfa^(-1/N) - 1)``: ``P(x > alpha mean)`` for ``N`` exponential training cells."""
    return n * (pfa ** (-1.0 / n) - 1.0)


@lru_cache(maxsize=32)
def os_cfar_alpha(n: int, k: int, pfa: float) -> float:
    """``alpha`` with ``prod_{i=0}^{k-1} (N - i) / (N - i + alpha) = Pfa`` (decreasing in alpha;
    bisection in log alpha)."""
    i = np.arange(k)

    def log_pfa(a):
        return float(np.sum(np.log(n - i) - np.log(n - i + a)))

    lo, hi = 1e-6, 1e6
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if log_pfa(mid) > math.log(pfa) else (lo, mid)
    return math.sqrt(lo * hi)


def ca_cfar(power: np.ndarray, train: int, guard: int, pfa: float) -> np.ndarray:
    """Cell-averaging CFAR along range (axis 0): ``x > alpha (sum_window - sum_guard) / N``."""
    n = 2 * train
    total = _box_along_range(power, train + guard)
    total -= _box_along_range(power, guard)
    total *= np.float32(ca_cfar_alpha(n, pfa) / n)
    return power > total


def os_cfar(power: np.ndarray, train: int, guard: int, pfa: float, rank: float, stride: int = 1) -> np.ndarray:
    """Ordered-statistic CFAR along range: ``x > alpha x_(k)`` of the ``N = 2 train`` training
    cells; the order statistic is taken every ``stride`` bins (block centres) and repeated."""
    from numpy.lib.stride_tricks import sliding_window_view

    n = 2 * train
    k = min(n, max(1, int(round(rank * n))))
    half = train + guard
    pad = np.pad(power, ((half, half), (0, 0)), mode="reflect")
    win = sliding_window_view(pad, 2 * half + 1, axis=0)            # (bins, beams, 2 half + 1)
    centres = np.arange(0, power.shape[0], stride) + min(stride // 2, power.shape[0] - 1)
    centres = np.minimum(centres, power.shape[0] - 1)
    cells = np.r_[0:train, train + 2 * guard + 1:2 * half + 1]
    tr = win[centres][:, :, cells]                                  # (blocks, beams, N)
    est = np.partition(tr, k - 1, axis=2)[:, :, k - 1]
    est = np.repeat(est, stride, axis=0)[: power.shape[0]]
    return power > os_cfar_alpha(n, k, pfa) * est


def remove_blobs(det: np.ndarray, ranges: np.ndarray, bearings: np.ndarray, p: ImageChainParams) -> np.ndarray:
    """``det`` without its blob components (module doc), in place: across-bearing width ``w``
    (m, at the component's nearest range) below ``blob_size``, or below ``blob_max_width`` with
    a mean range depth per beam ``area dr / beams`` above ``blob_depth``. 8-connected
    components (:func:`_components`); their bounding boxes and areas are measured on the
    detected pixels only (:func:`_component_stats`) and a blob's pixels cleared among them:
    OpenCV's own statistics visit every pixel, background too, and cost as much as the labelling."""
    n, label, row, col = _components(det)
    if n == 0:
        return det
    top, beams, area = _component_stats(label, row, col, n)
    dbear = abs(float(bearings[-1] - bearings[0])) / max(len(bearings) - 1, 1) if len(bearings) > 1 else 1.0
    dr = float(ranges[-1] - ranges[0]) / max(len(ranges) - 1, 1) if len(ranges) > 1 else 1.0
    width = beams * dbear * ranges[top]
    depth = area * dr / beams
    blob = (width < p.blob_size) | ((width < p.blob_max_width) & (depth > p.blob_depth))
    gone = blob[label]
    det[row[gone], col[gone]] = False
    return det


def _components(det: np.ndarray):
    """``(n, label, row, col)``: the ``n`` 8-connected components of ``det`` and, per detected
    pixel, its component (0 .. n-1) and position. Labelled (``cv2.connectedComponents``) on the
    rows holding detections and one empty row after each run of them, which keeps the runs
    apart: the same components as on the whole image, on fewer rows (a third of the bench's
    512-beam frame)."""
    import cv2

    occupied = det.any(axis=1)
    if not occupied.any():
        none = np.zeros(0, dtype=int)
        return 0, none, none, none
    rows = np.flatnonzero(occupied | np.r_[False, occupied[:-1]])
    packed = np.ascontiguousarray(det[rows])
    n, labels = cv2.connectedComponentsWithAlgorithm(packed.view(np.uint8), 8, cv2.CV_32S, cv2.CCL_GRANA)
    at, col = np.divmod(np.flatnonzero(packed), det.shape[1])   # 2-D np.nonzero: 8x slower here
    return n - 1, labels[at, col] - 1, rows[at], col


def _component_stats(label: np.ndarray, row: np.ndarray, col: np.ndarray, n: int):
    """``(top, beams, area)`` of components ``0 .. n-1`` (``cv2.CC_STAT_TOP``, ``_WIDTH``,
    ``_AREA``: nearest row, columns spanned, pixels) from their pixels' labels and positions."""
    area = np.bincount(label, minlength=n)
    top = np.full(n, row.max(initial=0), dtype=row.dtype)
    left = np.full(n, col.max(initial=0), dtype=col.dtype)
    right = np.zeros_like(left)
    np.minimum.at(top, label, row)
    np.minimum.at(left, label, col)
    np.maximum.at(right, label, col)
    return top, right - left + 1, area


def _sidelobe_floor(sm: np.ndarray, bearings: np.ndarray,
                    p: ImageChainParams) -> tuple[np.ndarray, np.ndarray] | None:
    """``(near, widths)``: ``sidelobe`` times the row's strongest pixel nearby, per row and block
    of beams ``(bins, nb)``, and the columns each block holds (``np.repeat(near, widths, axis=1)``
    is the floor per pixel); ``None`` when off.

    "Nearby": ``nb`` blocks of about ``h`` beams (``h`` spanning ``sidelobe_deg``), each pixel
    taking the maximum of its block and the two neighbouring ones (a window of ``h`` to ``3h``
    beams): one ``maximum.reduceat`` pass instead of a sliding maximum over ~100 beams, the
    blocks handed out to columns as a nearest-neighbour resize would (:func:`_block_widths`).
    """
    if p.sidelobe <= 0 or len(bearings) < 2:
        return None
    beams = sm.shape[1]
    dbear = abs(float(bearings[-1] - bearings[0])) / (beams - 1)
    h = int(round(np.deg2rad(p.sidelobe_deg) / max(dbear, 1e-12)))
    if h < 1:
        return None
    nb = max(1, beams // h)
    block = np.maximum.reduceat(sm, -(-np.arange(nb) * beams // nb), axis=1)
    near = block.copy()
    near[:, 1:] = np.maximum(near[:, 1:], block[:, :-1])
    near[:, :-1] = np.maximum(near[:, :-1], block[:, 1:])
    near *= np.float32(p.sidelobe)
    return near, _block_widths(nb, beams)


@lru_cache(maxsize=64)
def _block_widths(nb: int, beams: int) -> np.ndarray:
    """Columns of each of ``nb`` blocks in ``cv2.resize``'s nearest-neighbour stretch of ``nb``
    columns to ``beams`` (its own rounding: the floor the chain has always used), read-only."""
    import cv2

    src = cv2.resize(np.arange(nb, dtype=np.float32)[None, :], (beams, 1), interpolation=cv2.INTER_NEAREST)[0]
    widths = np.bincount(src.astype(np.intp), minlength=nb)
    widths.setflags(write=False)
    return widths


def detect(img: np.ndarray, ranges: np.ndarray, bearings: np.ndarray, p: ImageChainParams):
    """``(detections bool (bins, beams), smoothed image, ImageStats)`` before the first-region rule."""
    if p.scale == "db":   # to power, relative to the peak (an offset in dB is a gain: no effect)
        img = np.power(np.float32(10.0), (img - img.max(initial=0.0)) / np.float32(10.0))
    sm = smooth(img, smooths_across(bearings, p))
    med, spread = row_statistics(sm, quantum_step=quantum(img))
    dr = float(ranges[-1] - ranges[0]) / max(len(ranges) - 1, 1)
    ringing, seabed = band_rows(med, spread, p.band_k, int(np.ceil(p.seabed_min_width / max(dr, 1e-12))))
    row_threshold = (med + p.k * spread).astype(np.float32)
    floor = _sidelobe_floor(sm, bearings, p)
    if p.detector == "adaptive" and floor is None:
        det = sm > row_threshold[:, None]
    elif p.detector == "adaptive":   # one comparison against the larger of the two thresholds
        near, widths = floor
        det = sm > np.repeat(np.maximum(near, row_threshold[:, None]), widths, axis=1)
    else:
        lo = float(img.min())
        power = img - np.float32(lo) if lo < 0 else img   # CFAR needs power >= 0
        if p.detector == "ca_cfar":
            det = ca_cfar(power, p.train, p.guard, p.pfa)
        else:
            det = os_cfar(power, p.train, p.guard, p.pfa, p.os_rank, p.os_stride)
        if seabed.any():
            det[seabed] &= sm[seabed] > row_threshold[seabed, None]
        if floor is not None:
            det &= sm > np.repeat(floor[0], floor[1], axis=1)
    det[ringing] = False
    det[: int(np.searchsorted(ranges, p.min_range))] = False
    det = remove_blobs(det, ranges, bearings, p)
    return det, sm, ImageStats(med, spread, ringing, seabed)


def multilook(intensity, ranges, params: ImageChainParams = ImageChainParams()) -> tuple[np.ndarray, np.ndarray]:
    """``(intensity, ranges)`` with ``f = floor(range_cell / bin)`` consecutive range bins averaged
    into one where ``f >= 2`` (the median bin; a trailing part group dropped), as is otherwise:
    power ``mean(x)`` over the group at the group's mean range; a dB image
    (``scale = "db"``) as ``10 log10 mean(10^(I / 10))``, the same power average in its own unit.
    On an image of 2-cm bins the 3-bin windows of the chain would span 6 cm of speckle, a third
    of what they span at 6 cm: there 70 % of its peaks fell off the walls, 4 % after averaging."""
    img, rr = np.asarray(intensity), np.asarray(ranges, dtype=float)
    if params.range_cell <= 0 or rr.size < 2:
        return img, rr
    f = int(params.range_cell / float(np.median(np.diff(rr))))
    if f < 2 or rr.size < 2 * f:
        return img, rr
    n = rr.size // f * f
    x = img[:n].astype(np.float64)
    if params.scale == "db":
        x = 10.0 ** ((x - np.max(x)) / 10.0)  # relative power: the offset cancels in the chain
    x = x.reshape(n // f, f, -1).mean(axis=1)
    if params.scale == "db":
        x = 10.0 * np.log10(np.maximum(x, 1e-30))
    return x, rr[:n].reshape(n // f, f).mean(axis=1)


def for_bins(params: ImageChainParams, ranges: np.ndarray) -> ImageChainParams:
    """``params`` for range bins of size ``dr`` (the median step) coarser than the 6 cm the
    region sizes were set for: a blob must be deeper than ``max(blob_depth, 2.5 dr)`` (0.15 m
    is 2.5 bins of 6 cm: at 10-cm bins a wall's echo of two bins was taken for a fish) and a
    first region needs ``max(1, min(min_region_bins, round(0.1 m / dr)))`` bins (two 6-cm bins;
    one 10-cm bin is a wall's whole echo). Finer bins keep the settings."""
    if len(ranges) < 2:
        return params
    dr = float(np.median(np.diff(ranges)))
    depth = 2.5 * dr if 2.5 * dr > params.blob_depth * (1 + 1e-9) else params.blob_depth  # not for round-off
    region = max(1, min(params.min_region_bins, int(round(0.1 / dr))))
    if depth == params.blob_depth and region == params.min_region_bins:
        return params
    return replace(params, blob_depth=depth, min_region_bins=region)


def image_points(intensity, ranges, bearings, params: ImageChainParams = ImageChainParams()) -> ScanPoints:
    """Weighted first-return points of a polar sonar image (layout ``(bins, beams)``; module doc).

    Returns :class:`~linegraph.frontend.image.ScanPoints` (``category("a"|"b"|"c")`` for
    :func:`~linegraph.frontend.extract_lines`); its ``intensity`` is the weight ``s - m_r``
    (the smoothed intensity above the row's background) for every detector but ``"thesis"``,
    whose weight is today's smoothed intensity. An image without returns gives no points.
    """
    img, ranges, bearings = checked_image(intensity, ranges, bearings)
    if img.size == 0:
        return _empty()
    params = for_bins(params, ranges)
    if params.detector == "thesis":
        return extract_points(img.T, bearings, ranges, params.thesis_threshold, params.min_range,
                              min_region_bins=params.min_region_bins, max_region=params.max_region)
    import cv2

    det, sm, stats = detect(img, ranges, bearings, params)
    # beams x bins for the first-region rule (cv2.transpose: 10x numpy's strided copy)
    start, stop, has = first_region_mask(cv2.transpose(det.view(np.uint8)), 0)
    has &= (stop - start) >= params.min_region_bins
    length = ranges[np.minimum(stop, len(ranges)) - 1] - ranges[start]
    has &= length <= params.max_region
    beam, k, w, peak = _weighted_points(sm, stats.background, start, stop, has)
    return ScanPoints(bearings[beam], ranges[k], w, beam, k, peak)


def _weighted_points(sm: np.ndarray, background: np.ndarray, start, stop, has):
    """Flat ``(beam, bin)`` of the first regions, weights ``w = s - m_r`` (> 0) and each beam's
    peak (largest weight, first on ties) as indices into them; only the points are read."""
    rows = np.flatnonzero(has)
    lengths = (stop - start)[rows]
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(int)
    beam = np.repeat(rows, lengths)
    k = np.repeat(start[rows] - offsets, lengths) + np.arange(int(lengths.sum()))
    w = np.maximum(sm[k, beam].astype(float) - background[k], 0.0)
    if len(rows) == 0:
        return beam, k, w, np.zeros(0, dtype=int)
    is_max = np.flatnonzero(w == np.repeat(np.maximum.reduceat(w, offsets), lengths))
    b = beam[is_max]                                  # ascending: the first of each beam, no sort
    return beam, k, w, is_max[np.r_[True, b[1:] != b[:-1]]].astype(int)


def image_stats(intensity, ranges, bearings, params: ImageChainParams = ImageChainParams()) -> ImageStats:
    """The per-row background, spread and masked rows :func:`image_points` uses (for figures, tests)."""
    img, ranges, bearings = checked_image(intensity, ranges, bearings)
    return detect(img, ranges, bearings, params)[2]


def _empty() -> ScanPoints:
    z = np.zeros(0)
    zi = np.zeros(0, dtype=int)
    return ScanPoints(z, z, z, zi, zi, zi)
