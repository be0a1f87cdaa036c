"""``linegraph bench extraction`` (docs/METHOD.md §6): the three multibeam extractors and two
OpenCV baselines on simulated MB2250 frames of the extraction arenas.

For every pose of the three arenas (:mod:`linegraph.bench.arenas`), simulate an MB2250 image
with all artefacts, process it once into points (shared by every method and timed
separately), then run split and merge, incremental and Hough on categories a, b and c, and in
the same loop the OpenCV baselines on the Cartesian image of the same scan:
``cv2.HoughLinesP`` on the first-peak mask and ``cv2.createLineSegmentDetector`` on the
first-peak intensities, both resampled to 2 cm pixels.

* **visible** line: a wall hit by >= 10 beams whose clean return exceeds twice the
  threshold, spanning >= 0.25 m (:func:`linegraph.frontend.simulate.visible_lines`, from the
  ray cast);
* **found**: some extracted segment has ``d_h < 0.3`` (25 deg = 1 m) to the visible line and
  overlaps its visible part along the line; its error is that of the best such segment;
* frames per second count extraction only (points -> lines, or mask -> Cartesian -> lines for
  the baselines); "fps+img" adds the shared image processing.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from linegraph.bench.arenas import ARENAS, load_arena
from linegraph.frontend import extract_lines
from linegraph.frontend.image import CATEGORIES, extract_points, polar_to_cartesian
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import ImageNoise, simulate_image, visible_lines
from linegraph.frontend.uncertainty import H_EXTRACTION
from linegraph.geometry import Segment, angle_diff, line_distance
from linegraph.outdir import atomic_write_text

METHODS = ("hough", "incremental", "split_merge")
LABELS = {"hough": "Hough", "incremental": "Incremental", "split_merge": "Split & merge"}
FOUND_GATE = 0.3          # d_h (m, 25 deg = 1 m)
CART_PIXEL = 0.02         # m, Cartesian image for the OpenCV baselines
THRESHOLD = 0.01          # fraction of full scale (docs/METHOD.md §4.3); also the uncertainty benchmark's


@dataclass
class Tally:
    """Accumulates one row of the extraction table."""

    segments: int = 0
    found: int = 0
    visible: int = 0
    frames: int = 0
    seconds: float = 0.0
    d_h: list = field(default_factory=list)
    d_rho: list = field(default_factory=list)
    d_theta: list = field(default_factory=list)

    def row(self, image_seconds: float) -> dict:
        def rmse(v):
            return float(np.sqrt(np.mean(np.square(v)))) if len(v) else float("nan")

        def std(v):
            return float(np.std(v)) if len(v) else float("nan")

        return {"frames": self.frames, "segments": self.segments, "visible": self.visible, "found": self.found,
                "pct_found": 100.0 * self.found / max(self.visible, 1),
                "rmse_dh_cm": 100 * rmse(self.d_h), "std_dh_cm": 100 * std(self.d_h),
                "rmse_drho_cm": 100 * rmse(self.d_rho), "std_drho_cm": 100 * std(self.d_rho),
                "rmse_dtheta_deg": rmse(self.d_theta), "std_dtheta_deg": std(self.d_theta),
                "ms_per_frame": 1e3 * self.seconds / max(self.frames, 1),
                "fps": self.frames / self.seconds if self.seconds > 0 else float("nan"),
                "fps_with_image": self.frames / (self.seconds + image_seconds) if self.seconds > 0 else float("nan")}


def match(extracted: list[Segment], visible, tally: Tally) -> None:
    """Count found visible lines and record the best match's errors (see module doc)."""
    tally.segments += len(extracted)
    tally.visible += len(visible)
    if not extracted or not visible:
        return
    E = np.array([[s.rho, s.theta] for s in extracted])
    for v in visible:
        d = line_distance(E, np.array([v.segment.rho, v.segment.theta]), h=H_EXTRACTION)
        lo, hi = v.segment.interval()
        t = np.array([-np.sin(v.segment.theta), np.cos(v.segment.theta)])
        best = None
        for i in np.argsort(d):
            if d[i] >= FOUND_GATE:
                break
            s = extracted[i].endpoints() @ t
            if min(hi, s.max()) - max(lo, s.min()) > 0:
                best = i
                break
        if best is None:
            continue
        tally.found += 1
        tally.d_h.append(float(d[best]))
        e = extracted[best]
        # compare in the truth's form (canonical forms agree except for lines through the sensor)
        flip = abs(angle_diff(e.theta, v.segment.theta)) > np.pi / 2
        rho_e, th_e = (-e.rho, e.theta + np.pi) if flip else (e.rho, e.theta)
        tally.d_rho.append(float(rho_e - v.segment.rho))
        tally.d_theta.append(float(np.rad2deg(angle_diff(th_e, v.segment.theta))))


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


