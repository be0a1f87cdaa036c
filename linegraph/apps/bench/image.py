"""``linegraph bench image``: the adaptive image chain and CFAR against the thesis's fixed
threshold, on simulated MB2250 frames with real images' artefacts, at four intensity scales
and four beam counts; and the chain's speed beside an OpenCV-only chain in the same run.

Frames: poses of the three extraction arenas (:mod:`linegraph.apps.bench.arenas`), each rendered by
:func:`linegraph.frontend.simulate_artefacts.sonar_frame` (``ImageNoise``'s artefacts plus
multiplicative speckle, a gain falling with range, a seabed band, near-field ringing, fish,
side lobes) with 128, 256, 512 and 1024 beams over the 90-deg fan, each published as ``x1``
(float full scale), ``x255`` (8-bit counts), ``x65535`` (16-bit counts) and ``dB``. Every
detector of :class:`~linegraph.frontend.sonar_image.ImageChainParams` runs on the same image;
the thesis detector keeps its 0.01 threshold and the sensor's 0.3 m minimum range (its own
settings), the others get no minimum range (the ringing mask finds the near field).

* **wall points**: a beam whose ray hits a wall with a clean peak above 0.02 (twice the
  thesis threshold, as the extraction bench's visible lines) is a true beam; it is detected
  when the beam's category-a point lies within 2 range bins of the hit;
* **false points**: category-a points farther than 2 bins from their beam's hit (or on a beam
  with none), per frame;
* **lines**: split and merge on category c with :func:`~linegraph.frontend.scan.frame_thresholds`
  measured on the frame's points (beam counts differ), found% and d_h as
  ``linegraph bench extraction`` counts them (its :func:`~linegraph.apps.bench.extraction.match`);
* **speed**: one 512-beam x 1000-bin frame, every chain and an OpenCV-only chain (medianBlur,
  GaussianBlur, a fixed threshold, the first detection per beam) timed in turn, 50 rounds,
  median ms each (and the fastest round), on one core (``cv2.setNumThreads(1)``, ``OMP_NUM_THREADS=1``); the ratio
  to the OpenCV-only chain holds on a busy machine where the milliseconds do not.
"""

from __future__ import annotations

import os
import time

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.apps.bench.arenas import ARENAS, load_arena
from linegraph.apps.bench.extraction import THRESHOLD, Tally, match
from linegraph.frontend import extract_lines
from linegraph.frontend.scan import frame_thresholds
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import visible_lines
from linegraph.frontend.simulate_artefacts import SCALES, sonar_frame, to_scale
from linegraph.frontend.sonar_image import DETECTORS, ImageChainParams, image_points

BEAMS = (128, 256, 512, 1024)
TOLERANCE_BINS = 2      # a wall point is detected within this many range bins of the hit
ROUNDS = 50             # timing rounds (median) of the speed section
TARGET_MS = 5.0         # 20x a 10-Hz sonar's frame time, on one core


def chain_params(detector: str, scale: str) -> ImageChainParams:
    """The bench's settings: defaults; dB images say so; the thesis keeps its minimum range."""
    return ImageChainParams(detector=detector, scale="db" if scale == "dB" else "linear",
                            min_range=MB2250.min_range if detector == "thesis" else 0.0)


def point_scores(frame, pts) -> tuple[int, int, int]:
    """``(true beams, detected true beams, false points)`` of one frame (module doc)."""
    im = frame.image
    amp = MB2250.profile.amplitude(np.rad2deg(np.nan_to_num(im.incidence, nan=90.0)))
    true = (im.hit_segment >= 0) & (amp > 2 * THRESHOLD)
    dr = float(frame.ranges[1] - frame.ranges[0])
    hit_bin = np.round((np.nan_to_num(im.hit_range, nan=-1e9) - frame.ranges[0]) / dr)
    beam, k = pts.beam[pts.peak], pts.bin[pts.peak]
    near = np.abs(k - hit_bin[beam]) <= TOLERANCE_BINS
    got = np.zeros(len(true), dtype=bool)
    got[beam[near]] = True
    return int(true.sum()), int((true & got).sum()), int((~near).sum())


