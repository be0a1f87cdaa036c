"""Tank experiment (SPEC section 6, "Attention, tank"): DR and the sensor configurations.

``linegraph experiment tank --type {I,II,III} --runs N --backend ukf --out DIR`` flies the
4 m x 3 m tank scenario ``tank_<type>`` (``linegraph/scenarios/tank_*.json``) ``N`` times
(draws = seeds ``seed0 .. seed0 + N - 1``) with every configuration -- ``DR`` (dead
reckoning), ``P1`` ``P2`` ``P3`` (passive), ``A1`` ``A2`` (attentive) and ``IG`` (the
information-driven policy, beyond the thesis) -- in the PTU-aware closed loop of
:mod:`linegraph.experiments.closed_loop`. Draw ``s`` has the same odometry noise and the same
per-frame line-noise streams under every configuration. It writes

* ``DIR/results.json``: one key per configuration with ``mean``, ``std``, ``max`` XY error (m)
  and ``frames_with_lines`` (see :func:`~linegraph.experiments.closed_loop.aggregate`), plus
  ``meta`` (scenario, backend, seeds, settings);
* ``DIR/table.md``: the table beside the thesis's (``REFERENCE_RESULTS.md``).

Runs go across local cores with ``--jobs`` (joblib) or to a Dask cluster with ``--scheduler``.
``--sonar multibeam`` replaces the line sensor by the full image chain (a simulated MB2250 frame
through the frontend), see :func:`~linegraph.experiments.closed_loop.sonar_sampler`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.errors import ConfigError

TYPES = ("I", "II", "III")
SONAR_MODELS = {"lines": "line sensor (linegraph.sim.line_sensor) sampled at the PTU's reached pan",
                "multibeam": "simulated MB2250 image (77 deg, 4 m) -> first-peak points -> split and merge lines, "
                             "sampled at the PTU's reached pan"}
TANK_CONFIGS = ("DR", "P1", "P2", "P3", "A1", "A2", "IG")

#: The thesis's UKF tank tables (REFERENCE_RESULTS.md): config -> (DR mean, UKF mean, DR std, UKF std, DR max, UKF max).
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
             backends: Optional[dict] = None, sonar: Optional[str] = None) -> dict[str, list[dict]]:
    """Run every (configuration, seed) once; returns ``{config: [run summary, ...]}`` in seed order.

    ``backends`` maps a configuration to its own backend (default ``backend`` for all;
    ``DR`` always uses dead reckoning). Tasks are independent, so any scheduling gives the
    same numbers. ``sonar`` overrides the scenario's sonar model (``"lines"``, ``"multibeam"``).
    """
    from linegraph.experiments.closed_loop import loop_task
    from linegraph.experiments._parallel import run_tasks

    tasks = [(scenario, c, (backends or {}).get(c, backend), int(s), overrides, sonar) for c in configs for s in seeds]
    out = run_tasks(loop_task, tasks, jobs=jobs, scheduler=scheduler, client=client)
    res: dict[str, list[dict]] = {c: [] for c in configs}
    for (_, c, *_), r in zip(tasks, out):
        res[c].append(r)
    return res


def run_tank(tank_type: str = "I", runs: int = 20, backend: str = "ukf", configs: Sequence[str] = TANK_CONFIGS,
             seed0: int = 0, jobs: int = 1, scheduler: Optional[str] = None, client: Any = None,
             overrides: Optional[dict] = None, sonar: Optional[str] = None) -> dict:
    """The tank table as a dict: ``{config: aggregate, ..., "meta": {...}}``."""
    from linegraph.experiments.closed_loop import ALL_CONFIGS, aggregate, load_active

    if tank_type not in TYPES:
        raise ConfigError(f"tank type must be one of {', '.join(TYPES)}, got {tank_type!r}")
    if int(runs) < 1:
        raise ConfigError(f"--runs must be >= 1, got {runs}")
    bad = [c for c in configs if c not in ALL_CONFIGS]
    if bad:
        raise ConfigError(f"unknown configuration(s) {bad}; choose from {', '.join(ALL_CONFIGS)}")
    seeds = list(range(int(seed0), int(seed0) + int(runs)))
    t0 = time.perf_counter()
    raw = run_grid(f"tank_{tank_type}", configs, backend, seeds, jobs, scheduler, client, overrides, sonar=sonar)
    out: dict[str, Any] = {c: aggregate(raw[c]) for c in configs}
    out["meta"] = {"experiment": "tank", "type": tank_type, "scenario": f"tank_{tank_type}", "backend": backend,
                   "runs": int(runs), "seeds": seeds, "configs": list(configs), "overrides": overrides or {},
                   "sonar_model": SONAR_MODELS[sonar or load_active(f"tank_{tank_type}").sonar],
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
    (out / "results.json").write_text(json.dumps(results, indent=1))
    (out / "table.md").write_text(table)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="linegraph experiment tank", description=__doc__.split("\n\n")[0])
    p.add_argument("--type", dest="tank_type", choices=TYPES, default="I", help="trajectory type")
    p.add_argument("--runs", type=int, default=20, help="odometry-noise draws per configuration")
    p.add_argument("--backend", default="ukf", help="dr, ekf, ukf, isam2 or batch")
    p.add_argument("--out", type=Path, required=True, help="output directory (results.json, table.md)")
    p.add_argument("--jobs", type=int, default=1, help="local worker processes (-1: all cores)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:port)")
    p.add_argument("--configs", default=",".join(TANK_CONFIGS), help="comma-separated configurations")
    p.add_argument("--seed0", type=int, default=0, help="first draw")
    p.add_argument("--sonar", choices=("lines", "multibeam"), default=None,
                   help="sonar in the loop: line sensor, or simulated MB2250 image -> frontend lines "
                        "(default: the scenario's, lines)")
    return p


def main(argv: Optional[list[str]] = None) -> int:
    args = _parser().parse_args(argv)
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    res = run_tank(args.tank_type, args.runs, args.backend, configs, args.seed0, args.jobs, args.scheduler,
                   sonar=args.sonar)
    table = format_table(res)
    write_results(res, args.out, table)
    print(table, end="")
    print(f"wrote {args.out / 'results.json'}")
    return 0
