"""``linegraph bench attention``: salience-map time next to a SLAM step time, same run.

Salience: one full attentive decision (:func:`linegraph.attention.choose_pan`, policy A2:
local map, the three weights, S_comb, IoLR, S_map, winner-take-all, quantisation) around a
vehicle with 20 segments within ``max_range = 4 m``, at grid spacing 1.0 m and 0.1 m (the
thesis's two figures: 2.0 ms and 6.6 ms), square and spiral grids. The scene is drawn from
``seed``; the first calls warm the grid cache and the scratch buffers and are not timed.

SLAM step: the iSAM2 backend fed the ``loop`` scenario's stream (same seed); the time of
each ``update`` (one keyframe: association, factors, ISAM2 update) over the first scans,
median. The ratio column is the one to read across machines: the salience map should cost
a small fraction of a SLAM step. Target: under 2 ms at 0.1 m.
"""

from __future__ import annotations

import time

import numpy as np

from linegraph.apps.bench import write_figures

THESIS_MS = {1.0: 2.0, 0.1: 6.6}
THESIS_EKF_STEP_MS = 2.5  # the thesis's EKF predict + update, for reference
TARGET_MS_AT_0_1 = 2.0
MAX_RANGE = 4.0
N_SEGMENTS = 20


def random_scene(rng: np.random.Generator, n: int = N_SEGMENTS, max_range: float = MAX_RANGE):
    """A pose and ``n`` map-frame segments (0.5-3 m long) whose midpoints lie within ``0.9 max_range``."""
    pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
    r = 0.9 * max_range * np.sqrt(rng.uniform(0.05, 1.0, n))
    b = rng.uniform(-np.pi, np.pi, n)
    mid = pose[:2] + np.stack([r * np.cos(b), r * np.sin(b)], axis=1)
    a = rng.uniform(-np.pi, np.pi, n)
    half = 0.5 * rng.uniform(0.5, 3.0, n)[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
    return pose, np.stack([mid - half, mid + half], axis=1)


def time_salience(spacing: float, grid: str, repeats: int, seed: int) -> dict:
    """Median / p95 time (ms) of one ``choose_pan`` call; the scene varies across calls."""
    from linegraph.attention import choose_pan, local_map, make_grid

    rng = np.random.default_rng([seed, 7])
    scenes = [random_scene(rng) for _ in range(8)]
    n_local = [len(local_map(p, s, MAX_RANGE)) for p, s in scenes]
    for p, s in scenes:  # warm-up: grid cache, scratch buffers
        choose_pan(p, s, 0.0, "A2", max_range=MAX_RANGE, grid_spacing=spacing, grid=grid)
    times = []
    prev = 0.0
    for i in range(repeats):
        p, s = scenes[i % len(scenes)]
        t0 = time.perf_counter()
        prev = choose_pan(p, s, prev, "A2", max_range=MAX_RANGE, grid_spacing=spacing, grid=grid)
        times.append(time.perf_counter() - t0)
    t = np.array(times) * 1e3
    return {"grid": grid, "spacing_m": spacing, "points": len(make_grid(grid, MAX_RANGE, spacing)),
            "segments_local": int(min(n_local)), "repeats": repeats,
            "median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95)),
            "thesis_ms": THESIS_MS.get(spacing)}


def time_slam_step(n_scans: int, seed: int) -> dict:
    """Median time (ms) of the iSAM2 backend's ``update`` over the first ``n_scans`` keyframes."""
    from linegraph.estimation.backends import make_backend
    from linegraph.sources.sim.scenario import load_scenario, simulate
    from linegraph.apps.pipeline import feed
    from linegraph.stream import LineScan

    sim = simulate(load_scenario("loop"), seed=seed)
    backend = make_backend("isam2")
    times = []
    for ev in sim.events:
        if isinstance(ev, LineScan):
            t0 = time.perf_counter()
            backend.update(ev)
            times.append(time.perf_counter() - t0)
            if len(times) >= n_scans:
                break
        else:
            feed(backend, ev)
    t = np.array(times) * 1e3
    return {"backend": "isam2", "scenario": "loop", "keyframes": len(times),
            "median_ms": float(np.median(t)), "p95_ms": float(np.percentile(t, 95)),
            "thesis_ekf_ms": THESIS_EKF_STEP_MS}


def run_attention_benchmark(quick: bool = False, seed: int = 0) -> dict:
    repeats = 50 if quick else 300
    rows = [time_salience(gs, grid, repeats, seed) for gs in (1.0, 0.1) for grid in ("square", "spiral")]
    slam = time_slam_step(30 if quick else 150, seed)
    for r in rows:
        r["fraction_of_slam_step"] = r["median_ms"] / slam["median_ms"]
    at_01 = [r["median_ms"] for r in rows if r["spacing_m"] == 0.1]
    return {"max_range_m": MAX_RANGE, "segments": N_SEGMENTS, "seed": seed, "quick": quick,
            "salience": rows, "slam_step": slam, "target_ms_at_0.1": TARGET_MS_AT_0_1,
            "target_met": bool(max(at_01) < TARGET_MS_AT_0_1)}


def format_table(res: dict) -> str:
    head = f"{'grid':>7} {'g_s':>5} {'points':>7} | {'median':>9} {'p95':>9} | {'thesis':>7} | {'/ SLAM step':>11}"
    lines = [f"salience map (choose_pan, A2), r_max {res['max_range_m']:g} m, {res['segments']} segments", head, "-" * len(head)]
    for r in res["salience"]:
        thesis = f"{r['thesis_ms']:.1f}ms" if r["thesis_ms"] is not None else "-"
        lines.append(f"{r['grid']:>7} {r['spacing_m']:>4.1f}m {r['points']:>7} | {r['median_ms']:>7.3f}ms {r['p95_ms']:>7.3f}ms | "
                     f"{thesis:>7} | {r['fraction_of_slam_step']:>10.2f}x")
    s = res["slam_step"]
    lines.append("")
    lines.append(f"SLAM step (iSAM2 update, '{s['scenario']}' scenario, first {s['keyframes']} keyframes): "
                 f"median {s['median_ms']:.3f} ms, p95 {s['p95_ms']:.3f} ms  (thesis EKF predict+update: {s['thesis_ekf_ms']:.1f} ms)")
    verdict = "met" if res["target_met"] else "NOT met"
    lines.append(f"target: salience under {res['target_ms_at_0.1']:.1f} ms at g_s = 0.1 m -- {verdict}")
    return "\n".join(lines)


def main(args) -> int:
    res = run_attention_benchmark(quick=bool(args.quick), seed=int(args.seed))
    print(format_table(res))
    write_figures(args.out, "attention", res, indent=2)
    return 0
