"""``linegraph bench scaling``: iSAM2 step time along long surveys, beside batch LM on the same graph.

A survey along a quay lined with pier fingers (:mod:`linegraph.sim.survey`: kilometres,
hundreds to thousands of walls, a forward 130 deg sonar) is fed to the iSAM2 backend, with and
without a compass. Around each checkpoint of N keyframes the per-keyframe update time
(association + factor construction + ``ISAM2.update`` + what association reads back) is
summarised by the median and 95th percentile over the last ``window`` keyframes, beside the
number of landmarks then (CPU time of the process, so a machine shared with other jobs does
not spread it; the wall-clock median is kept beside it); at N itself Levenberg-Marquardt
re-solves the graph iSAM2 holds from iSAM2's estimate (warm: what a batch system pays per
keyframe at best; its CPU time too), and both
solutions are scored against the truth (mean xy error of the keyframes), so the table shows
iSAM2 agreeing with batch as well as being flat. What to read is the ratio of the medians
at the last and the first checkpoints, and p95 over the median: absolute times move with
the machine.
"""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from linegraph.outdir import atomic_write_text

#: full-size checkpoints (keyframes) and the survey variants of the benchmark
CHECKPOINTS = (500, 1000, 2000, 3000, 4000, 5000)
QUICK_CHECKPOINTS = (100, 200, 400)
VARIANTS = (("quay, compass", dict(corridor=False, compass_sigma_deg=2.0)),
            ("quay, no compass", dict(corridor=False, compass_sigma_deg=None)))


def _lm(graph, values) -> tuple[float, object, int]:
    """CPU seconds, solution and iterations of a Levenberg-Marquardt solve from ``values``."""
    import gtsam

    t0 = time.process_time()
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams())
    result = optimizer.optimize()
    return time.process_time() - t0, result, int(optimizer.iterations())


def _xy_error(values, truth: np.ndarray) -> float:
    """Mean xy distance (m) of the keyframe poses in ``values`` from ``truth`` (K, 3)."""
    import gtsam

    est = gtsam.utilities.extractPose2(values)[: len(truth), :2]
    return float(np.mean(np.hypot(*(est - truth[:, :2]).T)))


def _checkpoint_row(backend, n: int, step_times: list, wall_times: list, window: int, truth: np.ndarray,
                    batch: bool) -> dict:
    recent = np.array(step_times[-window:])
    graph = backend.isam.getFactorsUnsafe()
    est = backend.isam.calculateEstimate()
    row = {"keyframes": n, "landmarks": len(backend.landmarks), "line_factors": backend.n_line_factors,
           "isam2_step_ms_median": float(np.median(recent) * 1e3),
           "isam2_step_ms_p95": float(np.percentile(recent, 95) * 1e3),
           "isam2_step_wall_ms_median": float(np.median(wall_times[-window:]) * 1e3),
           "isam2_xy_error_m": _xy_error(est, truth)}
    if batch:
        t, solution, iterations = _lm(graph, est)
        row.update(batch_warm_ms=t * 1e3, batch_iterations=iterations, batch_xy_error_m=_xy_error(solution, truth))
    return row


def run_scaling(survey=None, checkpoints=CHECKPOINTS, window: int = 200, seed: int = 0, batch: bool = True,
                backend_config=None, progress: bool = False) -> list[dict]:
    """One survey (:class:`~linegraph.sim.survey.SurveyConfig`, sized to the last checkpoint)
    through iSAM2; a row per checkpoint (module docstring)."""
    from linegraph.backends import BackendConfig, make_backend
    from linegraph.sim.scenario import simulate
    from linegraph.sim.survey import SurveyConfig, survey_scenario
    from linegraph.stream import Control, Heading, LineScan

    targets = sorted(checkpoints)
    cfg = replace(survey or SurveyConfig(), keyframes=targets[-1])
    sc = survey_scenario(cfg)
    sim = simulate(sc, seed=seed)
    truth = np.vstack([np.asarray(sc.start, float)[None], sim.scan_poses])
    backend = make_backend("isam2", backend_config or BackendConfig(), sc.start)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=targets[-1], desc="iSAM2 keyframes", leave=False, mininterval=0.5)
    rows, step_times, wall_times = [], [], []
    for ev in sim.events:
        if isinstance(ev, Control):
            backend.predict(ev)
        elif isinstance(ev, Heading):
            backend.heading(ev)
        elif isinstance(ev, LineScan):
            c0, t0 = time.process_time(), time.perf_counter()
            backend.update(ev)
            step_times.append(time.process_time() - c0)
            wall_times.append(time.perf_counter() - t0)
            if bar is not None:
                bar.update(1)
            if backend.k >= targets[0]:
                rows.append(_checkpoint_row(backend, targets.pop(0), step_times, wall_times, window,
                                            truth[:backend.k + 1], batch))
                if not targets:
                    break
    if bar is not None:
        bar.close()
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'keyframes':>9} {'lmks':>5} {'lines':>7} | {'iSAM2 median':>12} {'p95':>9} {'p95/med':>7} "
            f"{'wall med':>9} {'xy err':>7} | {'LM warm':>9} {'its':>3} {'xy err':>7} | {'LM/median':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        s = (f"{r['keyframes']:>9} {r['landmarks']:>5} {r['line_factors']:>7} | {r['isam2_step_ms_median']:>10.2f}ms "
             f"{r['isam2_step_ms_p95']:>7.2f}ms {r['isam2_step_ms_p95'] / r['isam2_step_ms_median']:>7.1f} "
             f"{r['isam2_step_wall_ms_median']:>7.2f}ms "
             f"{r['isam2_xy_error_m']:>6.2f}m |")
        if "batch_warm_ms" in r:
            s += (f" {r['batch_warm_ms']:>7.0f}ms {r['batch_iterations']:>3} {r['batch_xy_error_m']:>6.2f}m |"
                  f" {r['batch_warm_ms'] / r['isam2_step_ms_median']:>8.0f}x")
        lines.append(s)
    return "\n".join(lines)


def flatness(rows: list[dict], first: int = 1000, last: int = 4000) -> str:
    """The two ratios the benchmark is read by: median at ``last`` over median at ``first``
    keyframes, and the largest p95 over its median."""
    by_n = {r["keyframes"]: r for r in rows}
    a, b = by_n.get(first, rows[0]), by_n.get(last, rows[-1])
    worst = max(r["isam2_step_ms_p95"] / r["isam2_step_ms_median"] for r in rows)
    return (f"median at {b['keyframes']} / median at {a['keyframes']} keyframes: "
            f"{b['isam2_step_ms_median'] / a['isam2_step_ms_median']:.2f}x; largest p95/median: {worst:.1f}")


def main(args) -> int:
    from linegraph.sim.survey import SurveyConfig

    checkpoints = QUICK_CHECKPOINTS if args.quick else CHECKPOINTS
    window = 50 if args.quick else 200
    results = {}
    for label, kw in VARIANTS:
        rows = run_scaling(SurveyConfig(**kw), checkpoints, window=window, seed=args.seed, progress=True)
        results[label] = rows
        print(f"{label}: iSAM2 per-keyframe update (CPU median, p95 over the last {window}; wall median) vs a "
              "warm Levenberg-Marquardt re-solve of the same graph (same run)")
        print(format_table(rows))
        print(flatness(rows, *((checkpoints[1], checkpoints[-1]) if args.quick else (1000, 4000))))
        print()
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        atomic_write_text(Path(args.out) / "bench_scaling.json", json.dumps(results, indent=2))
    return 0
