"""Tank experiment (docs/METHOD.md §6, "Attention, tank"): DR and the sensor configurations.

``linegraph experiment tank --type {I,II,III} --runs N --backend ukf --out DIR`` flies the
4 m x 3 m tank scenario ``tank_<type>`` (``linegraph/sources/data/scenarios/tank_*.json``) ``N`` times
(draws = seeds ``seed0 .. seed0 + N - 1``) with every configuration -- ``DR`` (dead
reckoning), ``P1`` ``P2`` ``P3`` (passive), ``A1`` ``A2`` (attentive) and ``IG`` (the
information-driven policy, beyond the thesis) -- in the PTU-aware closed loop of
:mod:`linegraph.apps.experiments.closed_loop`. Draw ``s`` has the same odometry noise and the same
per-frame line-noise streams under every configuration. It writes

* ``DIR/results.json``: one key per configuration with ``mean``, ``std``, ``max`` XY error (m)
  and ``frames_with_lines`` (see :func:`~linegraph.apps.experiments.closed_loop.aggregate`), plus
  ``meta`` (scenario, backend, seeds, settings);
* ``DIR/table.md``: the table beside the thesis's (docs/METHOD.md §6);
* ``DIR/config.json``: the settings (:class:`TankConfig`); ``--config`` of it repeats the table.

Runs go across local cores with ``--jobs`` (joblib) or to a Dask cluster with ``--scheduler``,
with a progress bar on stderr unless ``--quiet``.
``--sonar multibeam`` replaces the line sensor by the full image chain (a simulated MB2250 frame
through the frontend), see :func:`~linegraph.apps.experiments.closed_loop.sonar_sampler`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BACKEND_NAMES
from linegraph.errors import ConfigError
from linegraph.apps.experiments._parallel import run_tasks
from linegraph.apps.experiments.closed_loop import ALL_CONFIGS, aggregate, load_active, loop_task
from linegraph.jsonio import write_json
from linegraph.outdir import atomic_write_text, check_output_folder

TYPES = ("I", "II", "III")
SONAR_MODELS = {"lines": "line sensor (linegraph.sources.sim.line_sensor) sampled at the PTU's reached pan",
                "multibeam": "simulated MB2250 image (77 deg, 4 m) -> first-peak points -> split and merge lines, "
                             "sampled at the PTU's reached pan"}
TANK_CONFIGS = ("DR", "P1", "P2", "P3", "A1", "A2", "IG")

#: The thesis's UKF tank tables (docs/METHOD.md §6): config -> (DR mean, UKF mean, DR std, UKF std, DR max, UKF max).
THESIS_TANK = {
    "I": {"P1": (0.300, 0.229, 0.049, 0.060, 0.486, 0.387), "P2": (0.300, 0.190, 0.049, 0.063, 0.484, 0.342),
          "P3": (0.301, 0.151, 0.049, 0.056, 0.490, 0.297), "A1": (0.301, 0.094, 0.049, 0.028, 0.485, 0.160),
          "A2": (0.300, 0.116, 0.049, 0.038, 0.483, 0.206)},
    "II": {"P1": (0.303, 0.262, 0.051, 0.053, 0.497, 0.410), "P2": (0.303, 0.261, 0.051, 0.061, 0.497, 0.424),
           "P3": (0.303, 0.189, 0.051, 0.070, 0.496, 0.404), "A1": (0.302, 0.124, 0.051, 0.041, 0.494, 0.257),
           "A2": (0.303, 0.172, 0.051, 0.069, 0.492, 0.384)},
    "III": {"P1": (0.295, 0.227, 0.044, 0.059, 0.456, 0.375), "P2": (0.295, 0.207, 0.044, 0.053, 0.454, 0.332),
            "P3": (0.296, 0.220, 0.044, 0.043, 0.457, 0.344), "A1": (0.296, 0.160, 0.044, 0.044, 0.461, 0.277),
            "A2": (0.296, 0.171, 0.044, 0.047, 0.457, 0.304)},
}


def run_grid(scenario: str, configs: Sequence[str], backend: str, seeds: Sequence[int], jobs: int = 1,
             scheduler: Optional[str] = None, client: Any = None, overrides: Optional[dict] = None,
             backends: Optional[dict] = None, sonar: Optional[str] = None,
             progress: bool = False) -> dict[str, list[dict]]:
    """Run every (configuration, seed) once; returns ``{config: [run summary, ...]}`` in seed order.

    ``backends`` maps a configuration to its own backend (default ``backend`` for all;
    ``DR`` always uses dead reckoning). Tasks are independent, so any scheduling gives the
    same numbers. ``sonar`` overrides the scenario's sonar model (``"lines"``, ``"multibeam"``).
    ``progress``: a bar over the runs on stderr.
    """
    tasks = [(scenario, c, (backends or {}).get(c, backend), int(s), overrides, sonar) for c in configs for s in seeds]
    out = run_tasks(loop_task, tasks, jobs=jobs, scheduler=scheduler, client=client, progress=progress,
                    desc=f"{Path(scenario).stem} runs")
    res: dict[str, list[dict]] = {c: [] for c in configs}
    for (_, c, *_), r in zip(tasks, out):
        res[c].append(r)
    return res


@dataclass(frozen=True)
class TankConfig:
    """What ``linegraph experiment tank`` runs; the defaults fly the thesis's UKF table of type I."""

    #: trajectory type I, II or III: the scenario ``tank_<type>``
    tank_type: str = "I"
    #: odometry-noise draws per configuration; every configuration flies the same draws
    runs: int = 20
    #: the estimator of every configuration but DR (dr, ekf, ukf, isam2, batch); the thesis's tables are UKF
    backend: str = "ukf"
    #: sensor configurations flown: DR, the thesis's P1 P2 P3 A1 A2, IG; FWD and OMNI are known too
    configs: tuple[str, ...] = TANK_CONFIGS
    #: the first draw: draws are the seeds seed0 .. seed0 + runs - 1
    seed0: int = 0
    #: sonar in the loop: "lines" (line sensor) or "multibeam" (simulated MB2250 image through the
    #: frontend); None: the scenario's own (lines)
    sonar: Optional[str] = None
    #: keywords for every configuration's policy over the scenario's attention settings (e.g.
    #: grid_spacing, alpha_a); empty: the scenario's
    policy: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.tank_type not in TYPES:
            raise ConfigError(f"tank type must be one of {', '.join(TYPES)}, got {self.tank_type!r}")
        if self.runs < 1:
            raise ConfigError(f"runs must be >= 1, got {self.runs}")
        if not self.configs:
            raise ConfigError("configs must name at least one configuration")
        bad = [c for c in self.configs if c not in ALL_CONFIGS]
        if bad:
            raise ConfigError(f"unknown configuration(s) {bad}; choose from {', '.join(ALL_CONFIGS)}")
        if self.backend not in BACKEND_NAMES:
            raise ConfigError(f"unknown backend {self.backend!r}; choose from {', '.join(BACKEND_NAMES)}")
        if self.sonar is not None and self.sonar not in SONAR_MODELS:
            raise ConfigError(f"sonar must be one of {', '.join(SONAR_MODELS)} or none, got {self.sonar!r}")

    @property
    def scenario(self) -> str:
        return f"tank_{self.tank_type}"


