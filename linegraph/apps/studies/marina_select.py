"""DGPS-free model selection on the marina log: ``linegraph experiment select --out DIR``.

Candidates (iSAM2, everything else at the base :class:`~linegraph.apps.jobs.marina.MarinaJobConfig`:
the defaults, or a marina run's ``config.json`` given with ``--config``): the extractor's
``marina.scan.lines.min_length`` and the joint DVL scale prior
``backend.graph.odometry_scale_sigma`` (None = no scale estimated), varied one at a time from
the base (:class:`SelectConfig` ``min_lengths`` / ``scale_sigmas``), then the 2 x 2 cross of
the two best values of each. Each candidate is scored by the **map entropy** of its final
trajectory (:func:`linegraph.sources.marina.consistency.trajectory_map_entropy`, 0.5-m cells; the
0.25-m figure is reported beside it): the winner is the minimum. The selection is made from
the DGPS-free fields only; the DGPS errors are attached to the table afterwards, for the
reader.

Also reported per candidate, as a sanity check that the winner did not "sharpen" the map by
an artefact: landmarks (reported / created), line factors, and the NIS ``e^T R^-1 e`` of every
line factor at the final solution (median, mean, share beyond chi2(2) 99 % = 9.21), and the
estimated scale. For the winner, the entropy's grid-phase noise (the whole trajectory shifted
by fractions of a cell) gives the size of a difference that means nothing. Two further checks,
not used to select: the entropy averaged over four grid phases, and the entropy of the first
and of the second half of the log's keyframes on their own (does the ranking hold in both?).

Outputs: ``DIR/selection.json``, ``DIR/selection.md``, ``DIR/runs/<name>/`` (each run's files),
``DIR/config.json`` (the :class:`SelectConfig`; ``--config`` of it repeats the study).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, fields, replace
from types import SimpleNamespace
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BackendObserver
from linegraph.errors import ConfigError
from linegraph.apps.experiments._parallel import run_tasks
from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina
from linegraph.jsonio import write_json
from linegraph.line_model import residual
from linegraph.sources.marina.consistency import trajectory_map_entropy
from linegraph.sources.marina.source import build_stream, load_data
from linegraph.outdir import atomic_write_text, check_output_folder

#: chi2(2) 99 % quantile (the association gate)
CHI2_2_99 = 9.21

#: DGPS-free fields a candidate is scored on; the DGPS ones are kept apart (``dgps``)
SCORE = "map_entropy"


@dataclass(frozen=True)
class SelectConfig(MarinaJobConfig):
    """The study: the base marina job (its fields; a marina run's ``config.json`` sets them) and
    the candidates. Every candidate runs iSAM2, whatever ``backend_name`` says."""

    #: extractor min_length values (m) tried, each with the base's scale prior
    min_lengths: tuple[float, ...] = (3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
    #: DVL scale prior sigmas tried, each with the base's min_length (None: no scale estimated)
    scale_sigmas: tuple[Optional[float], ...] = (None, 0.005, 0.01, 0.02, 0.05)
    #: then also the 2 x 2 cross of the two best values of each sweep
    cross: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.min_lengths or not self.scale_sigmas:
            raise ConfigError("select needs at least one min_length and one scale sigma")
        if any(not v > 0 for v in self.min_lengths) or any(s is not None and not s > 0 for s in self.scale_sigmas):
            raise ConfigError("min_lengths and scale_sigmas must be > 0 (a scale sigma may be none)")

    def job(self) -> MarinaJobConfig:
        """The base marina job alone (what each candidate's ``config.json`` starts from)."""
        return MarinaJobConfig(**{f.name: getattr(self, f.name) for f in fields(MarinaJobConfig)})


def candidate_config(base: MarinaJobConfig, min_length: float, sigma: Optional[float]) -> MarinaJobConfig:
    """``base`` with the scan's ``min_length`` and the DVL scale prior ``sigma`` (None: off)."""
    lines = replace(base.marina.scan.lines, min_length=float(min_length))
    marina = replace(base.marina, scan=replace(base.marina.scan, lines=lines))
    backend = replace(base.backend, graph=replace(base.backend.graph, odometry_scale_sigma=sigma))
    return replace(base, marina=marina, backend=backend)


def _name(min_length: float, sigma: Optional[float]) -> str:
    return f"L{min_length:g}_s{'none' if sigma is None else f'{sigma:g}'}"


class LineFactorRecorder(BackendObserver):
    """Keeps ``(k, landmark, observation)`` of every line constraint, counts created landmarks
    and remembers merges (a merged landmark's constraints hold on the one it joined)."""

    def __init__(self):
        self.factors: list = []
        self.created = 0
        self.merged_into: dict[int, int] = {}

    def on_line(self, k, landmark_id, observation, new) -> None:
        self.factors.append((k, landmark_id, observation))
        self.created += int(new)

    def on_merge(self, kept: int, retired: int) -> None:
        self.merged_into[retired] = kept

    def _reported(self, j: int) -> int:
        """The landmark the estimate reports for ``j``: ``j``, or what it was merged into."""
        while j in self.merged_into:
            j = self.merged_into[j]
        return j

    def nis(self, estimate) -> np.ndarray:
        """``e^T R^-1 e`` of every recorded constraint at the final poses and landmarks
        (``estimate`` must report every landmark: ``min_observations = 1``; a merged one's
        constraints are evaluated on the landmark it joined, in either form of its line)."""
        lines = {lm.id: lm.line for lm in estimate.landmarks}
        out = []
        for k, j, obs in self.factors:
            e = residual(estimate.poses[k], lines[self._reported(j)], obs.z)
            out.append(float(e @ np.linalg.solve(obs.R, e)))
        return np.asarray(out)


def run_candidate(data, base: MarinaJobConfig, min_length: float, sigma: Optional[float], out: Path,
                  estimates: Optional[dict] = None) -> dict[str, Any]:
    """One iSAM2 run; the DGPS-free figures at the top level, the DGPS ones under ``dgps``.
    ``estimates`` (optional) receives the final estimate under the candidate's name."""
    cfg = replace(candidate_config(base, min_length, sigma), backend_name="isam2")
    # report every landmark, so every factor's landmark is in the estimate; min_observations only
    # filters the reported map, so the run itself is the same, and the count below applies it
    cfg = replace(cfg, backend=replace(cfg.backend, min_observations=1))
    rec = LineFactorRecorder()
    t0 = time.perf_counter()
    job = run_marina(cfg, data, out=out / "runs" / _name(min_length, sigma), plot=False, progress=False,
                     observers=[rec])
    m, est = job.metrics, job.run.estimate
    nis = rec.nis(est)
    if estimates is not None:
        estimates[_name(min_length, sigma)] = est
    return {
        "name": _name(min_length, sigma), "min_length": float(min_length), "odometry_scale_sigma": sigma,
        "map_entropy": m["map_entropy"], "map_entropy_025m": m["map_entropy_025m"],
        "landmarks": sum(lm.n_obs >= base.backend.min_observations for lm in est.landmarks),
        "landmarks_created": rec.created,
        "line_factors": int(nis.size),
        "nis_median": float(np.median(nis)) if nis.size else float("nan"),
        "nis_mean": float(np.mean(nis)) if nis.size else float("nan"),
        "nis_beyond_99": float(np.mean(nis > CHI2_2_99)) if nis.size else float("nan"),
        "odometry_scale": m.get("odometry_scale"),
        # keyframe-to-keyframe path length: a trajectory shrunk to sharpen the map would show here
        "path_length_m": float(np.hypot(*np.diff(np.asarray(est.poses)[:, :2], axis=0).T).sum()),
        "wall_s": time.perf_counter() - t0,
        # the figure of record (a fit over the whole log, m["fit"]) and the 300-s fit's drift view
        "dgps": {"fit": m["fit"], "xy_error_mean": m["xy_error_mean"], "xy_error_max": m["xy_error_max"],
                 "window_fit_mean": m["xy_error_window_fit_mean"], "dr_xy_error_mean": m["dr_xy_error_mean"],
                 "ratio_to_dr_mean": m["xy_error_mean"] / m["dr_xy_error_mean"]},
    }


def _maybe(x) -> str:
    """A table cell: two decimals, or '-' for a figure a row does not have."""
    return "-" if x is None else f"{x:.2f}"


def select(rows: list[dict]) -> dict:
    """The minimum-entropy candidate. Reads only DGPS-free fields (the ``dgps`` part is removed first)."""
    blind = [{k: v for k, v in r.items() if k not in ("dgps", "checks")} for r in rows]
    return min(blind, key=lambda r: r[SCORE])


def grid_phase_noise(stream, estimate, shifts=(0.1, 0.2, 0.3, 0.4)) -> dict:
    """Entropy of one run's trajectory moved as a whole by sub-cell shifts (no change to its
    consistency): the spread is the noise of the histogram's grid phase."""
    t, poses = estimate.times, np.asarray(estimate.poses, dtype=float)
    res = {}
    for cell in (0.5, 0.25):
        h = []
        for f in (0.0,) + tuple(shifts):
            p = poses.copy()
            p[:, 0] += f * cell
            p[:, 1] += 0.7 * f * cell
            h.append(trajectory_map_entropy(stream, SimpleNamespace(times=t, poses=p), cell=cell))
        res[f"{cell:g}"] = {"values": h, "spread": float(np.ptp(h))}
    return res


def secondary_scores(stream, estimate, phases=(0.0, 0.25, 0.5, 0.75)) -> dict:
    """Checks on the score, not the score: the 0.5-m entropy averaged over grid phases (the
    trajectory shifted diagonally by fractions of a cell), and the entropy of the maps of the
    first and of the second half of the keyframes (by time), each on its own."""
    hp = []
    for f in phases:
        p = np.array(estimate.poses, dtype=float)
        p[:, :2] += 0.5 * f
        hp.append(trajectory_map_entropy(stream, SimpleNamespace(times=estimate.times, poses=p), cell=0.5))
    ts = np.array(sorted(stream.cloud_times.values()))
    mid = 0.5 * (ts[0] + ts[-1])
    halves = []
    for keep in (lambda t: t <= mid, lambda t: t > mid):
        sub = SimpleNamespace(clouds=stream.clouds, cloud_times={k: t for k, t in stream.cloud_times.items() if keep(t)})
        halves.append(trajectory_map_entropy(sub, estimate, cell=0.5))
    return {"map_entropy_phase_mean": float(np.mean(hp)), "map_entropy_first_half": halves[0],
            "map_entropy_second_half": halves[1]}


def _rank(values) -> np.ndarray:
    return np.argsort(np.argsort(values))


def _table(rows: list[dict], chosen: str) -> str:
    head = ("| candidate | min_length [m] | scale sigma | H 0.5 m [nats] | H 0.25 m [nats] | landmarks (created) "
            "| line factors | NIS median / mean / >9.21 | scale | path [m] | check: H phase-mean / 1st half / 2nd half "
            "| DGPS mean [m] | DGPS max [m] | mean / DR | DGPS mean, 300-s fit [m] |")
    lines = [head, "|" + "---|" * 15]
    for r in sorted(rows, key=lambda r: r["map_entropy"]):
        d = r["dgps"]
        mark = " **selected**" if r["name"] == chosen else ""
        sig = "none" if r["odometry_scale_sigma"] is None else f"{r['odometry_scale_sigma']:g}"
        sc = "-" if r["odometry_scale"] is None else f"{r['odometry_scale']:.4f}"
        c = r.get("checks")
        chk = "-" if c is None else (f"{c['map_entropy_phase_mean']:.4f} / {c['map_entropy_first_half']:.4f} / "
                                     f"{c['map_entropy_second_half']:.4f}")
        lines.append(f"| {r['name']}{mark} | {r['min_length']:g} | {sig} | {r['map_entropy']:.4f} | "
                     f"{r['map_entropy_025m']:.4f} | {r['landmarks']} ({r['landmarks_created']}) | {r['line_factors']} | "
                     f"{r['nis_median']:.2f} / {r['nis_mean']:.2f} / {100 * r['nis_beyond_99']:.1f} % | {sc} | "
                     f"{r['path_length_m']:.1f} | "
                     f"{chk} | "
                     f"{d['xy_error_mean']:.2f} | {d['xy_error_max']:.2f} | {d['ratio_to_dr_mean']:.3f} | "
                     f"{_maybe(d.get('window_fit_mean'))} |")
    return "\n".join(lines)


def candidate_task(data, base: MarinaJobConfig, min_length: float, sigma: Optional[float], out: Path) -> tuple:
    """:func:`run_candidate` as a task for :func:`~linegraph.apps.experiments._parallel.run_tasks`:
    ``(row, final estimate)``."""
    estimates: dict = {}
    row = run_candidate(data, base, min_length, sigma, out, estimates)
    return row, estimates[row["name"]]


def _run_stage(data, base: MarinaJobConfig, keys: Sequence[tuple], out: Path, done: dict, estimates: dict,
               progress: bool, desc: str) -> None:
    """Run the candidates ``(min_length, sigma)`` of ``keys`` not in ``done`` yet, in order; add
    their rows to ``done`` and their estimates to ``estimates``, and report each on stderr."""
    todo = list(dict.fromkeys(k for k in keys if k not in done))
    results = run_tasks(candidate_task, [(data, base, L, s, out) for L, s in todo], progress=progress, desc=desc)
    for key, (r, est) in zip(todo, results):
        done[key] = r
        estimates[r["name"]] = est
        print(f"{r['name']:>14}: H(0.5 m) {r['map_entropy']:.4f}  H(0.25 m) {r['map_entropy_025m']:.4f}  "
              f"landmarks {r['landmarks']}  ({r['wall_s']:.0f} s)", file=sys.stderr, flush=True)


def run_candidates(cfg: SelectConfig, data, out: Path, progress: bool = False) -> tuple[list[dict], dict]:
    """Every candidate of ``cfg`` (module docstring), in the order first run: the rows and the
    final estimates by candidate name."""
    base = cfg.job()
    L0, s0 = base.marina.scan.lines.min_length, base.backend.graph.odometry_scale_sigma
    done: dict[tuple, dict] = {}
    estimates: dict = {}
    sweep_L = [(float(L), s0) for L in cfg.min_lengths]
    sweep_s = [(float(L0), s) for s in cfg.scale_sigmas]
    _run_stage(data, base, sweep_L + sweep_s, out, done, estimates, progress, "select: sweeps")
    if cfg.cross:
        best_L = [r["min_length"] for r in sorted((done[k] for k in sweep_L), key=lambda r: r[SCORE])[:2]]
        best_s = [r["odometry_scale_sigma"] for r in sorted((done[k] for k in sweep_s), key=lambda r: r[SCORE])[:2]]
        _run_stage(data, base, [(float(L), s) for L in best_L for s in best_s], out, done, estimates, progress,
                   "select: cross")
    return list(done.values()), estimates


def selection_report(cfg: SelectConfig, data, rows: list[dict], estimates: dict) -> dict:
    """The selection (made from the DGPS-free fields only), the checks and the agreement
    figures: the content of ``selection.json``."""
    base = cfg.job()
    L0, s0 = base.marina.scan.lines.min_length, base.backend.graph.odometry_scale_sigma
    chosen = select(rows)
    # checks (not used by the selection); the clouds do not depend on min_length or the scale
    # prior (compensation uses dead reckoning), so one stream serves every candidate
    stream = build_stream(data, replace(base, backend_name="isam2").resolved()[0])
    for r in rows:
        r["checks"] = secondary_scores(stream, estimates[r["name"]])
    # only now look at the chosen candidate's DGPS figures
    chosen_row = next(r for r in rows if r["name"] == chosen["name"])
    noise = grid_phase_noise(stream, estimates[chosen["name"]])
    h5, h25 = np.array([r["map_entropy"] for r in rows]), np.array([r["map_entropy_025m"] for r in rows])
    agree = {"same_minimum": bool(np.argmin(h5) == np.argmin(h25)),
             "spearman": float(np.corrcoef(_rank(h5), _rank(h25))[0, 1]) if len(rows) > 2 else float("nan")}
    # after the choice, for the reader: how well does the criterion order the candidates' DGPS error?
    dg = np.array([r["dgps"]["xy_error_mean"] for r in rows])
    agree["spearman_entropy_vs_dgps_mean"] = float(np.corrcoef(_rank(h5), _rank(dg))[0, 1]) if len(rows) > 2 else float("nan")
    tol = 3 * noise["0.5"]["spread"]
    tied = [r["name"] for r in sorted(rows, key=lambda r: r[SCORE]) if r[SCORE] - chosen[SCORE] <= tol]
    return {"criterion": "min map_entropy (0.5-m cells) of the iSAM2 trajectory",
            "defaults": {"min_length": L0, "odometry_scale_sigma": s0},
            "selected": chosen_row, "grid_phase_noise": noise,
            "cells_agree": agree, "within_3x_grid_noise_of_selected": tied,
            "candidates": rows}


def selection_markdown(report: dict, out) -> str:
    """``selection.md``: the candidates' table and the verdict."""
    chosen, agree, noise = report["selected"], report["cells_agree"], report["grid_phase_noise"]
    L0, s0 = report["defaults"]["min_length"], report["defaults"]["odometry_scale_sigma"]
    tol = 3 * noise["0.5"]["spread"]
    md = [f"# Marina model selection by map entropy (`python -m linegraph.apps.studies.marina_select --out {out}`)", "",
          f"Defaults at the time of the run: min_length {L0:g} m, odometry_scale_sigma {s0}. "
          "Selected = minimum map entropy on 0.5-m cells (chosen before the DGPS columns are read). "
          "DGPS mean / max / ratio: after a rigid fit over the whole log (evo_ape --align); the last "
          "column after a fit over the first 300 s only (the drift view).", "",
          _table(report["candidates"], chosen["name"]), "",
          f"Selected: **min_length {chosen['min_length']:g} m, odometry_scale_sigma "
          f"{chosen['odometry_scale_sigma']}**.",
          f"0.5-m and 0.25-m cells: same minimum {agree['same_minimum']}, rank correlation {agree['spearman']:.3f}.",
          f"After the choice: rank correlation of H (0.5 m) with the DGPS mean error over the candidates "
          f"{agree['spearman_entropy_vs_dgps_mean']:.3f}.",
          f"Grid-phase noise of the selected run (whole trajectory shifted by 0.1-0.4 cell): "
          f"{noise['0.5']['spread']:.4f} nats (0.5 m), {noise['0.25']['spread']:.4f} nats (0.25 m); "
          f"candidates within 3x that ({tol:.4f} nats) of the selected one: "
          f"{', '.join(report['within_3x_grid_noise_of_selected'])}.", ""]
    return "\n".join(md)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``linegraph experiment select``: every candidate, the selection, ``selection.json`` / ``.md``."""
    from linegraph.apps.commandline import add_flag, command_config, command_parser, write_config

    p = command_parser("linegraph experiment select", __doc__.split("\n\n")[0], SelectConfig)
    add_flag(p, "--data", SelectConfig, "data", "marina data folder (none: the bundled copy)")
    add_flag(p, "--no-cross", SelectConfig, "cross", "only the one-at-a-time sweeps", action="store_const", const=False)
    p.add_argument("--out", required=True, help="output folder (selection.md, selection.json, config.json, runs/)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    cfg = command_config(SelectConfig, args)
    check_output_folder(args.out)  # before the work, not after it
    out = Path(args.out)
    write_config(cfg, out)
    data = load_data(cfg.data, cfg.marina.verify_checksums)
    rows, estimates = run_candidates(cfg, data, out, progress=not args.quiet)
    report = selection_report(cfg, data, rows, estimates)
    write_json(out / "selection.json", report)
    md = selection_markdown(report, args.out)
    atomic_write_text(out / "selection.md", md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
