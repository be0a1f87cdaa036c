"""Run several backends over several seeds on one scenario and tabulate the XY error.

For each seed the scenario is simulated once (:func:`linegraph.apps.jobs.simulate.simulate_stream`) and
the same event stream feeds every backend, so differences between backends are never
differences in noise draws. Per run the XY error ``e_k = ||p_k - p_gt(t_k)||`` of the final
estimate at every keyframe ``k`` is summarised (mean, STD, max, RMSE, final); per backend the
errors of all seeds are pooled::

    mean = (1/K) sum e_k,   STD = sqrt((1/K) sum (e_k - mean)^2),   max = max e_k

over every keyframe of every seed (``K`` in all), next to the spread of the per-seed means.

The online pose and its covariance are recorded after every keyframe (the estimate the
backend had *then*, in world ``(x, y, psi)``), for consistency plots: the online error of
each axis against ``+/- 2 sigma`` from the covariance.

A backend is named as everywhere (``dr``, ``ekf``, ``ukf``, ``isam2``, ``batch``); ``ekf-single``
and ``ukf-single`` select the naive single observation model. The plotting helpers return
matplotlib figures for the notebook (``notebooks/compare_backends.ipynb``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BACKEND_NAMES, BackendConfig, make_backend
from linegraph.errors import ConfigError
from linegraph.apps.experiments._parallel import run_tasks
from linegraph.apps.jobs.simulate import simulate_stream
from linegraph.apps.pipeline import run
from linegraph.geometry import interpolate_poses
from linegraph.evaluation.evaluate import xy_errors
from linegraph.sources.sim.scenario import load_scenario
from linegraph.jsonio import write_json
from linegraph.outdir import check_output_folder


@dataclass
class BackendRun:
    """One backend on one seed: keyframe ``times`` (K,), final ``poses`` (K, 3), true poses at
    the same times ``gt`` (K, 3), ``xy_error`` (K,), the online ``online_poses`` (K, 3) and
    ``online_covs`` (K, 3, 3) in world coordinates, and the final landmark segments."""

    backend: str
    seed: int
    times: np.ndarray
    poses: np.ndarray
    gt: np.ndarray
    xy_error: np.ndarray
    online_times: np.ndarray
    online_poses: np.ndarray
    online_gt: np.ndarray
    online_covs: np.ndarray
    landmark_segments: np.ndarray
    runtime_s: float


@dataclass
class ComparisonTable:
    """``rows``: one dict per (backend, seed); ``summary``: one per backend; ``runs`` keyed by
    ``(backend, seed)``; ``walls`` the scenario's true segments (for plots)."""

    scenario: str
    rows: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    runs: dict[tuple[str, int], BackendRun] = field(default_factory=dict)
    walls: Optional[np.ndarray] = None
    gt_paths: dict[int, np.ndarray] = field(default_factory=dict)

    def summary_for(self, backend: str) -> dict[str, Any]:
        for s in self.summary:
            if s["backend"] == backend:
                return s
        raise KeyError(backend)


@dataclass(frozen=True)
class CompareConfig:
    """What ``linegraph experiment compare`` runs; defaults compare every backend on loop."""

    #: scenario name (``linegraph scenarios`` lists them) or a JSON path
    scenario: str = "loop"
    #: backend specs (dr, ekf, ukf, isam2, batch; ekf-single / ukf-single: the naive observation model)
    backends: tuple[str, ...] = ("dr", "ekf", "ukf", "isam2", "batch")
    #: one simulated stream per seed, the same stream for every backend; five seeds show the spread
    seeds: tuple[int, ...] = (1, 2, 3, 4, 5)
    #: "single" turns every ekf / ukf entry into ekf-single / ukf-single
    observation_model: str = "full"
    #: every backend's settings (ekf-single / ukf-single change only filter.observation_model)
    backend: BackendConfig = field(default_factory=BackendConfig)

    def __post_init__(self) -> None:
        if not self.backends or not self.seeds:
            raise ConfigError("compare needs at least one backend and one seed")
        _specs(self.backends, self.observation_model)  # names checked now, not after the first runs


