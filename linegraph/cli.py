"""Command-line interface: a thin adapter from arguments to library calls.

Every command parses its arguments, builds a config, calls one library function and maps
:class:`linegraph.errors.LinegraphError` (and ``ValueError`` from bad input) to a one-line
message and exit code 2, never a traceback.

Benchmarks are registered by name in :data:`BENCHMARKS` as ``"module:function"``; the
function takes the parsed ``argparse.Namespace`` and returns an exit code. Modules are
imported only when their command runs, so ``linegraph --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Callable, Sequence

from linegraph import __version__

BENCHMARKS: dict[str, str] = {
    "graph": "linegraph.bench.graph:main",
    "extraction": "linegraph.bench.extraction:main",
    "uncertainty": "linegraph.bench.uncertainty:main",
    "filters": "linegraph.bench.filters:main",
    "attention": "linegraph.bench.attention:main",
}

EXPERIMENTS: dict[str, str] = {
    "compare": "linegraph.experiments.compare:main",
    "phd-vs-kf": "linegraph.experiments.phd_vs_kf:main",
    "tank": "linegraph.experiments.tank:main",
    "pier": "linegraph.experiments.pier:main",
}

BACKENDS = ("dr", "isam2", "batch", "ekf", "ukf")


class CliError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def _resolve(target: str) -> Callable:
    module_name, func_name = target.split(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("linegraph"):
            raise CliError(f"this command is not available in linegraph {__version__} yet ({module_name})") from exc
        raise
    return getattr(module, func_name)


def _add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="run SLAM on a simulated scenario and write results")
    p.add_argument("--scenario", default="loop", help="scenario name (see linegraph.sim.scenarios) [loop]")
    p.add_argument("--backend", default="isam2", choices=BACKENDS, help="estimator [isam2]")
    p.add_argument("--sensor", default="lines", choices=("lines", "multibeam"),
                   help="'lines': a line sensor; 'multibeam': simulated sonar images through the frontend [lines]")
    p.add_argument("--observation-model", default="full", choices=("full", "single"),
                   help="filters only: 'single' disables the sign-flip logic (to show why it fails)")
    p.add_argument("--seed", type=int, default=1, help="random seed [1]")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_bench(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks, each against a baseline measured in the same run")
    p.add_argument("name", choices=sorted(BENCHMARKS), help="which benchmark")
    p.add_argument("--quick", action="store_true", help="reduced sizes (smoke run)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="optional folder for a JSON of the figures")


def _add_experiment(sub) -> None:
    p = sub.add_parser("experiment", help="reproduce an experiment of the thesis")
    p.add_argument("name", choices=sorted(EXPERIMENTS))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="experiment options (see 'linegraph experiment NAME --help')")


def _add_marina(sub) -> None:
    p = sub.add_parser("marina", help="SLAM on the St. Pere Pescador marina log")
    p.add_argument("--backend", default="isam2", choices=BACKENDS)
    p.add_argument("--data", default=None,
                   help="another bundle folder, or a folder with the original st_pere_pescador/ and "
                        "st_pere_pescador_keyframe_pcd/ (default: the bundled copy)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-plot", action="store_true", help="skip the PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="linegraph",
        description="Factor-graph SLAM with sonar line landmarks (iSAM2, batch, EKF, UKF, dead reckoning).",
    )
    parser.add_argument("--version", action="version", version=f"linegraph {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate(sub)
    _add_bench(sub)
    _add_experiment(sub)
    _add_marina(sub)
    return parser


def _run(args: argparse.Namespace) -> int:
    if args.command == "simulate":
        from linegraph.commands import simulate_command

        return simulate_command(args)
    if args.command == "bench":
        return int(_resolve(BENCHMARKS[args.name])(args) or 0)
    if args.command == "experiment":
        return int(_resolve(EXPERIMENTS[args.name])(args.rest) or 0)
    if args.command == "marina":
        return int(_resolve("linegraph.marina.run:main")(args) or 0)
    raise CliError(f"unknown command {args.command!r}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    from linegraph.errors import LinegraphError

    try:
        return _run(args)
    except (CliError, LinegraphError, ValueError, OSError) as exc:
        print(f"linegraph: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("linegraph: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