def _lines(pts) -> list:
    b, r, w = pts.category("c")
    if len(b) == 0:
        return []
    params = frame_thresholds(*pts.category("a")[:2]).params()
    return [ln.segment for ln in extract_lines(b, r, w, method="split_merge", **params)]


def _frames(quick: bool):
    """``(segments, pose)``: 1 (quick) or 8 evenly spaced poses of every arena."""
    for arena in ARENAS:
        segments, poses = load_arena(arena)
        for i in np.linspace(0, len(poses) - 1, 1 if quick else 8).astype(int):
            yield segments, poses[i]


def run_accuracy(quick: bool, seed: int) -> dict:
    """Per ``detector / scale / beams``: true, detected, false, frames and the line tally."""
    cells = {}
    for f, (segments, pose) in enumerate(_frames(quick)):
        for n_beams in BEAMS:
            frame = sonar_frame(segments, pose, np.random.default_rng([seed, f, n_beams]), n_beams)
            vis = visible_lines(frame.image, segments, pose, MB2250, THRESHOLD)
            for scale in SCALES:
                img = to_scale(frame.intensity, scale)
                for det in DETECTORS:
                    pts = image_points(img, frame.ranges, frame.bearings, chain_params(det, scale))
                    c = cells.setdefault((det, scale, n_beams), {"true": 0, "detected": 0, "false": 0, "frames": 0,
                                                                "tally": Tally()})
                    t, d, x = point_scores(frame, pts)
                    c["true"] += t
                    c["detected"] += d
                    c["false"] += x
                    c["frames"] += 1
                    match(_lines(pts), vis, c["tally"])
    return cells


def _summary(cells: dict, keep) -> dict:
    """Pooled figures of the cells whose key ``keep`` accepts."""
    sel = [c for k, c in cells.items() if keep(k)]
    true = sum(c["true"] for c in sel)
    frames = sum(c["frames"] for c in sel)
    tally = Tally()
    for c in sel:
        t = c["tally"]
        tally.visible += t.visible
        tally.found += t.found
        tally.segments += t.segments
        tally.d_h += t.d_h
    row = tally.row(0.0)
    return {"frames": frames, "pct_points": 100.0 * sum(c["detected"] for c in sel) / max(true, 1),
            "false_per_frame": sum(c["false"] for c in sel) / max(frames, 1),
            "pct_found": row["pct_found"], "rmse_dh_cm": row["rmse_dh_cm"], "visible": row["visible"]}


def opencv_chain(intensity: np.ndarray, threshold: float) -> np.ndarray:
    """The OpenCV-only baseline: medianBlur, GaussianBlur, a fixed threshold, and the first
    detection per beam (``argmax`` over the transposed mask; -1 where none)."""
    import cv2

    img = np.ascontiguousarray(intensity, dtype=np.float32)
    sm = cv2.GaussianBlur(cv2.medianBlur(img, 3), (3, 3), 0)
    _, mask = cv2.threshold(sm, threshold, 1, cv2.THRESH_BINARY)
    above = cv2.transpose(mask.astype(np.uint8))
    first = np.argmax(above, axis=1)
    return np.where(above[np.arange(len(first)), first] > 0, first, -1)


def run_speed(seed: int) -> dict:
    """ms per 512 x 1000 frame of every chain and the OpenCV-only one, interleaved (module doc)."""
    segments, poses = load_arena(ARENAS[0])
    frame = sonar_frame(segments, poses[0], np.random.default_rng([seed, 99]), 512)
    img = to_scale(frame.intensity, "x1")
    calls = {"OpenCV-only chain": lambda: opencv_chain(img, THRESHOLD)}
    for det in DETECTORS:
        p = chain_params(det, "x1")
        calls[det] = lambda p=p: image_points(img, frame.ranges, frame.bearings, p)
    times = {k: [] for k in calls}
    for f in calls.values():
        f()                                           # first calls (imports, caches) untimed
    for _ in range(ROUNDS):
        for k, f in calls.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    ms = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    best = {k: 1e3 * float(np.min(v)) for k, v in times.items()}
    base = ms["OpenCV-only chain"]
    return {"shape": list(img.shape), "rounds": ROUNDS,
            "rows": {k: {"ms_per_frame": v, "best_ms": best[k], "x_opencv": v / base, "meets_5ms": v <= TARGET_MS}
                     for k, v in ms.items()}}