def parse_backend(spec: str) -> tuple[str, str]:
    """``"ekf-single"`` -> ``("ekf", "single")``; ``"isam2"`` -> ``("isam2", "full")``."""
    name, _, model = spec.partition("-")
    model = model or "full"
    if name not in BACKEND_NAMES:
        raise ConfigError(f"unknown backend {spec!r}; choose from {', '.join(BACKEND_NAMES)} "
                          "(ekf/ukf may take '-single')")
    if model not in ("full", "single") or (model == "single" and name not in ("ekf", "ukf")):
        raise ConfigError(f"{spec!r}: only ekf and ukf take an observation model ('ekf-single', 'ukf-single')")
    return name, model


def backend_config_for(spec: str, base: Optional[BackendConfig] = None) -> tuple[str, BackendConfig]:
    """``(name, config)`` of a backend spec: ``ekf-single`` sets ``filter.observation_model``."""
    name, model = parse_backend(spec)
    base = base or BackendConfig()
    return name, replace(base, filter=replace(base.filter, observation_model=model))


def run_backend_on(sim, spec: str, seed: int, backend_config: Optional[BackendConfig] = None) -> BackendRun:
    """Run one backend (``spec`` as :func:`parse_backend`) on a simulated stream."""
    name, cfg = backend_config_for(spec, backend_config)
    result = run(make_backend(name, cfg, tuple(sim.scenario.start)), sim.events)
    est = result.estimate
    err = xy_errors(est.times, est.poses, sim.gt_times, sim.gt_poses)
    gt = interpolate_poses(est.times, sim.gt_times, sim.gt_poses, ends="raise", angle="circular")
    on_t = np.asarray(result.online_times)
    on_gt = interpolate_poses(on_t, sim.gt_times, sim.gt_poses, ends="raise", angle="circular")
    return BackendRun(spec, seed, np.asarray(est.times), np.asarray(est.poses), gt, np.asarray(err), on_t,
                      np.asarray(result.online_poses), on_gt, result.online_covs, est.landmark_segments(),
                      result.runtime_s)


def _specs(backends: Sequence[str], observation_model: str) -> list[str]:
    """The backend specs run: ``observation_model="single"`` turns ``ekf`` / ``ukf`` into
    ``ekf-single`` / ``ukf-single``."""
    if observation_model not in ("full", "single"):
        raise ConfigError(f"observation_model must be 'full' or 'single', not {observation_model!r}")
    specs = []
    for b in backends:
        name, _ = parse_backend(b)
        specs.append(f"{name}-single" if observation_model == "single" and name in ("ekf", "ukf") else b)
    return specs


def seed_task(scenario: str, specs: Sequence[str], seed: int, backend_config: Optional[BackendConfig] = None,
              keep_runs: bool = True) -> tuple[list[dict], dict, np.ndarray]:
    """One seed as a picklable task for :func:`~linegraph.apps.experiments._parallel.run_tasks`: the
    scenario simulated once, every backend on that stream. Returns the per-run rows, the
    :class:`BackendRun` by spec (with ``keep_runs=False`` their XY errors only) and the true poses."""
    sim = simulate_stream(load_scenario(scenario), int(seed))
    rows, runs = [], {}
    for spec in specs:
        r = run_backend_on(sim, spec, int(seed), backend_config)
        e = r.xy_error
        rows.append({"backend": spec, "seed": int(seed), "mean": float(e.mean()), "std": float(e.std()),
                     "max": float(e.max()), "rmse": float(np.sqrt(np.mean(e ** 2))), "final": float(e[-1]),
                     "keyframes": int(len(e)), "runtime_s": float(r.runtime_s)})
        runs[spec] = r if keep_runs else r.xy_error  # without the runs only the errors travel back
    return rows, runs, sim.gt_poses


