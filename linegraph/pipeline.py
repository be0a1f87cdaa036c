"""Library entry points behind the CLI: simulate a scenario, run a backend, write results.

Outputs in ``out``: ``trajectory.tum`` (final estimate at keyframes), ``ground_truth.tum``
(truth at the same times), ``metrics.json``, ``map.json`` (landmarks with extents and
covariances), ``config.json`` (the effective settings) and ``trajectory.png``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from linegraph.backends.base import BackendConfig, make_backend
from linegraph.evaluation import error_stats, write_tum, xy_errors
from linegraph.jsonio import write_json
from linegraph.runner import RunResult, run
from linegraph.sim.scenario import Scenario, Simulation, load_scenario, simulate


@dataclass(frozen=True)
class SimulationRunConfig:
    """What ``linegraph simulate`` runs. Defaults reproduce the README's first command."""

    scenario: str = "loop"
    backend: str = "isam2"
    seed: int = 1
    sensor: str = "lines"
    observation_model: str = "full"
    plot: bool = True
    progress: bool = False
    backend_config: BackendConfig = field(default_factory=BackendConfig)


@dataclass
class SimulationRunResult:
    metrics: dict[str, Any]
    run: RunResult
    simulation: Simulation


def _backend_kwargs(cfg: SimulationRunConfig) -> dict[str, Any]:
    if cfg.backend in ("ekf", "ukf"):
        return {"observation_model": cfg.observation_model}
    if cfg.observation_model != "full":
        from linegraph.errors import ConfigError

        raise ConfigError("--observation-model single applies to the ekf and ukf backends only")
    return {}


def simulate_stream(scenario: Scenario, seed: int, sensor: str = "lines") -> Simulation:
    """The event stream for a scenario; ``sensor='multibeam'`` goes through the sonar frontend."""
    if sensor == "lines":
        return simulate(scenario, seed)
    if sensor == "multibeam":
        from linegraph.sim.multibeam import simulate_multibeam

        return simulate_multibeam(scenario, seed)
    from linegraph.errors import ConfigError

    raise ConfigError(f"unknown sensor {sensor!r} (lines or multibeam)")


def run_simulation(cfg: SimulationRunConfig, out: Optional[str | Path] = None) -> SimulationRunResult:
    """Simulate ``cfg.scenario`` with ``cfg.seed``, run ``cfg.backend``, evaluate, write ``out``."""
    scenario = load_scenario(cfg.scenario)
    sim = simulate_stream(scenario, cfg.seed, cfg.sensor)
    backend = make_backend(cfg.backend, cfg.backend_config, **_backend_kwargs(cfg))
    result = run(backend, sim.events, progress=cfg.progress, total=len(sim.events), desc=f"{cfg.backend} {cfg.scenario}")
    est = result.estimate
    err = xy_errors(est.times, est.poses, sim.gt_times, sim.gt_poses)
    online_err = xy_errors(result.online_times, result.online_poses, sim.gt_times, sim.gt_poses)
    metrics: dict[str, Any] = {"scenario": cfg.scenario, "backend": cfg.backend, "seed": cfg.seed, "sensor": cfg.sensor,
                               "observation_model": cfg.observation_model}
    metrics.update(error_stats(err))
    metrics.update(error_stats(online_err, "online_xy_error"))
    metrics.update({"runtime_s": result.runtime_s, "keyframes": int(len(est.times)), "landmarks": len(est.landmarks),
                    "sim_duration_s": float(sim.gt_times[-1]),
                    "realtime_factor": float(sim.gt_times[-1] / max(result.runtime_s, 1e-9))})
    if cfg.backend != "dr":
        # dead reckoning on the same stream costs almost nothing and is the baseline to beat
        dr = run(make_backend("dr", cfg.backend_config), sim.events)
        dr_err = xy_errors(dr.estimate.times, dr.estimate.poses, sim.gt_times, sim.gt_poses)
        metrics.update(error_stats(dr_err, "dr_xy_error"))
    else:
        dr = None
    if len(result.update_times):
        metrics["update_ms_median"] = float(np.median(result.update_times) * 1e3)
        metrics["update_ms_p95"] = float(np.percentile(result.update_times, 95) * 1e3)
    if out is not None:
        write_outputs(Path(out), cfg, sim, result, err, metrics, dr)
    return SimulationRunResult(metrics, result, sim)


def write_outputs(out: Path, cfg: SimulationRunConfig, sim: Simulation, result: RunResult, err: np.ndarray,
                  metrics: dict[str, Any], dr: Optional[RunResult] = None) -> None:
    from linegraph.evaluation import interpolate_poses

    out.mkdir(parents=True, exist_ok=True)
    est = result.estimate
    write_tum(out / "trajectory.tum", est.times, est.poses)
    write_tum(out / "ground_truth.tum", est.times, interpolate_poses(est.times, sim.gt_times, sim.gt_poses))
    write_json(out / "metrics.json", metrics)
    (out / "map.json").write_text(json.dumps({"frame": "W", "landmarks": [lm.to_dict() for lm in est.landmarks]}, indent=1))
    write_json(out / "config.json", asdict(cfg))
    if cfg.plot:
        from linegraph.plotting import plot_run

        errors = {cfg.backend: err}
        dr_poses = None
        if dr is not None:
            dr_poses = dr.estimate.poses
            errors["dr"] = xy_errors(dr.estimate.times, dr_poses, sim.gt_times, sim.gt_poses)
        plot_run(out / "trajectory.png", sim.gt_poses, est.poses, est.landmark_segments(), sim.scenario.map.segments,
                 dr_poses=dr_poses, err_times=est.times, errors=errors,
                 title=f"{cfg.scenario}: {cfg.backend}, seed {cfg.seed}")
