"""``linegraph bench graph``: iSAM2 step time at N poses next to a batch re-solve, same run.

One long simulated stream (the ``loop`` arena flown lap after lap, one keyframe a second)
feeds the iSAM2 backend. Around each checkpoint N the per-keyframe update time (association
+ factor construction + ``ISAM2.update`` + the marginals association reads) is summarised
by median and 95th percentile over the last ``window`` keyframes; at N itself the graph
iSAM2 holds is re-solved from scratch by Levenberg-Marquardt (from dead-reckoning initial
values, cold) and from the current estimate (warm) -- what a batch system pays per step.
The ratio column is what to read: absolute times move with the machine.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.apps.bench._keyframes import timed_events


def _lm_time(graph, values) -> tuple[float, float]:
    import gtsam

    t0 = time.perf_counter()
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, gtsam.LevenbergMarquardtParams()).optimize()
    return time.perf_counter() - t0, graph.error(result)


def run_graph_benchmark(checkpoints=(1000, 5000), window: int = 100, seed: int = 0, progress: bool = True) -> list[dict]:
    """Measure iSAM2 step times and batch re-solves at each checkpoint (number of poses)."""
    import gtsam

    from linegraph.estimation.backends import make_backend
    from linegraph.estimation.backends.graph import X
    from linegraph.factors.odometry import motion_model
    from linegraph.sources.sim.scenario import load_scenario, simulate
    from linegraph.stream import Control, LineScan

    sc = load_scenario("loop")
    lap_keyframes = sc.duration / sc.repeat / sc.sensor_period
    laps = int(np.ceil(max(checkpoints) / lap_keyframes)) + 1
    sim = simulate(replace(sc, repeat=laps), seed=seed)
    backend = make_backend("isam2")
    rows = []
    step_times: list[float] = []
    dr = np.zeros(3)
    dr_poses = [dr.copy()]
    targets = sorted(checkpoints)
    for ev, _, wall in timed_events(backend, sim.events, targets[-1], progress):
        if isinstance(ev, Control):
            dr = motion_model(dr, ev.u, ev.dt)[0]
        elif isinstance(ev, LineScan):
            step_times.append(wall)
            dr_poses.append(dr.copy())
            n = backend.k + 1
            if targets and n >= targets[0]:
                target = targets.pop(0)
                graph = backend.isam.getFactorsUnsafe()
                warm = backend.isam.calculateEstimate()
                cold = gtsam.Values(warm)
                for k in range(n):
                    cold.update(X(k), gtsam.Pose2(*dr_poses[k]))
                t_cold, _ = _lm_time(graph, cold)
                t_warm, _ = _lm_time(graph, warm)
                recent = np.array(step_times[-window:])
                rows.append({"poses": target, "landmarks": len(backend.landmarks), "factors": int(graph.size()),
                             "isam2_step_ms_median": float(np.median(recent) * 1e3),
                             "isam2_step_ms_p95": float(np.percentile(recent, 95) * 1e3),
                             "batch_resolve_cold_ms": t_cold * 1e3, "batch_resolve_warm_ms": t_warm * 1e3})
                if not targets:
                    break
    return rows


def format_table(rows: list[dict]) -> str:
    head = f"{'poses':>6} {'lmks':>5} {'factors':>8} | {'iSAM2 median':>12} {'iSAM2 p95':>10} | {'LM cold':>9} {'LM warm':>9} | {'warm/median':>11}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['poses']:>6} {r['landmarks']:>5} {r['factors']:>8} | {r['isam2_step_ms_median']:>10.2f}ms "
                     f"{r['isam2_step_ms_p95']:>8.2f}ms | {r['batch_resolve_cold_ms']:>7.0f}ms {r['batch_resolve_warm_ms']:>7.0f}ms | "
                     f"{r['batch_resolve_warm_ms'] / r['isam2_step_ms_median']:>10.0f}x")
    return "\n".join(lines)


def main(args) -> int:
    checkpoints = (200, 500) if args.quick else (1000, 5000)
    rows = run_graph_benchmark(checkpoints, window=50 if args.quick else 100, seed=args.seed)
    print("iSAM2 per-keyframe update vs a Levenberg-Marquardt re-solve of the same graph (same run)")
    print(format_table(rows))
    write_figures(args.out, "graph", rows, indent=2, announce=False)
    return 0
