"""Memory of OnlineSlam over a long simulated survey, with and without keep_history.

Writes a harbour bag of ``--laps`` laps (about 7.4 minutes each; MSIS or multibeam), feeds its
samples through :class:`linegraph.apps.online.OnlineSlam` as ``linegraph run --online`` does, and
after every simulated minute records the Python heap (tracemalloc: Python objects and numpy
arrays, not GTSAM's C++ graph) and the process RSS (everything, the graph included). Prints the
growth per minute after ``--warmup`` minutes (a least-squares slope), and the heap growth over
that span by source file: the backend's and the keyframe record's grow with the keyframes by
nature, anything else grows with the messages.

    PYTHONPATH=$PWD python scripts/online_memory.py --laps 8 --sonar msis
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np

from linegraph.config import from_dict
from linegraph.apps.jobs.run import RunConfig
from linegraph.apps.online import OnlineSlam
from linegraph.sources.sim.harbour_bag import TOPICS, HarbourBagConfig, write_harbour_bag
from linegraph.sources.vehicle.source import read_bag_samples


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 2 ** 20


def measure(bag: Path, keep_history: bool, warmup: float) -> dict:
    cfg = from_dict(RunConfig, {"topics": TOPICS})
    slam = OnlineSlam(cfg.vehicle, cfg.backend_name, cfg.backend, keep_history=keep_history)
    tracemalloc.start()
    rows, t0, next_minute, first = [], None, 0.0, None
    for role, sample in read_bag_samples(bag, cfg.vehicle):
        t0 = sample.t if t0 is None else t0
        minute = (sample.t - t0) / 60.0
        if minute >= next_minute:
            rows.append((minute, tracemalloc.get_traced_memory()[0] / 2 ** 20, _rss_mb(), len(slam.record.times)))
            if first is None and minute >= warmup:
                first = tracemalloc.take_snapshot()
            next_minute += 1.0
        slam.add_sample(role, sample)
    last = tracemalloc.take_snapshot()
    tracemalloc.stop()
    a = np.array([r for r in rows if r[0] >= warmup])
    by_file = [(s.traceback[0].filename.split("linegraph/")[-1], s.size_diff / 2 ** 10)
               for s in last.compare_to(first, "filename")[:8]]
    keyframes = a[-1, 3] - a[0, 3]
    return {"minutes": a[-1, 0] - a[0, 0], "heap_mb_per_min": np.polyfit(a[:, 0], a[:, 1], 1)[0],
            "rss_mb_per_min": np.polyfit(a[:, 0], a[:, 2], 1)[0], "keyframes": keyframes,
            "heap_start_end_mb": (a[0, 1], a[-1, 1]), "rss_start_end_mb": (a[0, 2], a[-1, 2]), "by_file_kb": by_file}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=8)
    ap.add_argument("--sonar", choices=("msis", "multibeam"), default="msis")
    ap.add_argument("--warmup", type=float, default=5.0, help="minutes left out of the fit")
    ap.add_argument("--bag", type=Path, help="an existing bag instead of writing one")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bag = args.bag or write_harbour_bag(Path(tmp) / "long.bag", "ros1",
                                            HarbourBagConfig(laps=args.laps, sonar=args.sonar, seed=3))
        for keep in (False, True):
            m = measure(bag, keep, args.warmup)
            print(f"keep_history={keep}: over {m['minutes']:.0f} min after {args.warmup:g} min of warm-up, "
                  f"{m['keyframes']:.0f} keyframes: Python heap {m['heap_mb_per_min'] * 1e3:.1f} kB/min "
                  f"({m['heap_start_end_mb'][0]:.1f} -> {m['heap_start_end_mb'][1]:.1f} MB), RSS "
                  f"{m['rss_mb_per_min'] * 1e3:.1f} kB/min ({m['rss_start_end_mb'][0]:.0f} -> "
                  f"{m['rss_start_end_mb'][1]:.0f} MB)")
            for name, kb in m["by_file_kb"]:
                print(f"    {kb:+9.1f} kB  {name}")


if __name__ == "__main__":
    main()
