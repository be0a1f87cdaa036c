"""``linegraph bench scaling``: iSAM2 step time along long surveys, beside batch LM on the same graph.

A survey along a quay lined with pier fingers (:mod:`linegraph.sources.sim.survey`: kilometres,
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

Beside it, in the same run, GTSAM alone (:func:`gtsam_chain_medians`): ``ISAM2.update`` on a
chain of C++ ``BetweenFactorPose2`` with the same iSAM2 settings and no Python in the loop.
GTSAM 4.3.0's update grows with the size of the Bayes tree on its own (measured: 0.028 ms at
1000 poses, 0.142 ms at 4000; GTSAM 4.2.2 on the same chain 0.016 and 0.020 ms): the
temporary tree an incremental update eliminates holds the old tree as its orphans, and its
destructor walks every clique below it (the breadth-first destructor GTSAM added against
stack overflow on deep trees). That growth is outside this package, so the table prints it
as a baseline for what part of iSAM2's growth is GTSAM's own.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from linegraph.apps.bench import write_figures
from linegraph.apps.bench._keyframes import timed_events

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


def gtsam_chain_medians(checkpoints, window: int, graph_config=None) -> dict[int, float]:
    """Median CPU ms of ``ISAM2.update`` over the ``window`` poses before each checkpoint, on a
    chain of ``BetweenFactorPose2`` (1 m steps) with a loose position prior every 10 poses (so
    the chain stays determinate, as a compass and walls keep the survey), iSAM2 settings of
    ``graph_config`` (default :class:`~linegraph.estimation.backends.config.GraphConfig`): GTSAM alone."""
    import gtsam

    from linegraph.estimation.backends.config import GraphConfig
    from linegraph.estimation.backends.graph import isam2_params

    isam = gtsam.ISAM2(isam2_params(graph_config or GraphConfig()))
    odometry = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.05, 0.05, 0.01]))
    loose = gtsam.noiseModel.Isotropic.Sigma(3, 1.0)
    factors, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    factors.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(), odometry))
    values.insert(0, gtsam.Pose2())
    isam.update(factors, values)
    times, targets = [], set(checkpoints)
    out = {}
    for k in range(1, max(checkpoints) + 1):
        factors, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        factors.add(gtsam.BetweenFactorPose2(k - 1, k, gtsam.Pose2(1.0, 0.0, 0.0), odometry))
        values.insert(k, gtsam.Pose2(float(k), 0.0, 0.0))
        if k % 10 == 0:
            factors.add(gtsam.PriorFactorPose2(k, gtsam.Pose2(float(k), 0.0, 0.0), loose))
        t0 = time.process_time()
        isam.update(factors, values)
        times.append(time.process_time() - t0)
        if k in targets:
            out[k] = float(np.median(times[-window:]) * 1e3)
    return out


class _TimedISAM2:
    """The backend's ``ISAM2`` with the CPU time of each ``update`` call (its Python line-factor
    callbacks included) recorded in ``times``: what of a step is the solver's."""

    def __init__(self, isam):
        self._isam, self.times = isam, []

    def update(self, *args):
        t0 = time.process_time()
        result = self._isam.update(*args)
        self.times.append(time.process_time() - t0)
        return result

    def __getattr__(self, name):
        return getattr(self._isam, name)


def _checkpoint_row(backend, n: int, step_times: list, wall_times: list, window: int, truth: np.ndarray,
                    batch: bool) -> dict:
    recent = np.array(step_times[-window:])
    solver = np.array(backend.isam.times[-window:])
    graph = backend.isam.getFactorsUnsafe()
    est = backend.isam.calculateEstimate()
    row = {"keyframes": n, "landmarks": len(backend.landmarks), "line_factors": backend.n_line_factors,
           "isam2_step_ms_median": float(np.median(recent) * 1e3),
           "isam2_step_ms_p95": float(np.percentile(recent, 95) * 1e3),
           "isam2_step_wall_ms_median": float(np.median(wall_times[-window:]) * 1e3),
           "isam2_update_ms_median": float(np.median(solver) * 1e3),
           "outside_update_ms_median": float(np.median(recent - solver) * 1e3),
           "isam2_xy_error_m": _xy_error(est, truth)}
    if batch:
        t, solution, iterations = _lm(graph, est)
        row.update(batch_warm_ms=t * 1e3, batch_iterations=iterations, batch_xy_error_m=_xy_error(solution, truth))
    return row