def run_extraction(quick: bool = False, seed: int = 0, stride: int | None = None, progress: bool = False) -> dict:
    """The extraction benchmark; returns ``{"rows": {name: row}, "config": {...}}``."""
    import cv2

    cv2.setNumThreads(1)  # one core: the timings compare single-threaded work
    stride = stride or (50 if quick else 1)
    rng = np.random.default_rng(seed)
    noise = ImageNoise()
    sensor = MB2250
    tallies = {f"{m} {c}": Tally() for m in METHODS for c in CATEGORIES}
    tallies["cv2.HoughLinesP"] = Tally()
    lsd = None
    try:
        lsd = cv2.createLineSegmentDetector()
        tallies["cv2 LSD"] = Tally()
    except (AttributeError, cv2.error):
        pass
    image_seconds = 0.0
    n_frames = 0
    for arena in ARENAS:
        segments, poses = load_arena(arena)
        it = range(0, len(poses), stride)
        if progress:
            from tqdm import tqdm
            it = tqdm(it, desc=arena, leave=False)
        for i in it:
            pose = poses[i]
            im = simulate_image(segments, pose, sensor, rng, noise)
            vis = visible_lines(im, segments, pose, sensor, THRESHOLD)
            t0 = time.perf_counter()
            pts = extract_points(im.intensity, im.bearings, im.ranges, THRESHOLD, sensor.min_range)
            image_seconds += time.perf_counter() - t0
            n_frames += 1
            for m in METHODS:
                for c in CATEGORIES:
                    b, r, w = pts.category(c)
                    t0 = time.perf_counter()
                    lines = extract_lines(b, r, w, method=m)
                    tl = tallies[f"{m} {c}"]
                    tl.seconds += time.perf_counter() - t0
                    tl.frames += 1
                    match([ln.segment for ln in lines], vis, tl)
            # baselines: Cartesian image of the same first-peak points
            t0 = time.perf_counter()
            mask = np.zeros(im.intensity.shape, dtype=np.uint8)
            mask[pts.beam, pts.bin] = 255
            cart, origin = polar_to_cartesian(mask, im.bearings, im.ranges, CART_PIXEL)
            hl = cv2.HoughLinesP(cart, 1, np.pi / 180, 15, minLineLength=int(round(0.2 / CART_PIXEL)),
                                 maxLineGap=int(round(0.1 / CART_PIXEL)))
            segs = _cv_segments(hl, origin, CART_PIXEL)
            tl = tallies["cv2.HoughLinesP"]
            tl.seconds += time.perf_counter() - t0
            tl.frames += 1
            match(segs, vis, tl)
            if lsd is not None:
                t0 = time.perf_counter()
                gray = np.zeros(im.intensity.shape, dtype=np.uint8)
                gray[pts.beam, pts.bin] = np.clip(pts.intensity * 255 / 0.65, 0, 255).astype(np.uint8)
                cart, origin = polar_to_cartesian(gray, im.bearings, im.ranges, CART_PIXEL, nearest=False)
                found = lsd.detect(cart)[0]
                segs = [s for s in _cv_segments(found, origin, CART_PIXEL) if s.length >= 0.1]
                tl = tallies["cv2 LSD"]
                tl.seconds += time.perf_counter() - t0
                tl.frames += 1
                match(segs, vis, tl)
    rows = {k: v.row(image_seconds) for k, v in tallies.items()}
    return {"rows": rows, "config": {"quick": quick, "seed": seed, "stride": stride, "frames": n_frames,
                                     "image_ms_per_frame": 1e3 * image_seconds / max(n_frames, 1),
                                     "found_gate_dh": FOUND_GATE, "cart_pixel_m": CART_PIXEL,
                                     "opencv": cv2.__version__}}


