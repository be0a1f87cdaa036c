"""``linegraph experiment harbour-bag``: a new user's first bag, simulated, through ``linegraph run``.

Writes the simulated harbour survey (:mod:`linegraph.sources.sim.harbour_bag`: 30-m multibeam or MSIS,
a compass drifting 4 deg while claiming 1 deg, a DVL 3 % fast) as a bag with the minimal
vehicle config beside it, then runs it as a user would -- ``linegraph run`` offline and with
``--online`` -- and prints, per sonar, the errors against the bag's truth beside dead
reckoning's, the landmarks for the 15 walls, the wall time of each command and the online
latency of the calls that make a keyframe. ``--laps 2`` is a survey of about 15 minutes.

Outputs in ``DIR``: ``<sonar>.bag`` (or the ROS 2 folder), ``vehicle.toml``, the run folders
``<sonar>_offline/`` and ``<sonar>_online/``, ``results.json`` and ``config.json``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

from linegraph.sources.bags import FORMATS
from linegraph.apps.commandline import add_flag, command_config, command_parser, comma_list, write_config
from linegraph.errors import ConfigError
from linegraph.jsonio import dumps
from linegraph.outdir import atomic_write_text, check_output_folder
from linegraph.sources.sim.harbour_bag import SONARS as SIM_SONARS
from linegraph.sources.sim.harbour_bag import HarbourBagConfig, minimal_config_toml, write_harbour_bag

#: the sonars a run may use; the default pair is the LaserScan ones
SONARS = SIM_SONARS


@dataclass(frozen=True)
class HarbourBagExperimentConfig:
    """What ``linegraph experiment harbour-bag`` runs."""

    #: laps of the harbour (one is 447 s of survey; two about 15 minutes)
    laps: int = 2
    #: which simulated sonars get a bag and a run
    sonars: tuple[str, ...] = ("multibeam", "msis")
    #: bag storage: ros1, sqlite3 or mcap
    fmt: str = "ros1"
    #: seed of every noise draw of the bag
    seed: int = 0
    #: estimator of the runs
    backend_name: str = "isam2"
    #: beams of the multibeam and of the FLS (real heads: 256-1024)
    beams: int = 256
    #: topics silent over stretches of the survey, ``[[role, from_s, to_s], ...]`` (HarbourBagConfig.outages)
    outages: tuple[tuple[str, float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.laps < 1 or self.fmt not in FORMATS or not set(self.sonars) <= set(SONARS) or not self.sonars:
            raise ConfigError(f"laps >= 1, fmt one of {FORMATS}, sonars among {SONARS}")


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


def _timed_run(bag: Path, toml: Path, out: Path, backend: str, online: bool) -> tuple[float, dict]:
    """``linegraph run`` as a user types it, in a fresh process: wall time (s) and metrics."""
    cmd = [sys.executable, "-m", "linegraph.apps.cli", "run", "--bag", str(bag), "--config", str(toml),
           "--backend", backend, "--out", str(out), "--quiet", "--no-plot"] + (["--online"] if online else [])
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if done.returncode != 0:
        raise ConfigError(f"linegraph run failed on {bag}: {done.stderr.strip()[-300:]}")
    return wall, json.loads((out / "metrics.json").read_text())


def run_experiment(cfg: HarbourBagExperimentConfig, out: Path) -> dict:
    """Write the bags and run them (module docstring); the results by sonar."""
    out.mkdir(parents=True, exist_ok=True)
    toml = out / "vehicle.toml"
    atomic_write_text(toml, minimal_config_toml())
    results = {}
    for sonar in cfg.sonars:
        bag_cfg = replace(HarbourBagConfig(), laps=cfg.laps, sonar=sonar, seed=cfg.seed, beams=cfg.beams,
                          outages=tuple(tuple(o) for o in cfg.outages))
        target = out / (f"{sonar}.bag" if cfg.fmt == "ros1" else sonar)
        _remove(target)  # a previous run's bag: the writer never overwrites
        bag = write_harbour_bag(target, cfg.fmt, bag_cfg)
        off_s, off = _timed_run(bag, toml, out / f"{sonar}_offline", cfg.backend_name, online=False)
        on_s, on = _timed_run(bag, toml, out / f"{sonar}_online", cfg.backend_name, online=True)
        results[sonar] = {"survey_s": off["duration_s"], "xy_error_mean": off["xy_error_mean"],
                          "xy_error_max": off["xy_error_max"], "dr_xy_error_mean": off["dr_xy_error_mean"],
                          "ratio_to_dr_mean": off["ratio_to_dr_mean"], "landmarks": off["landmarks"],
                          "keyframes": off["keyframes"], "run_wall_s": off_s, "online_wall_s": on_s,
                          "xy_error_coverage": off.get("xy_error_coverage"),
                          **{k: v for k, v in on.items() if k.startswith("latency_keyframe_ms")}}
    return results


def format_table(results: dict, walls: int = 15) -> str:
    head = ("| sonar | survey [s] | iSAM2 mean / max [m] | DR mean [m] | ratio | landmarks (walls) | "
            "`run` wall [s] | `run --online` wall [s] | keyframe latency median / p95 / max [ms] |")
    rows = [head, "|" + "---|" * 9]
    for sonar, r in results.items():
        rows.append(f"| {sonar} | {r['survey_s']:.0f} | {r['xy_error_mean']:.3f} / {r['xy_error_max']:.3f} | "
                    f"{r['dr_xy_error_mean']:.2f} | {r['ratio_to_dr_mean']:.3f} | {r['landmarks']} ({walls}) | "
                    f"{r['run_wall_s']:.1f} | {r['online_wall_s']:.1f} | {r['latency_keyframe_ms_median']:.1f} / "
                    f"{r['latency_keyframe_ms_p95']:.1f} / {r['latency_keyframe_ms_max']:.0f} |")
    return "\n".join(rows)


def main(argv: Sequence[str]) -> int:
    p = command_parser("linegraph experiment harbour-bag", __doc__.splitlines()[0], HarbourBagExperimentConfig)
    add_flag(p, "--laps", HarbourBagExperimentConfig, "laps", "laps of the harbour", type=int)
    add_flag(p, "--sonars", HarbourBagExperimentConfig, "sonars", "comma list of sonars", type=comma_list)
    add_flag(p, "--fmt", HarbourBagExperimentConfig, "fmt", "bag storage", choices=FORMATS)
    add_flag(p, "--seed", HarbourBagExperimentConfig, "seed", "seed of the bag's noise", type=int)
    p.add_argument("--out", required=True, help="output folder (bags, run folders, results.json)")
    args = p.parse_args(argv)
    cfg = command_config(HarbourBagExperimentConfig, args)
    out = Path(args.out)
    check_output_folder(out)
    results = run_experiment(cfg, out)
    write_config(cfg, out)
    atomic_write_text(out / "results.json", dumps(results, indent=2) + "\n")
    print(format_table(results))
    return 0