def compare_backends(scenario: str, backends: Sequence[str], seeds: Sequence[int], observation_model: str = "full",
                     keep_runs: bool = True, backend_config: Optional[BackendConfig] = None, jobs: int = 1,
                     scheduler: Optional[str] = None, client: Any = None, progress: bool = False) -> ComparisonTable:
    """Every backend on every seed of ``scenario`` (module docstring).

    ``observation_model="single"`` applies to the ``ekf`` and ``ukf`` entries of ``backends``
    (as ``linegraph simulate --observation-model single``); others are unaffected.
    ``backend_config`` is every backend's configuration (default :class:`BackendConfig`).
    One task per seed goes through :func:`~linegraph.apps.experiments._parallel.run_tasks`
    (``jobs``, ``scheduler``, ``client``, ``progress``); any scheduling gives the same table.
    Returns a :class:`ComparisonTable`; ``keep_runs=False`` drops the per-keyframe series.
    """
    if not backends or not seeds:
        raise ConfigError("compare_backends needs at least one backend and one seed")
    specs = _specs(backends, observation_model)
    sc = load_scenario(scenario)
    seeds = [int(s) for s in seeds]
    tasks = [(scenario, specs, s, backend_config, keep_runs) for s in seeds]
    out = run_tasks(seed_task, tasks, jobs=jobs, scheduler=scheduler, client=client, progress=progress,
                    desc=f"compare {sc.map.name}")
    rows = [row for seed_rows, _, _ in out for row in seed_rows]
    by_run = {(spec, s): r for s, (_, seed_runs, _) in zip(seeds, out) for spec, r in seed_runs.items()}
    errors = {key: (r.xy_error if keep_runs else r) for key, r in by_run.items()}
    runs = by_run if keep_runs else {}
    gt_paths = {s: gt for s, (_, _, gt) in zip(seeds, out)}
    return ComparisonTable(scenario, rows, _summary(specs, seeds, rows, errors), runs, sc.map.segments, gt_paths)


def _summary(specs: Sequence[str], seeds: Sequence[int], rows: list[dict], errors: dict) -> list[dict]:
    """Per backend: the errors of all seeds pooled, the spread of the per-seed means, the mean runtime."""
    summary = []
    for spec in specs:
        errs = np.concatenate([errors[(spec, s)] for s in seeds])
        means = np.array([r["mean"] for r in rows if r["backend"] == spec])
        summary.append({"backend": spec, "seeds": len(seeds), "mean": float(errs.mean()), "std": float(errs.std()),
                        "max": float(errs.max()), "rmse": float(np.sqrt(np.mean(errs ** 2))),
                        "seed_mean_std": float(means.std()),
                        "runtime_s": float(np.mean([r["runtime_s"] for r in rows if r["backend"] == spec]))})
    return summary


def format_table(table: ComparisonTable, per_seed: bool = True) -> str:
    """The summary (pooled mean / STD / max per backend, ratio to DR when DR was run) and,
    optionally, the per-seed rows, as fixed-width text."""
    dr = next((s for s in table.summary if s["backend"] == "dr"), None)
    head = f"{'backend':>11} {'seeds':>5} {'mean [m]':>9} {'STD [m]':>8} {'max [m]':>8} {'RMSE [m]':>9} {'/ DR':>6} {'run [s]':>8}"
    lines = [f"{table.scenario}: XY error of the final estimate, all keyframes of all seeds pooled", head, "-" * len(head)]
    for s in table.summary:
        ratio = f"{s['mean'] / dr['mean']:6.3f}" if dr else f"{'':6}"
        lines.append(f"{s['backend']:>11} {s['seeds']:>5} {s['mean']:>9.4f} {s['std']:>8.4f} {s['max']:>8.4f} "
                     f"{s['rmse']:>9.4f} {ratio} {s['runtime_s']:>8.2f}")
    if per_seed:
        lines += ["", f"{'backend':>11} {'seed':>5} {'mean [m]':>9} {'STD [m]':>8} {'max [m]':>8} {'final [m]':>9}"]
        for r in table.rows:
            lines.append(f"{r['backend']:>11} {r['seed']:>5} {r['mean']:>9.4f} {r['std']:>8.4f} {r['max']:>8.4f} {r['final']:>9.4f}")
    return "\n".join(lines)


# -- figures for the notebook -----------------------------------------------------------------