def format_extraction(result: dict) -> str:
    cfg = result["config"]
    head = (f"{'method, category':<22}{'fps':>8}{'fps+img':>9}{'segments':>10}{'found':>8}{'visible':>9}"
            f"{'% found':>9}{'RMSE d_h':>10}{'STD d_h':>9}{'RMSE drho':>11}{'STD drho':>10}"
            f"{'RMSE dth':>10}{'STD dth':>9}")
    lines = [f"line extraction: {cfg['frames']} MB2250 frames over 3 arenas (stride {cfg['stride']}, seed "
             f"{cfg['seed']}); image processing {cfg['image_ms_per_frame']:.2f} ms/frame; d_h, d_rho in cm "
             f"(25 deg = 1 m), d_theta in deg; found = d_h < {cfg['found_gate_dh']} m and overlapping", head,
             "-" * len(head)]
    for name, r in result["rows"].items():
        m, _, c = name.partition(" ")
        label = f"{LABELS.get(m, m)} {c}".strip() if m in LABELS else name
        lines.append(f"{label:<22}{r['fps']:>8.0f}{r['fps_with_image']:>9.0f}{r['segments']:>10d}{r['found']:>8d}"
                     f"{r['visible']:>9d}{r['pct_found']:>9.2f}{r['rmse_dh_cm']:>10.2f}{r['std_dh_cm']:>9.2f}"
                     f"{r['rmse_drho_cm']:>11.2f}{r['std_drho_cm']:>10.2f}{r['rmse_dtheta_deg']:>10.3f}"
                     f"{r['std_dtheta_deg']:>9.3f}")
    sm, hp = result["rows"]["split_merge c"], result["rows"]["cv2.HoughLinesP"]
    speed = hp["ms_per_frame"] / sm["ms_per_frame"]
    speed_img = (hp["ms_per_frame"] + cfg["image_ms_per_frame"]) / (sm["ms_per_frame"] + cfg["image_ms_per_frame"])
    ok = sm["pct_found"] >= 90 and sm["rmse_dh_cm"] < 7.77 and speed >= 1.5
    lines.append("")
    lines.append(f"targets, split & merge c: found {sm['pct_found']:.1f}% (>= 90), RMSE d_h {sm['rmse_dh_cm']:.2f} cm "
                 f"(< 7.77), {speed:.2f}x faster than HoughLinesP per frame (>= 1.5; {speed_img:.2f}x including "
                 f"the shared image processing): {'MET' if ok else 'NOT MET'}")
    return "\n".join(lines)


def main(args) -> int:
    """``linegraph bench extraction [--quick] [--seed N] [--out DIR]``."""
    res = run_extraction(quick=bool(getattr(args, "quick", False)), seed=int(getattr(args, "seed", 0) or 0),
                         progress=not getattr(args, "quick", False))
    print(format_extraction(res))
    out = getattr(args, "out", None)
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        atomic_write_text(Path(out) / "bench_extraction.json", json.dumps(res, indent=1))
        print(f"wrote {Path(out) / 'bench_extraction.json'}")
    return 0
