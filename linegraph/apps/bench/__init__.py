"""Benchmarks, each against a baseline measured in the same run (``linegraph bench NAME``).

Every benchmark module has ``main(args)``; ``args`` has ``quick`` and ``seed`` (a
:class:`BenchConfig`'s fields) and ``out`` (an optional folder for the figures' JSON).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from linegraph.jsonio import write_json


@dataclass(frozen=True)
class BenchConfig:
    """What ``linegraph bench NAME`` runs; the defaults are the full-size benchmark."""

    #: reduced sizes: a smoke run of seconds, whose figures are not the benchmark's
    quick: bool = False
    #: seed of the benchmark's random problems (the same seed, the same problems)
    seed: int = 0


def write_figures(out: Optional[str | Path], name: str, figures: Any, indent: int = 1, announce: bool = True) -> None:
    """``figures`` as ``OUT/bench_NAME.json`` (written atomically, the folder made); nothing
    when ``out`` is not given. ``announce`` prints the path written."""
    if not out:
        return
    path = Path(out) / f"bench_{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, figures, indent=indent)
    if announce:
        print(f"wrote {path}")