def plot_trajectories(table: ComparisonTable, seed: int, backends: Optional[Sequence[str]] = None):
    """Truth, each backend's final trajectory and the true walls for one seed."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 6))
    if table.walls is not None:
        for k, s in enumerate(table.walls):
            ax.plot(s[:, 0], s[:, 1], color="0.75", lw=4, solid_capstyle="butt", label="walls" if k == 0 else None)
    gt = table.gt_paths[seed]
    ax.plot(gt[:, 0], gt[:, 1], "k-", lw=1.5, label="ground truth")
    for b in backends or [s["backend"] for s in table.summary]:
        r = table.runs[(b, seed)]
        ax.plot(r.poses[:, 0], r.poses[:, 1], lw=1, label=b)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{table.scenario}, seed {seed}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_errors(table: ComparisonTable, seed: int, backends: Optional[Sequence[str]] = None, log: bool = True):
    """XY error of the final estimate over time, one line per backend, for one seed."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    for b in backends or [s["backend"] for s in table.summary]:
        r = table.runs[(b, seed)]
        ax.plot(r.times, r.xy_error, lw=1, label=b)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("XY error [m]")
    ax.set_title(f"{table.scenario}, seed {seed}: XY error over time")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sigma_bounds(run: BackendRun) -> tuple[np.ndarray, np.ndarray]:
    """Online errors ``(x, y, psi)`` (K, 3) (heading wrapped) and the ``2 sigma`` bounds
    ``2 sqrt(diag P_k)`` (K, 3) of the online covariances. For a consistent estimator about
    95 % of each axis's errors fall inside."""
    from linegraph.geometry import wrap_angle

    err = run.online_poses - run.online_gt
    err[:, 2] = wrap_angle(err[:, 2])
    two_sigma = 2.0 * np.sqrt(np.maximum(np.diagonal(run.online_covs, axis1=1, axis2=2), 0.0))
    return err, two_sigma


def plot_sigma_bounds(table: ComparisonTable, seed: int, backends: Optional[Sequence[str]] = None):
    """Online x, y and heading errors against ``+/- 2 sigma`` per backend (rows), one seed."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    names = list(backends or [s["backend"] for s in table.summary])
    fig, axes = plt.subplots(len(names), 3, figsize=(12, 2.2 * len(names)), squeeze=False, sharex=True)
    for i, b in enumerate(names):
        r = table.runs[(b, seed)]
        err, bound = sigma_bounds(r)
        inside = np.mean(np.abs(err[:, :2]) <= bound[:, :2])
        for j, (lab, scale) in enumerate((("x [m]", 1.0), ("y [m]", 1.0), ("psi [deg]", np.rad2deg(1.0)))):
            ax = axes[i, j]
            ax.plot(r.online_times, scale * err[:, j], lw=0.8, color="tab:blue")
            ax.fill_between(r.online_times, -scale * bound[:, j], scale * bound[:, j], color="tab:orange", alpha=0.3, lw=0)
            ax.set_ylabel(f"{b}: {lab}", fontsize=8)
            ax.grid(alpha=0.3)
        axes[i, 0].set_title(f"{b}: {100 * inside:.0f}% of x/y errors inside 2 sigma", fontsize=9, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``linegraph experiment compare``: every backend on the same simulated streams."""
    from pathlib import Path

    from linegraph.apps.commandline import add_flag, comma_list, command_config, command_parser, int_ranges, write_config

    p = command_parser("linegraph experiment compare", "Run several backends on the same simulated streams (one per "
                       "seed) and print pooled and per-seed XY error.", CompareConfig)
    add_flag(p, "--scenario", CompareConfig, "scenario", "scenario name ('linegraph scenarios') or JSON path")
    add_flag(p, "--backends", CompareConfig, "backends",
             "comma-separated; ekf-single / ukf-single for the unflipped model", type=comma_list)
    add_flag(p, "--seeds", CompareConfig, "seeds", "e.g. 1-5 or 1,2,7", type=int_ranges)
    _execution_flags(p)
    args = p.parse_args(argv)
    cfg = command_config(CompareConfig, args)
    if args.out:
        check_output_folder(args.out)  # before the work, not after it
    table = compare_backends(cfg.scenario, cfg.backends, cfg.seeds, cfg.observation_model, keep_runs=False,
                             backend_config=cfg.backend, jobs=args.jobs, scheduler=args.scheduler,
                             progress=not args.quiet)
    print(format_table(table))
    if args.out:
        write_config(cfg, args.out)
        write_json(Path(args.out) / "table.json", {"summary": table.summary, "rows": table.rows}, indent=1)
    return 0


def _execution_flags(p) -> None:
    """Options that change how the runs are done, not their results (so not in the config)."""
    p.add_argument("--out", default=None, help="optional folder for table.json and config.json")
    p.add_argument("--jobs", type=int, default=1, help="local worker processes, one seed each (-1: all cores)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:port)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
