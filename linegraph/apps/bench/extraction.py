"""``linegraph bench extraction`` (docs/METHOD.md §6): the three multibeam extractors and two
OpenCV baselines on simulated MB2250 frames of the extraction arenas.

For every pose of the three arenas (:mod:`linegraph.apps.bench.arenas`), simulate an MB2250 image
with all artefacts, process it once into points (shared by every method and timed
separately), then run split and merge, incremental and Hough on categories a, b and c, and in
the same loop the OpenCV baselines on 2 cm Cartesian images of the same scan:

* ``cv2.HoughLinesP``: the plain call on the per-beam peaks (one point per beam, the points
  split and merge splits) rasterised at 2 cm on the fan's grid; the rasterisation is timed
  apart ("raster" in the header), the call is the baseline;
* ``cv2.HoughLinesP, image chain``: the polar first-peak mask remapped to the Cartesian grid
  (a thick mask: every bin of every first region), the call and the conversion of its
  segments, timed together;
* ``cv2 LSD``: ``cv2.createLineSegmentDetector`` on the remapped first-peak intensities.

* **visible** line: a wall hit by >= 10 beams whose clean return exceeds twice the
  threshold, spanning >= 0.25 m (:func:`linegraph.frontend.simulate.visible_lines`, from the
  ray cast);
* **found**: some extracted segment has ``d_h < 0.3`` (25 deg = 1 m) to the visible line and
  overlaps its visible part along the line; its error is that of the best such segment;
* times: before the first frame's timing, every extractor runs once on it untimed per frame
  (the numba kernels compile, or load from numba's cache: a one-off cost, printed apart as
  "first calls"); every timed call runs ``REPEATS`` times per frame and counts its median; a row's
  ``ms_per_frame`` is the median over frames of those (``fps = 1000 / ms_per_frame``), so a
  ratio measured in one run holds on a machine shared with other jobs. They count extraction
  only (points -> lines, raster -> lines, or mask -> Cartesian -> lines); "fps+img" adds the
  shared image processing; "x HLP" is the plain ``cv2.HoughLinesP`` call's time over the
  row's (above 1: faster than it).
"""

from __future__ import annotations

import time

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.apps.bench.arenas import ARENAS, load_arena
from linegraph.apps.bench.matching import FOUND_GATE, Tally, match
from linegraph.frontend import extract_lines
from linegraph.frontend.image import CATEGORIES, extract_points
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import ImageNoise, simulate_image, visible_lines
from linegraph.geometry import Segment

METHODS = ("hough", "incremental", "split_merge")
LABELS = {"hough": "Hough", "incremental": "Incremental", "split_merge": "Split & merge"}
CART_PIXEL = 0.02         # m, Cartesian image for the OpenCV baselines
THRESHOLD = 0.01          # fraction of full scale (docs/METHOD.md §4.3); also the uncertainty benchmark's
REPEATS = 3               # timed runs per call and frame (median): robust to a busy core, 3x the timing work
HLP = "cv2.HoughLinesP"
HLP_CHAIN = "cv2.HoughLinesP, image chain"


def _cv_segments(lines_px, origin, pixel) -> list[Segment]:
    """OpenCV pixel segments ``(x1, y1, x2, y2)`` -> head-frame :class:`Segment`s."""
    out = []
    if lines_px is None:
        return out
    for x1, y1, x2, y2 in np.asarray(lines_px, dtype=float).reshape(-1, 4):
        p0 = (origin[0] + (x1 + 0.5) * pixel, origin[1] + (y1 + 0.5) * pixel)
        p1 = (origin[0] + (x2 + 0.5) * pixel, origin[1] + (y2 + 0.5) * pixel)
        if np.hypot(p1[0] - p0[0], p1[1] - p0[1]) > 1e-6:
            out.append(Segment.from_endpoints(p0, p1))
    return out


