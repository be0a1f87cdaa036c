"""Command-line interface: a thin adapter from arguments to library calls.

Every command parses its arguments into its typed config (:mod:`linegraph.apps.commandline`:
defaults <- ``--config FILE`` <- named flags <- ``--set KEY=VALUE``), calls one library
function and maps :class:`linegraph.errors.LinegraphError` (and ``ValueError`` / ``OSError``
from bad input) to a one-line message and exit code 2, never a traceback.

Benchmarks and experiments are registered by name as ``"module:function"``; an experiment's
function takes the remaining arguments, a benchmark's the parsed ``--quick`` / ``--seed`` /
``--out``. Modules are imported only when their command runs, so
``linegraph --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from typing import Callable, Sequence

from linegraph import __version__

BENCHMARKS: dict[str, str] = {
    "graph": "linegraph.apps.bench.graph:main",
    "scaling": "linegraph.apps.bench.scaling:main",
    "extraction": "linegraph.apps.bench.extraction:main",
    "uncertainty": "linegraph.apps.bench.uncertainty:main",
    "filters": "linegraph.apps.bench.filters:main",
    "attention": "linegraph.apps.bench.attention:main",
    "kalman": "linegraph.apps.bench.kalman:main",
    "image": "linegraph.apps.bench.image:main",
}

EXPERIMENTS: dict[str, str] = {
    "compare": "linegraph.apps.experiments.compare:main",
    "phd-vs-kf": "linegraph.apps.experiments.phd_vs_kf:main",
    "tank": "linegraph.apps.experiments.tank:main",
    "pier": "linegraph.apps.experiments.pier:main",
    "select": "linegraph.apps.studies.marina_select:main",
    "harbour-bag": "linegraph.apps.experiments.harbour_bag:main",
}

COMMANDS: dict[str, str] = {
    "simulate": "simulate the scenario, run SLAM on it and write results (linegraph simulate --help)",
    "marina": "SLAM on the St. Pere Pescador marina log (linegraph marina --help)",
    "scenarios": "list the simulated scenarios shipped with the package",
    "run": "SLAM on a ROS 1 / ROS 2 bag of your own vehicle (linegraph run --bag PATH --config vehicle.toml)",
    "ros": "the SLAM as a ROS 1 node, live on the vehicle (linegraph ros --config vehicle.toml --out DIR)",
    "bag-info": "the topics, message types, rates and time span of a ROS 1 / ROS 2 bag (linegraph bag-info PATH)",
    "bench": f"benchmarks, each against a baseline measured in the same run: {', '.join(BENCHMARKS)}",
    "experiment": f"experiments of the thesis and studies: {', '.join(EXPERIMENTS)}",
}


class CliError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def _resolve(target: str) -> Callable:
    module_name, func_name = target.split(":")
    return getattr(importlib.import_module(module_name), func_name)


def _top_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="linegraph", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Factor-graph SLAM with sonar line landmarks (iSAM2, batch, EKF, UKF, dead reckoning).",
        epilog="commands:\n" + "\n".join(f"  {k:<11} {v}" for k, v in COMMANDS.items())
        + "\n\nEvery command takes --config FILE (TOML or JSON) and --set KEY=VALUE; "
          "'linegraph COMMAND --help' lists every default.")
    p.add_argument("--version", action="version", version=f"linegraph {__version__}")
    p.add_argument("command", nargs="?", choices=sorted(COMMANDS), metavar="COMMAND")
    p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return p


def _job_flags(p: argparse.ArgumentParser, out_help: str = "output folder", out_required: bool = True) -> None:
    p.add_argument("--out", required=out_required, default=None, help=out_help)
    p.add_argument("--no-plot", action="store_true", help="skip the PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def simulate_main(argv: Sequence[str]) -> int:
    """``linegraph simulate``: one backend on a simulated scenario."""
    from linegraph.estimation.backends import BACKEND_NAMES
    from linegraph.apps.commandline import add_flag, command_config, command_parser
    from linegraph.apps.jobs.simulate import SENSORS, SimulateConfig, run_simulation

    p = command_parser("linegraph simulate", "Run SLAM on a simulated scenario and write the results.", SimulateConfig)
    add_flag(p, "--scenario", SimulateConfig, "scenario", "scenario name ('linegraph scenarios') or JSON path")
    add_flag(p, "--backend", SimulateConfig, "backend_name", "estimator", choices=BACKEND_NAMES)
    add_flag(p, "--sensor", SimulateConfig, "sensor", "line sensor, or images through the frontend", choices=SENSORS)
    add_flag(p, "--observation-model", SimulateConfig, "backend.filter.observation_model",
             "filters only: 'single' disables the sign-flip logic (to show why it fails)", choices=("full", "single"))
    add_flag(p, "--seed", SimulateConfig, "seed", "random seed", type=int)
    _job_flags(p)
    args = p.parse_args(argv)
    cfg = command_config(SimulateConfig, args)
    m = run_simulation(cfg, out=args.out, plot=not args.no_plot, progress=not args.quiet).metrics
    keys = ("xy_error_mean", "xy_error_max", "xy_error_rmse", "landmarks", "runtime_s")
    print(json.dumps({k: m[k] for k in keys}))
    print(f"results written to {args.out}")
    return 0


def marina_main(argv: Sequence[str]) -> int:
    """``linegraph marina``: one backend on the marina log, against DGPS."""
    from linegraph.estimation.backends import BACKEND_NAMES
    from linegraph.apps.commandline import add_flag, command_config, command_parser
    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina

    p = command_parser("linegraph marina", "SLAM on the St. Pere Pescador marina log, evaluated against DGPS.",
                       MarinaJobConfig)
    add_flag(p, "--backend", MarinaJobConfig, "backend_name", "estimator", choices=BACKEND_NAMES)
    add_flag(p, "--data", MarinaJobConfig, "data",
             "another bundle folder, or a folder with the original st_pere_pescador/ and "
             "st_pere_pescador_keyframe_pcd/ (none: the bundled copy)")
    _job_flags(p)
    args = p.parse_args(argv)
    cfg = command_config(MarinaJobConfig, args)
    m = run_marina(cfg, out=args.out, plot=not args.no_plot, progress=not args.quiet).metrics
    keys = ["xy_error_mean", "xy_error_std", "xy_error_max", "xy_error_rmse", "dr_xy_error_mean",
            "ratio_to_dr_mean", "xy_error_window_fit_mean", "xy_error_window_fit_max", "runtime_s",
            "realtime_factor", "keyframes", "landmarks", "map_entropy"]
    fit = f"fit={m['fit'].replace(' ', '_')} " if "fit" in m else ""
    print(fit + " ".join(f"{k}={m[k]:.3g}" for k in keys if k in m))
    print(f"results written to {args.out}")
    return 0


def run_main(argv: Sequence[str]) -> int:
    """``linegraph run``: one backend on a bag, with the vehicle config."""
    from linegraph.estimation.backends import BACKEND_NAMES
    from linegraph.apps.commandline import add_flag, command_config, command_parser
    from linegraph.apps.jobs.run import RunConfig, dry_run, run_bag

    p = command_parser("linegraph run", "SLAM on a ROS 1 bag, a ROS 2 bag folder (sqlite3 or MCAP) or a single "
                       ".mcap / .db3 file; the vehicle config (--config vehicle.toml) names the topics and the "
                       "sonar's mounting (docs/OWN_DATA.md).", RunConfig)
    p.add_argument("--bag", required=True, help="the bag")
    add_flag(p, "--backend", RunConfig, "backend_name", "estimator", choices=BACKEND_NAMES)
    p.add_argument("--online", action="store_true",
                   help="replay the bag message by message through the online API and report latency")
    p.add_argument("--dry-run", action="store_true", help="list the bag's topics and the ones the config uses; run nothing")
    _job_flags(p, "output folder (required unless --dry-run)", out_required=False)
    args = p.parse_args(argv)
    cfg = command_config(RunConfig, args)
    if args.dry_run:
        print(dry_run(cfg, args.bag))
        return 0
    if not args.out:
        raise CliError("--out is required (or --dry-run)")
    m = run_bag(cfg, args.bag, out=args.out, plot=not args.no_plot, progress=not args.quiet, online=args.online).metrics
    keys = ["xy_error_mean", "xy_error_max", "dr_xy_error_mean", "ratio_to_dr_mean", "keyframes", "landmarks",
            "odometry_scale", "runtime_s", "realtime_factor", "latency_keyframe_ms_median", "latency_keyframe_ms_p95",
            "latency_keyframe_ms_max"]
    print(" ".join(f"{k}={m[k]:.3g}" for k in keys if k in m))
    print(f"results written to {args.out}")
    return 0


def ros_main(argv: Sequence[str]) -> int:
    """``linegraph ros``: the SLAM as a ROS 1 node until SIGINT, then the run folder."""
    from linegraph.estimation.backends import BACKEND_NAMES
    from linegraph.apps.commandline import add_flag, command_config, command_parser
    from linegraph.apps.ros.config import RosConfig
    from linegraph.apps.ros.rospy_node import run_node

    p = command_parser("linegraph ros", "The SLAM as a ROS 1 node (rospy from Debian's packages): subscribes to the "
                       "vehicle config's topics, publishes pose, path, walls and diagnostics under /linegraph/, and "
                       "on SIGINT writes the run folder of 'linegraph run --online' to --out.", RosConfig)
    add_flag(p, "--backend", RosConfig, "backend_name", "estimator", choices=BACKEND_NAMES)
    p.add_argument("--out", required=True, help="run folder written on shutdown")
    p.add_argument("--no-plot", action="store_true", help="skip the PNGs")
    args = p.parse_args(argv)
    cfg = command_config(RosConfig, args)
    m = run_node(cfg, args.out, plot=not args.no_plot).metrics
    keys = ["xy_error_mean", "dr_xy_error_mean", "keyframes", "landmarks", "sonar_frames_dropped",
            "latency_keyframe_ms_median", "latency_keyframe_ms_p95", "latency_keyframe_ms_max"]
    print(" ".join(f"{k}={m[k]:.3g}" for k in keys if k in m))
    print(f"results written to {args.out}")
    return 0


def scenarios_main(argv: Sequence[str]) -> int:
    """``linegraph scenarios``: every shipped scenario with its description."""
    from linegraph.apps.commandline import command_parser
    from linegraph.sources.sim.world import available_maps, load_map

    command_parser("linegraph scenarios", "List the simulated scenarios shipped with the package.").parse_args(argv)
    for name in available_maps():
        m = load_map(name)
        kind = "trajectory" if "trajectory" in m.extra else "map only"
        print(f"{name:<22} {len(m):>4} walls  {kind:<10}  {m.description.splitlines()[0] if m.description else ''}")
    return 0


def bag_info_main(argv: Sequence[str]) -> int:
    """``linegraph bag-info PATH``: what a bag holds, to write a vehicle config from."""
    from linegraph.sources.bags import bag_info
    from linegraph.apps.commandline import command_parser

    p = command_parser("linegraph bag-info", "The topics, message types, rates and time span of a ROS 1 bag, "
                       "a ROS 2 bag folder (sqlite3 or MCAP) or a single .mcap / .db3 file.")
    p.add_argument("path", help="the bag")
    args = p.parse_args(argv)
    print(bag_info(args.path).format())
    return 0


def _registered(table: dict[str, str], what: str, argv: Sequence[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(f"usage: linegraph {what} NAME [options]\n\n{what}s: {', '.join(table)}\n"
              f"'linegraph {what} NAME --help' lists each one's options and defaults.")
        return 0 if argv else 2
    if argv[0] not in table:
        raise CliError(f"unknown {what} {argv[0]!r}; choose from {', '.join(table)}")
    return int(_resolve(table[argv[0]])(list(argv[1:])) or 0)


def bench_main(argv: Sequence[str]) -> int:
    """``linegraph bench NAME``: one benchmark, printing its figures beside a same-run baseline."""
    from linegraph.apps.bench import BenchConfig
    from linegraph.apps.commandline import add_flag, command_config, command_parser, write_config

    p = command_parser("linegraph bench", "Benchmarks, each against a baseline measured in the same run.", BenchConfig)
    p.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    add_flag(p, "--quick", BenchConfig, "quick", "reduced sizes (smoke run)", action="store_const", const=True)
    add_flag(p, "--seed", BenchConfig, "seed", "seed of the benchmark's random problems", type=int)
    p.add_argument("--out", default=None, help="optional folder for a JSON of the figures and config.json")
    p.add_argument("--speed-only", action="store_true", help="bench image only: just its timing section")
    args = p.parse_args(argv)
    if args.speed_only and args.name != "image":
        from linegraph.errors import ConfigError
        raise ConfigError(f"--speed-only applies to 'bench image' only, not {args.name!r}")
    cfg = command_config(BenchConfig, args)
    if args.out:
        from linegraph.outdir import check_output_folder
        check_output_folder(args.out)
        write_config(cfg, args.out)
    # the benchmark modules read quick / seed / out (and bench image speed_only) as attributes
    run_args = argparse.Namespace(quick=cfg.quick, seed=cfg.seed, out=args.out, speed_only=args.speed_only)
    return int(_resolve(BENCHMARKS[args.name])(run_args) or 0)


def _run(command: str, rest: Sequence[str]) -> int:
    mains = {"simulate": simulate_main, "marina": marina_main, "scenarios": scenarios_main, "run": run_main,
             "ros": ros_main, "bag-info": bag_info_main, "bench": bench_main}
    if command in mains:
        return mains[command](rest)
    return _registered(EXPERIMENTS, "experiment", rest)


def main(argv: Sequence[str] | None = None) -> int:
    """Exit codes: 0 done, 2 bad input or settings (one line on stderr), 130 interrupted, 1 a bug
    (one line too; ``LINEGRAPH_DEBUG=1`` shows the traceback)."""
    parser = _top_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from linegraph.errors import LinegraphError, one_line

    try:
        return _run(args.command, args.rest)
    except (CliError, LinegraphError, ValueError, OSError) as exc:
        print(f"linegraph: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("linegraph: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: say so in one line instead of a traceback, unless asked
        if os.environ.get("LINEGRAPH_DEBUG"):
            raise
        print(f"linegraph: internal error ({type(exc).__name__}): {one_line(exc)} "
              "-- please report it; LINEGRAPH_DEBUG=1 shows the traceback", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
