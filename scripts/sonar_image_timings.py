"""Render times of the simulated sonar images (linegraph.sources.sim.sonar_images) along the harbour
survey: one FLS frame (256 beams x 1000 bins), a 10-minute FLS survey at 5 Hz (3000 frames,
one at a time through ``iter_fls_images``) and a 10-minute MSIS survey at 20 Hz (12000 pings);
then how often a beam that meets a wall has its brightest bin (past the ringing) within 2 bins
of the ray-cast range, by incidence, over 88 frames of one lap.

Times are CPU seconds of this process (``time.process_time``), so a busy machine does not
inflate them (the survey's wall clock is printed too); run it with one BLAS/OpenMP thread for one core's figures:

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD python scripts/sonar_image_timings.py
"""

from __future__ import annotations

import time

import numpy as np

from linegraph.frontend.simulate import cast_rays
from linegraph.geometry import compose
from linegraph.sources.sim.harbour_bag import HarbourBagConfig, _Track
from linegraph.sources.sim.scenario import load_scenario
from linegraph.sources.sim.sonar_images import (FlsImageConfig, MsisImageConfig, fls_frame, fls_geometry, iter_fls_images,
                                        msis_beams)


def main() -> None:
    sc = load_scenario("harbour")
    walls = sc.map.segments
    track = _Track(sc, 2)  # two laps, about 15 minutes: the harbour bag's survey
    mount = HarbourBagConfig.mount
    cfg = FlsImageConfig()
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 600.0, 0.2)
    poses = track.pose(t)
    for p in poses[:20]:  # warm up
        fls_frame(p, walls, cfg, rng)
    per = []
    for p in poses[100:400]:
        t0 = time.process_time()
        fls_frame(p, walls, cfg, rng)
        per.append(time.process_time() - t0)
    print(f"FLS frame {cfg.beams} beams x {cfg.bins} bins: median {1e3 * np.median(per):.1f} ms, "
          f"p95 {1e3 * np.percentile(per, 95):.1f} ms")
    t0, w0 = time.process_time(), time.perf_counter()
    n = sum(1 for _ in iter_fls_images(t, poses, mount, walls, cfg, np.random.default_rng(1)))
    print(f"FLS survey {n} frames (600 s at 5 Hz): {time.process_time() - t0:.1f} s "
          f"(wall clock {time.perf_counter() - w0:.1f} s)")
    tm = np.arange(0.0, 600.0, 0.05)
    heads = np.deg2rad(1.8) * np.arange(len(tm))
    t0 = time.process_time()
    pings, _ = msis_beams(tm, track.pose(tm), heads, mount, walls, MsisImageConfig(), np.random.default_rng(2))
    print(f"MSIS survey {pings.shape[0]} pings x {pings.shape[1]} bins (600 s at 20 Hz): {time.process_time() - t0:.2f} s")
    wall_hits(track, walls, mount)


def wall_hits(track, walls, mount) -> None:
    cfg = FlsImageConfig(scale="float32")
    ranges, bearings = fls_geometry(cfg)
    res = ranges[1] - ranges[0]
    start = np.searchsorted(ranges, cfg.artefacts.ringing_range)
    rng = np.random.default_rng(3)
    beta_all, ok_all = [], []
    for p in track.pose(np.arange(0.0, 440.0, 5.0)):
        head = compose(p, mount)
        img = fls_frame(head, walls, cfg, rng)
        r, _, beta = cast_rays(walls, head[:2], head[2] + bearings, cfg.range_min, cfg.range_max)
        hit = np.isfinite(r)
        k = np.argmax(img[start:], axis=0) + start
        ok_all.append(np.abs(k[hit] - np.round((r[hit] - ranges[0]) / res)) <= 2)
        beta_all.append(np.rad2deg(beta[hit]))
    ok, beta = np.concatenate(ok_all), np.concatenate(beta_all)
    print(f"brightest bin within 2 bins of the wall: {ok.mean():.3f} of {len(ok)} hit beams")
    for lo, hi in ((0, 45), (45, 60), (60, 90)):
        sel = (beta >= lo) & (beta < hi)
        print(f"  incidence {lo}-{hi} deg: {ok[sel].mean():.3f} of {sel.sum()}")


if __name__ == "__main__":
    main()