def _timed(fn, repeats: int = REPEATS):
    """``(result, seconds)``: ``fn()`` run ``repeats`` times, the median time."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def raster_points(bearings: np.ndarray, ranges: np.ndarray, origin, shape, pixel: float = CART_PIXEL) -> np.ndarray:
    """A ``uint8`` image of ``shape`` (the fan's Cartesian grid of ``polar_to_cartesian``),
    255 at the pixel of every point ``r (cos b, sin b)``: column ``u = floor((x - x0) / pixel)``,
    row ``v = floor((y - y0) / pixel)``; points off the grid are left out."""
    img = np.zeros(shape, dtype=np.uint8)
    u = np.floor((ranges * np.cos(bearings) - origin[0]) / pixel).astype(int)
    v = np.floor((ranges * np.sin(bearings) - origin[1]) / pixel).astype(int)
    on = (u >= 0) & (u < shape[1]) & (v >= 0) & (v < shape[0])
    img[v[on], u[on]] = 255
    return img


def _hough_lines_p(image: np.ndarray):
    """The baseline call: 1 px x 1 deg cells, 15 votes, segments >= 0.2 m, gaps <= 0.1 m."""
    import cv2

    return cv2.HoughLinesP(image, 1, np.pi / 180, 15, minLineLength=int(round(0.2 / CART_PIXEL)),
                           maxLineGap=int(round(0.1 / CART_PIXEL)))


def _opencv_rows(im, pts, vis, tallies: dict, lsd, raster_times: list) -> None:
    """The OpenCV rows of one frame (module doc): the image chain, the plain call, LSD."""
    from linegraph.frontend.image import polar_to_cartesian

    def chain():
        mask = np.zeros(im.intensity.shape, dtype=np.uint8)
        mask[pts.beam, pts.bin] = 255
        cart, origin = polar_to_cartesian(mask, im.bearings, im.ranges, CART_PIXEL)
        return _cv_segments(_hough_lines_p(cart), origin, CART_PIXEL), cart.shape, origin

    (segs, shape, origin), dt = _timed(chain)
    tallies[HLP_CHAIN].add_time(dt)
    match(segs, vis, tallies[HLP_CHAIN])
    b, r, _ = pts.category("a")                    # one point per beam, as split and merge splits
    img, dt = _timed(lambda: raster_points(b, r, origin, shape))
    raster_times.append(dt)
    found, dt = _timed(lambda: _hough_lines_p(img))
    tallies[HLP].add_time(dt)
    match(_cv_segments(found, origin, CART_PIXEL), vis, tallies[HLP])
    if lsd is not None:
        def detect():
            gray = np.zeros(im.intensity.shape, dtype=np.uint8)
            gray[pts.beam, pts.bin] = np.clip(pts.intensity * 255 / 0.65, 0, 255).astype(np.uint8)
            cart, org = polar_to_cartesian(gray, im.bearings, im.ranges, CART_PIXEL, nearest=False)
            return [s for s in _cv_segments(lsd.detect(cart)[0], org, CART_PIXEL) if s.length >= 0.1]

        segs, dt = _timed(detect)
        tallies["cv2 LSD"].add_time(dt)
        match(segs, vis, tallies["cv2 LSD"])


def _first_calls(pts) -> dict:
    """Every multibeam extractor once on every category of ``pts``, timed together: the
    one-off start-up of the compiled kernels (numba compiles them on a fresh cache, else loads
    them from it), kept out of the per-frame times."""
    import linegraph.frontend.kernels as kernels

    t0 = time.perf_counter()
    for m in METHODS:
        for c in CATEGORIES:
            extract_lines(*pts.category(c), method=m)
    ms = 1e3 * (time.perf_counter() - t0)
    return {"first_calls_ms": ms, "jit": "loaded from cache" if kernels.split_merge.stats.cache_hits else "compiled"}


def _frames(stride: int, progress: bool):
    """``(arena, segments, pose)`` of every ``stride``-th pose of every arena."""
    for arena in ARENAS:
        segments, poses = load_arena(arena)
        it = range(0, len(poses), stride)
        if progress:
            from tqdm import tqdm
            it = tqdm(it, desc=arena, leave=False)
        for i in it:
            yield arena, segments, poses[i]


def run_extraction(quick: bool = False, seed: int = 0, stride: int | None = None, progress: bool = False) -> dict:
    """The extraction benchmark; returns ``{"rows": {name: row}, "config": {...}}``."""
    import cv2

    cv2.setNumThreads(1)  # one core: the timings compare single-threaded work
    stride = stride or (50 if quick else 1)
    rng = np.random.default_rng(seed)
    noise = ImageNoise()
    sensor = MB2250
    tallies = {f"{m} {c}": Tally() for m in METHODS for c in CATEGORIES}
    tallies[HLP] = Tally()
    tallies[HLP_CHAIN] = Tally()
    lsd = None
    try:
        lsd = cv2.createLineSegmentDetector()
        tallies["cv2 LSD"] = Tally()
    except (AttributeError, cv2.error):
        pass
    image_times, raster_times, first = [], [], {"first_calls_ms": float("nan"), "jit": "not run"}
    for _, segments, pose in _frames(stride, progress):
        im = simulate_image(segments, pose, sensor, rng, noise)
        vis = visible_lines(im, segments, pose, sensor, THRESHOLD)
        pts, dt = _timed(lambda: extract_points(im.intensity, im.bearings, im.ranges, THRESHOLD, sensor.min_range))
        image_times.append(dt)
        if not raster_times:
            first = _first_calls(pts)
        for m in METHODS:
            for c in CATEGORIES:
                b, r, w = pts.category(c)
                lines, dt = _timed(lambda: extract_lines(b, r, w, method=m))
                tallies[f"{m} {c}"].add_time(dt)
                match([ln.segment for ln in lines], vis, tallies[f"{m} {c}"])
        _opencv_rows(im, pts, vis, tallies, lsd, raster_times)
    image_ms = 1e3 * float(np.median(image_times)) if image_times else float("nan")
    rows = {k: v.row(image_ms) for k, v in tallies.items()}
    return {"rows": rows, "config": {"quick": quick, "seed": seed, "stride": stride, "frames": len(image_times),
                                     "repeats": REPEATS, "image_ms_per_frame": image_ms,
                                     "raster_ms_per_frame": 1e3 * float(np.median(raster_times)) if raster_times else float("nan"),
                                     "found_gate_dh": FOUND_GATE, "cart_pixel_m": CART_PIXEL, **first,
                                     "opencv": cv2.__version__}}


def format_extraction(result: dict) -> str:
    cfg = result["config"]
    rows = result["rows"]
    hp_ms = rows[HLP]["ms_per_frame"]
    head = (f"{'method, category':<30}{'ms':>7}{'x HLP':>7}{'fps':>7}{'fps+img':>8}{'segments':>9}{'found':>7}"
            f"{'visible':>8}{'% found':>8}{'RMSE d_h':>9}{'STD d_h':>8}{'RMSE drho':>10}{'STD drho':>9}"
            f"{'RMSE dth':>9}{'STD dth':>8}")
    lines = [f"line extraction: {cfg['frames']} MB2250 frames over 3 arenas (stride {cfg['stride']}, seed "
             f"{cfg['seed']}); ms = median per frame of the median of {cfg['repeats']} runs; image processing "
             f"{cfg['image_ms_per_frame']:.2f} ms/frame; raster for {HLP} {cfg['raster_ms_per_frame']:.3f} ms/frame "
             f"(not in its row); x HLP = {HLP} ms / row ms; d_h, d_rho in cm (25 deg = 1 m), d_theta in deg; "
             f"found = d_h < {cfg['found_gate_dh']} m and overlapping; first calls of the extractors (numba kernels "
             f"{cfg['jit']}) {cfg['first_calls_ms']:.0f} ms, once, not in the rows", head, "-" * len(head)]
    for name, r in rows.items():
        m, _, c = name.partition(" ")
        label = f"{LABELS[m]} {c}" if m in LABELS else name
        lines.append(f"{label:<30}{r['ms_per_frame']:>7.3f}{hp_ms / r['ms_per_frame']:>7.2f}{r['fps']:>7.0f}"
                     f"{r['fps_with_image']:>8.0f}{r['segments']:>9d}{r['found']:>7d}{r['visible']:>8d}"
                     f"{r['pct_found']:>8.2f}{r['rmse_dh_cm']:>9.2f}{r['std_dh_cm']:>8.2f}{r['rmse_drho_cm']:>10.2f}"
                     f"{r['std_drho_cm']:>9.2f}{r['rmse_dtheta_deg']:>9.3f}{r['std_dtheta_deg']:>8.3f}")
    sm = rows["split_merge c"]
    chain = rows[HLP_CHAIN]["ms_per_frame"] / sm["ms_per_frame"]
    plain = hp_ms / sm["ms_per_frame"]
    thesis = sm["pct_found"] >= 90 and sm["rmse_dh_cm"] < 7.77 and chain >= 1.5
    issue = sm["pct_found"] >= 99 and sm["rmse_dh_cm"] <= 2.0 and plain >= 2.0
    lines += ["", f"split & merge c: found {sm['pct_found']:.1f}%, RMSE d_h {sm['rmse_dh_cm']:.2f} cm, "
              f"{sm['ms_per_frame']:.3f} ms/frame: {plain:.2f}x faster than the plain {HLP} call on the same "
              f"points ({hp_ms:.3f} ms), {chain:.2f}x faster than the image chain",
              f"targets, thesis (found >= 90%, RMSE d_h < 7.77 cm, >= 1.5x the image chain): "
              f"{'MET' if thesis else 'NOT MET'}",
              f"targets, plain call (found >= 99%, RMSE d_h <= 2 cm, >= 2x the plain {HLP} call): "
              f"{'MET' if issue else 'NOT MET'}"]
    return "\n".join(lines)


def main(args) -> int:
    """``linegraph bench extraction [--quick] [--seed N] [--out DIR]``."""
    res = run_extraction(quick=bool(getattr(args, "quick", False)), seed=int(getattr(args, "seed", 0) or 0),
                         progress=not getattr(args, "quick", False))
    print(format_extraction(res))
    from linegraph.apps.bench.scan_kinds import FRAMES, QUICK_FRAMES, format_kinds, run_kinds

    quick = bool(getattr(args, "quick", False))
    n = QUICK_FRAMES if quick else FRAMES
    res["kinds"] = run_kinds(n, seed=int(getattr(args, "seed", 0) or 0))
    print(f"\nkinds of scans (linegraph.apps.bench.scan_kinds), {n} frames each; 'auto': thresholds measured on "
          "each frame (frame_thresholds)")
    print(format_kinds(res["kinds"]))
    write_figures(getattr(args, "out", None), "extraction", res)
    return 0