def run_scaling(survey=None, checkpoints=CHECKPOINTS, window: int = 200, seed: int = 0, batch: bool = True,
                backend_config=None, progress: bool = False) -> list[dict]:
    """One survey (:class:`~linegraph.sources.sim.survey.SurveyConfig`, sized to the last checkpoint)
    through iSAM2; a row per checkpoint (module docstring)."""
    from linegraph.estimation.backends import BackendConfig, make_backend
    from linegraph.sources.sim.scenario import simulate
    from linegraph.sources.sim.survey import SurveyConfig, survey_scenario
    from linegraph.stream import LineScan

    targets = sorted(checkpoints)
    cfg = replace(survey or SurveyConfig(), keyframes=targets[-1])
    sc = survey_scenario(cfg)
    sim = simulate(sc, seed=seed)
    truth = np.vstack([np.asarray(sc.start, float)[None], sim.scan_poses])
    backend = make_backend("isam2", backend_config or BackendConfig(), sc.start)
    backend.isam = _TimedISAM2(backend.isam)
    rows, step_times, wall_times = [], [], []
    for ev, cpu, wall in timed_events(backend, sim.events, targets[-1], progress):
        if not isinstance(ev, LineScan):
            continue
        step_times.append(cpu)
        wall_times.append(wall)
        if backend.k >= targets[0]:
            rows.append(_checkpoint_row(backend, targets.pop(0), step_times, wall_times, window,
                                        truth[:backend.k + 1], batch))
            if not targets:
                break
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'keyframes':>9} {'lmks':>5} {'lines':>7} | {'iSAM2 median':>12} {'p95':>9} {'p95/med':>7} "
            f"{'wall med':>9} {'xy err':>7} | {'LM warm':>9} {'its':>3} {'xy err':>7} | {'LM/median':>9} | "
            f"{'update()':>9} {'outside':>8} | {'GTSAM chain':>11}")
    lines = [head, "-" * len(head)]
    for r in rows:
        s = (f"{r['keyframes']:>9} {r['landmarks']:>5} {r['line_factors']:>7} | {r['isam2_step_ms_median']:>10.2f}ms "
             f"{r['isam2_step_ms_p95']:>7.2f}ms {r['isam2_step_ms_p95'] / r['isam2_step_ms_median']:>7.1f} "
             f"{r['isam2_step_wall_ms_median']:>7.2f}ms "
             f"{r['isam2_xy_error_m']:>6.2f}m |")
        if "batch_warm_ms" in r:
            s += (f" {r['batch_warm_ms']:>7.0f}ms {r['batch_iterations']:>3} {r['batch_xy_error_m']:>6.2f}m |"
                  f" {r['batch_warm_ms'] / r['isam2_step_ms_median']:>8.0f}x |")
        s += f" {r['isam2_update_ms_median']:>7.2f}ms {r['outside_update_ms_median']:>6.2f}ms |"
        if "gtsam_chain_ms_median" in r:
            s += f" {r['gtsam_chain_ms_median']:>9.3f}ms"
        lines.append(s)
    return "\n".join(lines)


def flatness(rows: list[dict], first: int = 1000, last: int = 4000) -> str:
    """The two ratios the benchmark is read by: median at ``last`` over median at ``first``
    keyframes, and the largest p95 over its median."""
    by_n = {r["keyframes"]: r for r in rows}
    a, b = by_n.get(first, rows[0]), by_n.get(last, rows[-1])
    worst = max(r["isam2_step_ms_p95"] / r["isam2_step_ms_median"] for r in rows)
    text = (f"median at {b['keyframes']} / median at {a['keyframes']} keyframes: "
            f"{b['isam2_step_ms_median'] / a['isam2_step_ms_median']:.2f}x; largest p95/median: {worst:.1f}")
    text += (f"; ISAM2.update alone {b['isam2_update_ms_median'] / a['isam2_update_ms_median']:.2f}x, the rest of "
             f"the step {b['outside_update_ms_median'] / a['outside_update_ms_median']:.2f}x")
    if "gtsam_chain_ms_median" in a and "gtsam_chain_ms_median" in b:
        grown = b["gtsam_chain_ms_median"] - a["gtsam_chain_ms_median"]
        text += (f"; GTSAM alone (C++ chain) {b['gtsam_chain_ms_median'] / a['gtsam_chain_ms_median']:.1f}x, "
                 f"{grown:+.2f} ms of iSAM2's {b['isam2_step_ms_median'] - a['isam2_step_ms_median']:+.2f} ms")
    return text


def main(args) -> int:
    from linegraph.sources.sim.survey import SurveyConfig

    checkpoints = QUICK_CHECKPOINTS if args.quick else CHECKPOINTS
    window = 50 if args.quick else 200
    results = {}
    chain = gtsam_chain_medians(checkpoints, window)
    for label, kw in VARIANTS:
        rows = run_scaling(SurveyConfig(**kw), checkpoints, window=window, seed=args.seed, progress=True)
        for r in rows:
            r["gtsam_chain_ms_median"] = chain[r["keyframes"]]
        results[label] = rows
        print(f"{label}: iSAM2 per-keyframe update (CPU median, p95 over the last {window}; wall median) vs a "
              "warm Levenberg-Marquardt re-solve of the same graph, and GTSAM's own ISAM2.update on a C++ "
              "chain of as many poses (same run)")
        print(format_table(rows))
        print(flatness(rows, *((checkpoints[1], checkpoints[-1]) if args.quick else (1000, 4000))))
        print()
    write_figures(args.out, "scaling", results, indent=2, announce=False)
    return 0
