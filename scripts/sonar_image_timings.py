"""Render times of the simulated sonar images (linegraph.sim.sonar_images) along the harbour
survey: one FLS frame (256 beams x 1000 bins), a 10-minute FLS survey at 5 Hz (3000 frames,
one at a time through ``iter_fls_images``) and a 10-minute MSIS survey at 20 Hz (12000 pings).

Times are CPU seconds of this process (``time.process_time``), so a busy machine does not
inflate them (the survey's wall clock is printed too); run it with one BLAS/OpenMP thread for one core's figures:

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 PYTHONPATH=$PWD python scripts/sonar_image_timings.py
"""

from __future__ import annotations

import time

import numpy as np

from linegraph.sim.harbour_bag import HarbourBagConfig, _Track
from linegraph.sim.scenario import load_scenario
from linegraph.sim.sonar_images import FlsImageConfig, MsisImageConfig, fls_frame, iter_fls_images, msis_beams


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


if __name__ == "__main__":
    main()