def _one_core() -> str:
    """Pin OpenCV (and OpenMP, where not yet started) to one core; OpenCV's version."""
    import cv2

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    cv2.setNumThreads(1)
    return cv2.__version__


def run_image(quick: bool = False, seed: int = 0) -> dict:
    """The image-chain benchmark: ``{"accuracy": ..., "by_beams": ..., "cells": ..., "speed": ...}``."""
    opencv = _one_core()
    cells = run_accuracy(quick, seed)
    by_scale = {f"{d} {s}": _summary(cells, lambda k, d=d, s=s: k[0] == d and k[1] == s)
                for d in DETECTORS for s in SCALES}
    by_beams = {f"{d} {n}": _summary(cells, lambda k, d=d, n=n: k[0] == d and k[2] == n)
                for d in DETECTORS for n in BEAMS}
    flat = {f"{k[0]} {k[1]} {k[2]}": _summary(cells, lambda q, k=k: q == k) for k in cells}
    return {"accuracy": by_scale, "by_beams": by_beams, "cells": flat, "speed": run_speed(seed),
            "config": {"quick": quick, "seed": seed, "beams": list(BEAMS), "scales": list(SCALES),
                       "tolerance_bins": TOLERANCE_BINS, "opencv": opencv}}


def _table(rows: dict, first: str) -> list[str]:
    head = f"{first:<22}{'frames':>7}{'wall pts %':>11}{'false/frame':>12}{'lines found %':>14}{'RMSE d_h cm':>12}"
    out = [head, "-" * len(head)]
    for name, r in rows.items():
        out.append(f"{name:<22}{r['frames']:>7d}{r['pct_points']:>11.1f}{r['false_per_frame']:>12.1f}"
                   f"{r['pct_found']:>14.1f}{r['rmse_dh_cm']:>12.2f}")
    return out


def format_image(res: dict) -> str:
    lines = [f"image chain: simulated MB2250 frames with speckle, falling gain, seabed, ringing, fish, side lobes "
             f"(seed {res['config']['seed']}); wall pts = true beams whose first point lies within "
             f"{res['config']['tolerance_bins']} bins of the hit; lines: split & merge c, found = d_h < 0.3 m", ""]
    lines += ["by intensity scale (all beam counts pooled):"] + _table(res["accuracy"], "detector, scale") + [""]
    lines += ["by beam count (all scales pooled):"] + _table(res["by_beams"], "detector, beams") + [""]
    return "\n".join(lines + format_speed(res["speed"]))


def format_speed(sp: dict) -> list[str]:
    """The speed section's table."""
    head = f"{'chain':<22}{'ms/frame':>9}{'best ms':>9}{'x OpenCV':>9}{'<= 5 ms':>8}"
    lines = [f"speed: {sp['shape'][1]} beams x {sp['shape'][0]} bins, one core, median of {sp['rounds']} "
              "interleaved rounds (best: the fastest round, the least disturbed by other jobs); x OpenCV = "
              "ms / the OpenCV-only chain's ms; <= 5 ms judged on the median", head, "-" * len(head)]
    for k, r in sp["rows"].items():
        lines.append(f"{k:<22}{r['ms_per_frame']:>9.2f}{r['best_ms']:>9.2f}{r['x_opencv']:>9.2f}"
                     f"{'yes' if r['meets_5ms'] else 'no':>8}")
    return lines


def main(args) -> int:
    """``linegraph bench image [--quick] [--seed N] [--out DIR] [--speed-only]`` (``--speed-only``:
    the timing section alone, seconds instead of minutes)."""
    seed = int(getattr(args, "seed", 0) or 0)
    if getattr(args, "speed_only", False):
        opencv = _one_core()
        res = {"speed": run_speed(seed), "config": {"seed": seed, "speed_only": True, "opencv": opencv}}
        print("\n".join(format_speed(res["speed"])))
    else:
        res = run_image(quick=bool(getattr(args, "quick", False)), seed=seed)
        print(format_image(res))
    write_figures(getattr(args, "out", None), "image", res)
    return 0
