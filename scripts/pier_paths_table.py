"""The pier table of the two closed-loop paths side by side, from their results.json:

    linegraph experiment pier --scenario attention_X --runs 5 --backends isam2 --path direct --out D/X_direct
    linegraph experiment pier --scenario attention_X --runs 5 --backends isam2 --path messages --out D/X_messages
    python scripts/pier_paths_table.py D [--piers A,B,C,D] [--backend isam2]

One row per pier and configuration (DR, then FWD and the compared ones): each path's mean XY
error and its standard deviation over the draws, their difference, and whether it is within
the spread (|messages - direct| at most the direct path's std over draws).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def rows(direct: dict, messages: dict, backend: str):
    """``(config, (mean, std) direct, (mean, std) messages)`` for DR and every compared config."""
    def stats(d: dict, config: str):
        s = d["passive"]["DR"] if config == "DR" else d["configs"][config][backend]
        return float(s["mean"]), float(s["std"])

    for config in ["DR"] + list(direct["meta"]["compare"]):
        yield config, stats(direct, config), stats(messages, config)


def table(root: Path, piers: list[str], backend: str) -> str:
    out = [f"{backend}, mean XY error over the draws; within the spread: |messages - direct| <= the direct std",
           "", "| pier | policy | direct mean (m) | direct std (m) | messages mean (m) | messages std (m) | "
           "messages - direct (m) | within the spread |", "|---|---|---|---|---|---|---|---|"]
    for pier in piers:
        d = json.loads((root / f"{pier}_direct" / "results.json").read_text())
        m = json.loads((root / f"{pier}_messages" / "results.json").read_text())
        for config, (dm, ds), (mm, ms) in rows(d, m, backend):
            within = "yes" if abs(mm - dm) <= ds + 5e-4 else "no"  # the table's own 3-decimal rounding
            out.append(f"| {pier} | {config} | {dm:.2f} | {ds:.2f} | {mm:.2f} | {ms:.2f} | {mm - dm:+.2f} | {within} |")
    return "\n".join(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", type=Path, help="folder holding X_direct/ and X_messages/ for each pier X")
    p.add_argument("--piers", default="A,B,C,D")
    p.add_argument("--backend", default="isam2")
    a = p.parse_args()
    print(table(a.root, a.piers.split(","), a.backend))


if __name__ == "__main__":
    main()
