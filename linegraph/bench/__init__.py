"""Benchmarks, each against a baseline measured in the same run (``linegraph bench NAME``).

Every benchmark module has ``main(args)``; ``args`` has ``quick`` and ``seed`` (a
:class:`BenchConfig`'s fields) and ``out`` (an optional folder for the figures' JSON).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class BenchConfig:
    """What ``linegraph bench NAME`` runs; the defaults are the full-size benchmark."""

    #: reduced sizes: a smoke run of seconds, whose figures are not the benchmark's
    quick: bool = False
    #: seed of the benchmark's random problems (the same seed, the same problems)
    seed: int = 0
