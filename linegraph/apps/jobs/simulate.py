"""``linegraph simulate``: a backend on a simulated scenario, evaluated against its truth.

Outputs as every run folder (:mod:`linegraph.evaluation.outputs`); the truth is the simulator's,
in the map frame, so no fit is made before the error is measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from linegraph.estimation.backends import BACKEND_NAMES, BackendConfig
from linegraph.config import to_dict
from linegraph.errors import ConfigError
from linegraph.apps.pipeline import JobResult, run_job
from linegraph.evaluation.outputs import check_run_folder
from linegraph.sources.sim.multibeam import simulate_multibeam
from linegraph.sources.sim.scenario import Simulation, load_scenario, simulate

SENSORS = ("lines", "multibeam")


@dataclass(frozen=True)
class SimulateConfig:
    """What ``linegraph simulate`` runs. Defaults reproduce the simulated run of docs/RESULTS.md."""

    #: scenario name (``linegraph scenarios`` lists them) or a JSON path
    scenario: str = "loop"
    #: seed of every noise draw; the same seed gives the same stream
    seed: int = 1
    #: "lines": the line sensor; "multibeam": simulated sonar images through the frontend
    sensor: str = "lines"
    #: which estimator runs (dr, isam2, batch, ekf, ukf)
    backend_name: str = "isam2"
    backend: BackendConfig = field(default_factory=BackendConfig)

    def __post_init__(self) -> None:
        if self.sensor not in SENSORS:
            raise ConfigError(f"unknown sensor {self.sensor!r} (one of {', '.join(SENSORS)})")
        if self.backend_name not in BACKEND_NAMES:
            raise ConfigError(f"unknown backend {self.backend_name!r}; choose from {', '.join(BACKEND_NAMES)}")
        if self.backend.filter.observation_model != "full" and self.backend_name not in ("ekf", "ukf"):
            raise ConfigError("observation model 'single' applies to the ekf and ukf backends only")


def simulate_stream(scenario, seed: int, sensor: str = "lines") -> Simulation:
    """The simulated run of ``scenario``; ``sensor='multibeam'`` goes through the sonar frontend."""
    if sensor == "lines":
        return simulate(scenario, seed)
    if sensor == "multibeam":
        return simulate_multibeam(scenario, seed)
    raise ConfigError(f"unknown sensor {sensor!r} (one of {', '.join(SENSORS)})")


def run_simulation(cfg: SimulateConfig = SimulateConfig(), out: Optional[str | Path] = None, plot: bool = True,
                   progress: bool = False) -> JobResult:
    """Simulate ``cfg.scenario`` with ``cfg.seed``, run ``cfg.backend_name``, score it, write ``out``."""
    if out is not None:
        check_run_folder(out)  # before the simulation, not after it
    sim = simulate_stream(load_scenario(cfg.scenario), cfg.seed, cfg.sensor)
    info = {"scenario": cfg.scenario, "seed": cfg.seed, "sensor": cfg.sensor,
            "observation_model": cfg.backend.filter.observation_model, "sim_duration_s": float(sim.gt_times[-1])}
    return run_job(sim.recording(info), cfg.backend_name, cfg.backend, out, to_dict(cfg), plot, progress)
