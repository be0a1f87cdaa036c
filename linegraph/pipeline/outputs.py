"""The one writer of a run's folder: TUM trajectories, metrics, map, config and figures.

Files (``out/``):

* ``trajectory.tum`` -- the estimate at every keyframe, in the truth's frame when the run is
  evaluated with a rigid fit (the marina: east/north m), else in the map frame W;
* ``ground_truth.tum`` -- the truth at the same times (when there is truth);
* ``metrics.json``, ``map.json`` (landmarks with extents and covariances in W, and their
  endpoints placed with the fit as ``endpoints_aligned``), ``config.json`` (the settings that
  reproduce the run: pass it back with ``--config``);
* ``trajectory.png`` (trajectories over the map) and ``error.png`` (XY error over time).

The folder is written whole or not at all (:func:`linegraph.outdir.output_folder`): a rerun
replaces every file, an interrupted run leaves the previous folder as it was.

TUM format: one pose per line, ``t x y z qx qy qz qw`` (z = 0, rotation about z by psi),
which ``evo`` reads.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np

from linegraph.errors import DataError
from linegraph.geometry import wrap_angle
from linegraph.jsonio import write_json
from linegraph.outdir import check_output_folder, output_folder
from linegraph.pipeline.evaluate import Score
from linegraph.pipeline.loop import RunResult
from linegraph.recording import Recording
from linegraph.stream import Estimate
from linegraph.outdir import atomic_write_text


def write_tum(path: str | Path, times: np.ndarray, poses: np.ndarray) -> None:
    """Write ``(t, x, y, psi)`` rows as a TUM trajectory."""
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(times) != len(poses):
        raise DataError(f"write_tum: {len(times)} times but {len(poses)} poses")
    half = 0.5 * poses[:, 2]
    rows = np.column_stack([times, poses[:, 0], poses[:, 1], np.zeros(len(times)), np.zeros(len(times)),
                            np.zeros(len(times)), np.sin(half), np.cos(half)])
    np.savetxt(path, rows, fmt="%.6f", header="t x y z qx qy qz qw")


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file written by :func:`write_tum` (or evo) into ``(times, (x, y, psi))``."""
    try:
        data = np.loadtxt(path, comments="#", ndmin=2)
    except (OSError, ValueError) as exc:
        raise DataError(f"cannot read TUM file {path}: {exc}") from exc
    if data.shape[1] != 8:
        raise DataError(f"{path}: TUM rows need 8 columns, found {data.shape[1]}")
    qz, qw = data[:, 6], data[:, 7]
    psi = wrap_angle(2.0 * np.arctan2(qz, qw))
    return data[:, 0], np.column_stack([data[:, 1], data[:, 2], psi])


@dataclass
class RunOutputs:
    """Everything the writer needs: the run, its score and its dead-reckoning baseline."""

    recording: Recording
    backend_name: str
    result: RunResult
    metrics: dict[str, Any]
    config: dict[str, Any]
    score: Optional[Score] = None
    baseline: Optional[RunResult] = None
    baseline_score: Optional[Score] = None


def map_document(estimate: Estimate, score: Optional[Score]) -> dict:
    """``map.json``: the landmarks in W, and their endpoints placed with the evaluation's fit."""
    R, t = (np.eye(2), np.zeros(2)) if score is None else (score.R, score.t)
    landmarks = []
    for lm, seg in zip(estimate.landmarks, estimate.landmark_segments()):
        d = lm.to_dict()
        d["endpoints_aligned"] = np.round(seg @ R.T + t, 4).tolist()
        landmarks.append(d)
    return {"frame": "W (first pose); endpoints_aligned: in the truth's frame after the evaluation's fit",
            "rotation": R.tolist(), "translation": t.tolist(), "landmarks": landmarks}


#: every file a run folder may hold; a folder with anything else is never replaced
RUN_FILES = frozenset({"trajectory.tum", "ground_truth.tum", "metrics.json", "map.json", "config.json",
                       "trajectory.png", "error.png"})


def check_run_folder(out: str | Path) -> Path:
    """Refuse, before any work, a run folder that cannot be written or holds foreign files."""
    return check_output_folder(out, RUN_FILES)


def write_outputs(out: str | Path, o: RunOutputs, plot: bool = True) -> None:
    """Write the run's folder (module docstring), replacing a previous run's whole."""
    with output_folder(out, RUN_FILES) as tmp:
        _write_files(tmp, o, plot)


def _write_files(out: Path, o: RunOutputs, plot: bool) -> None:
    est = o.result.estimate
    poses = est.poses if o.score is None else o.score.aligned
    write_tum(out / "trajectory.tum", est.times, poses)
    if o.score is not None:
        write_tum(out / "ground_truth.tum", est.times, o.score.truth_at)
    write_json(out / "metrics.json", o.metrics)
    atomic_write_text(out / "map.json", json.dumps(map_document(est, o.score), indent=1))
    write_json(out / "config.json", o.config)
    if plot:
        write_figures(out, o)


def write_figures(out: Path, o: RunOutputs) -> None:
    """``trajectory.png`` and ``error.png``."""
    from linegraph.plotting import error_figure, trajectory_figure

    rec, est, name = o.recording, o.result.estimate, o.backend_name
    R, t = (np.eye(2), np.zeros(2)) if o.score is None else (o.score.R, o.score.t)
    segs = np.array([s @ R.T + t for s in est.landmark_segments()]).reshape(-1, 2, 2)
    truth = rec.truth
    dr = None if o.baseline_score is None else o.baseline_score.aligned
    mean = "" if o.score is None else f", mean XY error {o.score.stats['xy_error_mean']:.2f} m"
    trajectory_figure(out / "trajectory.png", est.poses if o.score is None else o.score.aligned, name, segs,
                      None if truth is None else truth.poses, "truth" if truth is None else truth.label, dr,
                      rec.walls, rec.axis_labels, f"{rec.name}: {name}{mean}")
    if o.score is None:
        return
    errors = {name: (est.times, o.score.errors)}
    if o.baseline_score is not None:
        errors["dr"] = (o.baseline.estimate.times, o.baseline_score.errors)
    error_figure(out / "error.png", errors, float(est.times[0]), rec.evaluation.align_window,
                 f"{rec.name}: XY error against {truth.label}")