def run_tank(cfg: TankConfig = TankConfig(), jobs: int = 1, scheduler: Optional[str] = None, client: Any = None,
             progress: bool = False) -> dict:
    """The tank table of ``cfg`` as a dict: ``{config: aggregate, ..., "meta": {...}}``.

    ``jobs`` / ``scheduler`` / ``client`` say where the runs go
    (:func:`~linegraph.apps.experiments._parallel.run_tasks`); any of them gives the same table.
    """
    seeds = list(range(cfg.seed0, cfg.seed0 + cfg.runs))
    overrides = dict(cfg.policy) or None
    t0 = time.perf_counter()
    raw = run_grid(cfg.scenario, cfg.configs, cfg.backend, seeds, jobs, scheduler, client, overrides, sonar=cfg.sonar,
                   progress=progress)
    out: dict[str, Any] = {c: aggregate(raw[c]) for c in cfg.configs}
    out["meta"] = {"experiment": "tank", "type": cfg.tank_type, "scenario": cfg.scenario, "backend": cfg.backend,
                   "runs": cfg.runs, "seeds": seeds, "configs": list(cfg.configs), "overrides": overrides or {},
                   "sonar_model": SONAR_MODELS[cfg.sonar or load_active(cfg.scenario).sonar],
                   "wall_time_s": round(time.perf_counter() - t0, 2)}
    return out


