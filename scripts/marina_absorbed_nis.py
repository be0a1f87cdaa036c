#!/usr/bin/env python3
"""How well the lines that association absorbs as observations of a mapped face fit that face,
against the lines it associates: a DGPS-free consistency check of ``absorb_as = "observation"``.

    python scripts/marina_absorbed_nis.py [--backend isam2] [--set KEY=VALUE ...] [--out DIR]

It runs the marina job (the defaults, or with ``--set`` items as ``linegraph marina`` takes
them; ``--out DIR`` writes its run folder) and records every line that became a constraint
(``BackendObserver.on_line``), marked when it was absorbed as an observation of a mapped face
(``BackendObserver.on_absorb``). At the final estimate, each line's normalised residual is

    NIS = r^T R^-1 r,   r = residual(x_k, m_j, z)   (docs/METHOD.md, the line model)

with ``R`` the line's own covariance (the pose's and landmark's uncertainty left out, so the
figure is an upper bound of the full NIS). A line consistent with its landmark gives about
chi2(2): mean 2, 1 % above 9.21. It prints the NIS figures and the run's DGPS-free map
columns (docs/MARINA.md, "One landmark per wall"); no DGPS figure is printed, so a selection
rule can be applied before the trajectory error is read from ``DIR/metrics.json``.
"""

from __future__ import annotations

import argparse

import numpy as np

from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina
from linegraph.config import apply_overrides
from linegraph.estimation.backends.base import BackendObserver
from linegraph.line_model import residual

CHI2_2_99 = 9.21


class AbsorbedLines(BackendObserver):
    """Every ``(k, landmark id, observation, absorbed)`` a run constrains, and its merges."""

    def __init__(self) -> None:
        self.rows: list = []
        self.merged: dict[int, int] = {}
        self.absorbed: set = set()

    def on_absorb(self, k, landmark_id, observation, use) -> None:
        if use == "observation":
            self.absorbed.add((k, landmark_id, id(observation)))

    def on_line(self, k, landmark_id, observation, new) -> None:
        self.rows.append((k, landmark_id, observation, (k, landmark_id, id(observation)) in self.absorbed))

    def on_merge(self, kept, retired) -> None:
        self.merged[retired] = kept


def nis_by_kind(recorder: AbsorbedLines, estimate) -> dict[bool, np.ndarray]:
    """NIS of each recorded line at ``estimate``, split by absorbed (True) or associated."""
    lines = {lm.id: lm.line for lm in estimate.landmarks}
    out: dict[bool, list] = {True: [], False: []}
    for k, j, obs, absorbed in recorder.rows:
        while j in recorder.merged:
            j = recorder.merged[j]
        if j in lines and k < len(estimate.poses):
            r = residual(estimate.poses[k], lines[j], obs.z)
            out[absorbed].append(float(r @ np.linalg.solve(obs.R, r)))
    return {kind: np.asarray(v) for kind, v in out.items()}


#: the DGPS-free map columns of ``metrics.json`` the selection rule reads
MAP_COLUMNS = ("map_entropy", "map_landmarks", "duplicate_pairs_10deg_3m", "duplicate_pairs_15deg_5m",
               "echo_support_1m")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", default="isam2", help="a factor graph or filter backend (default: isam2)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as linegraph marina takes it")
    p.add_argument("--out", default=None, metavar="DIR", help="write the run folder there (as linegraph marina --out)")
    a = p.parse_args(argv)
    recorder = AbsorbedLines()
    cfg = apply_overrides(MarinaJobConfig(backend_name=a.backend), a.set)
    result = run_marina(cfg, out=a.out, plot=False, progress=False, observers=[recorder])
    for kind, v in sorted(nis_by_kind(recorder, result.run.estimate).items()):
        if v.size:
            print(f"{'absorbed' if kind else 'associated'}: {v.size} lines, NIS mean {v.mean():.2f}, "
                  f"median {np.median(v):.2f}, above {CHI2_2_99} (chi2(2) 99 %) {100 * np.mean(v > CHI2_2_99):.1f} %")
    print("map: " + ", ".join(f"{key} {result.metrics[key]:.4f}" if isinstance(result.metrics[key], float)
                              else f"{key} {result.metrics[key]}" for key in MAP_COLUMNS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
