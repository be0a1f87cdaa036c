"""CLI command bodies: turn parsed arguments into a config, call the library, report."""

from __future__ import annotations

import argparse
import json


def simulate_command(args: argparse.Namespace) -> int:
    from linegraph.pipeline import SimulationRunConfig, run_simulation

    cfg = SimulationRunConfig(scenario=args.scenario, backend=args.backend, seed=args.seed, sensor=args.sensor,
                              observation_model=args.observation_model, plot=not args.no_plot,
                              progress=not args.quiet)
    res = run_simulation(cfg, out=args.out)
    m = res.metrics
    keys = ("xy_error_mean", "xy_error_max", "xy_error_rmse", "landmarks", "runtime_s")
    print(json.dumps({k: m[k] for k in keys}, indent=None))
    print(f"results written to {args.out}")
    return 0