def format_table(results: dict, tank_type: Optional[str] = None) -> str:
    """Markdown table of a results dict, with the thesis's UKF numbers beside ours when known."""
    meta = results.get("meta", {})
    tank_type = tank_type or meta.get("type")
    thesis = THESIS_TANK.get(tank_type, {}) if meta.get("experiment", "tank") == "tank" else {}
    be = meta.get("backend", "?")
    lines = ["| config | mean | std | max | frames with lines | thesis UKF mean | thesis UKF std | thesis UKF max |",
             "|---|---|---|---|---|---|---|---|"]
    for c, r in results.items():
        if c == "meta":
            continue
        th = thesis.get(c)
        if c == "DR" and thesis:
            th = (None, thesis["P1"][0], None, thesis["P1"][2], None, thesis["P1"][4])  # the thesis's DR columns
        ts = ("%.3f" % th[1], "%.3f" % th[3], "%.3f" % th[5]) if th else ("", "", "")
        lines.append(f"| {c} | {r['mean']:.3f} | {r['std']:.3f} | {r['max']:.3f} | {r['frames_with_lines']:.2f} | "
                     f"{ts[0]} | {ts[1]} | {ts[2]} |")
    head = f"Tank type {tank_type}, backend {be}, {meta.get('runs', '?')} draws (XY error, m)\n\n" if tank_type else ""
    paired = paired_lines(results)
    return head + "\n".join(lines) + "\n" + ("\n" + "\n".join(paired) + "\n" if paired else "")


def paired_comparison(results: dict, config: str, reference: str) -> dict:
    """``config`` against ``reference`` draw by draw (every configuration flies the same draws).

    ``diff``: mean over draws of ``mean_config - mean_reference`` (m; < 0: ``config`` better),
    ``se``: its standard error, ``wins``: the fraction of draws where ``config`` is lower.
    """
    a = np.asarray(results[config]["run_means"], dtype=float)
    b = np.asarray(results[reference]["run_means"], dtype=float)
    if a.shape != b.shape or a.size == 0:
        raise ConfigError(f"{config} and {reference} must have the same draws")
    d = a - b
    se = float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")
    return {"diff": float(d.mean()), "se": se, "wins": float(np.mean(d < 0)), "runs": int(d.size)}


def paired_lines(results: dict) -> list[str]:
    """One line per attentive configuration against the best passive one (lowest mean)."""
    passive = [c for c in ("P1", "P2", "P3") if c in results]
    if not passive:
        return []
    ref = min(passive, key=lambda c: results[c]["mean"])
    out = []
    for c in ("A1", "A2", "IG", "OMNI"):
        if c in results and len(results[c].get("run_means", [])) == len(results[ref].get("run_means", [])) > 1:
            p = paired_comparison(results, c, ref)
            out.append(f"{c} - {ref} (best passive), paired over {p['runs']} draws: {1000 * p['diff']:+.1f} mm "
                       f"+- {2000 * p['se']:.1f} (2 SE), lower in {100 * p['wins']:.0f} % of draws")
    return out


def write_results(results: dict, out: Path, table: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "results.json", results, indent=1)
    atomic_write_text(out / "table.md", table)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``linegraph experiment tank``: the table of one tank type, written to ``--out``."""
    from linegraph.apps.commandline import add_flag, comma_list, command_config, command_parser, write_config

    p = command_parser("linegraph experiment tank", __doc__.split("\n\n")[0], TankConfig)
    add_flag(p, "--type", TankConfig, "tank_type", "trajectory type", choices=TYPES)
    add_flag(p, "--runs", TankConfig, "runs", "odometry-noise draws per configuration", type=int)
    add_flag(p, "--backend", TankConfig, "backend", "estimator of the sensing configurations", choices=BACKEND_NAMES)
    add_flag(p, "--configs", TankConfig, "configs", "comma-separated configurations", type=comma_list)
    add_flag(p, "--seed0", TankConfig, "seed0", "first draw", type=int)
    add_flag(p, "--sonar", TankConfig, "sonar", "sonar in the loop: line sensor, or simulated MB2250 image -> "
             "frontend lines (none: the scenario's)", choices=tuple(SONAR_MODELS))
    p.add_argument("--out", type=Path, required=True, help="output directory (results.json, table.md, config.json)")
    p.add_argument("--jobs", type=int, default=1, help="local worker processes (-1: all cores)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:port)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    cfg = command_config(TankConfig, args)
    check_output_folder(args.out)  # before the work, not after it
    res = run_tank(cfg, args.jobs, args.scheduler, progress=not args.quiet)
    table = format_table(res)
    write_results(res, args.out, table)
    write_config(cfg, args.out)
    print(table, end="")
    print(f"wrote {args.out / 'results.json'}")
    return 0
