"""The one writer of a run's folder: TUM trajectories, metrics, map, config and figures.

Files (``out/``):

* ``trajectory.tum`` -- the estimate at every keyframe as the backend produced it, in its own
  frame (the map frame W, or the simulator's frame when the run is scored without a fit);
* ``trajectory_aligned.tum`` -- the same keyframes in the truth's frame after the evaluation's
  fit of record (the marina: east/north m, fit over the whole trajectory as ``evo_ape --align``
  makes it; a bag: over the first 60 s), when there is truth;
* ``ground_truth.tum`` -- the truth interpolated at the same time stamps (when there is truth);
  a position-only truth (the marina DGPS) is marked :data:`ORIENTATION_NOT_MEASURED` and its
  quaternions are placeholders;
* ``metrics.json`` (with an ``evaluation`` block: truth, fit, pairs and the evo commands that
  give the same ``xy_error_*``, and for the marina the one that gives the drift view's
  ``xy_error_window_fit_*``), ``map.json`` (landmarks with extents and covariances in W, and
  their endpoints placed with the fit as ``endpoints_aligned``), ``config.json`` (the settings
  that reproduce the run: pass it back with ``--config``);
* ``trajectory.png`` (trajectories over the map) and ``error.png`` (XY error over time);
* ``map.geojson`` and ``trajectory.geojson`` (WGS84, RFC 7946: :mod:`linegraph.evaluation.gis`)
  when the recording has a geodetic origin (the marina's DGPS, a bag's ``NavSatFix``, or the
  vehicle config's ``origin``); a run without one writes neither.

The folder is written whole or not at all (:func:`linegraph.outdir.output_folder`): a rerun
replaces every file, an interrupted run leaves the previous folder as it was, and a killed one
is recovered by the next run into the same folder.

TUM format: one pose per line, ``t x y z qx qy qz qw`` (t: message time in s; z = 0, rotation
about z by psi), which ``evo`` reads; the ``#`` header lines (which evo skips) state the frame,
the time base and the ``evo_ape`` command that reproduces metrics.json (:func:`evo_commands`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.errors import DataError
from linegraph.geometry import wrap_angle
from linegraph.jsonio import dumps, write_json
from linegraph.outdir import check_output_folder, output_folder
from linegraph.evaluation.evaluate import FIT_WHOLE, FIT_WINDOW, Score
from linegraph.evaluation.gis import MAP_GEOJSON, TRAJECTORY_GEOJSON, map_geojson, trajectory_geojson
from linegraph.estimation.loop import RunResult
from linegraph.recording import Recording
from linegraph.stream import Estimate
from linegraph.outdir import atomic_write_text


#: the comment that marks a TUM file whose quaternions are placeholders (position-only truth)
ORIENTATION_NOT_MEASURED = "orientation not measured"


def write_tum(path: str | Path, times: np.ndarray, poses: np.ndarray, comments: Sequence[str] = (),
              orientation: bool = True) -> None:
    """Write ``(t, x, y, psi)`` rows as a TUM trajectory, ``comments`` first as ``#`` lines.

    ``orientation=False`` (a truth that measures position only) writes the placeholder
    ``qx = qy = qz = 0, qw = 1`` and always puts the :data:`ORIENTATION_NOT_MEASURED` marker
    first, so no file carries an unmeasured orientation unmarked. Positions and quaternions
    have 9 decimals (nm), so errors recomputed from the files match metrics.json to ~1e-9 m.
    """
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    if len(times) != len(poses):
        raise DataError(f"write_tum: {len(times)} times but {len(poses)} poses")
    half = 0.5 * poses[:, 2] if orientation else np.zeros(len(times))
    zero = np.zeros(len(times))
    rows = np.column_stack([times, poses[:, 0], poses[:, 1], zero, zero, zero, np.sin(half), np.cos(half)])
    lines = list(comments)
    if not orientation:
        lines.insert(0, f"{ORIENTATION_NOT_MEASURED}: qx=qy=qz=0 qw=1 is a placeholder; use position-only "
                        "metrics (evo_ape --pose_relation trans_part, evo_rpe --pose_relation point_distance); "
                        "--align_origin, evo_ape -r full/rot_part/angle_* and evo_rpe -r trans_part/full use "
                        "the placeholder and mean nothing")
    np.savetxt(path, rows, fmt=["%.6f"] + ["%.9f"] * 7, header="\n".join(lines + ["t x y z qx qy qz qw"]))


def read_tum(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM file written by :func:`write_tum` (or evo) into ``(times, (x, y, psi))``.

    ``#`` lines are comments (as evo reads them); a file marked :data:`ORIENTATION_NOT_MEASURED`
    gives ``psi = nan``, so its placeholder is never taken for a heading."""
    try:
        lines = Path(path).read_text().splitlines()
        data = np.loadtxt([ln for ln in lines if not ln.startswith("#")], ndmin=2)
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read TUM file {path}: {exc}") from exc
    if data.shape[1] != 8:
        raise DataError(f"{path}: TUM rows need 8 columns, found {data.shape[1]}")
    qz, qw = data[:, 6], data[:, 7]
    psi = wrap_angle(2.0 * np.arctan2(qz, qw))
    if any(ln.startswith("#") and ORIENTATION_NOT_MEASURED in ln for ln in lines):
        psi = np.full(len(data), np.nan)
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


#: the estimate as the backend produced it, in its own frame (always written)
TRAJECTORY = "trajectory.tum"
#: the estimate in the truth's frame after the evaluation's fit (with truth)
TRAJECTORY_ALIGNED = "trajectory_aligned.tum"
#: the truth at the estimate's times (with truth)
GROUND_TRUTH = "ground_truth.tum"

#: every file a run folder may hold; a folder with anything else is never replaced
RUN_FILES = frozenset({TRAJECTORY, TRAJECTORY_ALIGNED, GROUND_TRUTH, "metrics.json", "map.json", "config.json",
                       "trajectory.png", "error.png", MAP_GEOJSON, TRAJECTORY_GEOJSON})


def check_run_folder(out: str | Path) -> Path:
    """Refuse, before any work, a run folder that cannot be written or holds foreign files."""
    return check_output_folder(out, RUN_FILES)


def write_outputs(out: str | Path, o: RunOutputs, plot: bool = True) -> None:
    """Write the run's folder (module docstring), replacing a previous run's whole."""
    with output_folder(out, RUN_FILES) as tmp:
        _write_files(tmp, o, plot)


def _write_files(out: Path, o: RunOutputs, plot: bool) -> None:
    est = o.result.estimate
    write_tum(out / TRAJECTORY, est.times, est.poses, trajectory_comments(o, aligned=False))
    metrics = o.metrics
    if o.score is not None:
        write_tum(out / TRAJECTORY_ALIGNED, est.times, o.score.aligned, trajectory_comments(o, aligned=True))
        write_tum(out / GROUND_TRUTH, est.times[o.score.scored], o.score.truth_at, truth_comments(o),
                  orientation=o.recording.truth.heading_known)
        metrics = {**metrics, "evaluation": evaluation_block(o)}
    write_json(out / "metrics.json", metrics)
    atomic_write_text(out / "map.json", dumps(map_document(est, o.score), indent=1))
    write_json(out / "config.json", o.config, nonfinite="text")  # read back by --config: inf stays inf
    if o.recording.geodetic_origin is not None:
        write_geojson(out, o)
    if plot:
        write_figures(out, o)


def write_geojson(out: Path, o: RunOutputs) -> None:
    """``map.geojson`` and ``trajectory.geojson``: the map and the keyframes in the scored frame
    (after the evaluation's fit), and the truth at the keyframes, in WGS84."""
    est, sc, origin = o.result.estimate, o.score, o.recording.geodetic_origin
    R, t = (np.eye(2), np.zeros(2)) if sc is None else (sc.R, sc.t)
    poses = est.poses if sc is None else sc.aligned
    truth = None if sc is None else (o.recording.truth.label, est.times[sc.scored], sc.truth_at)
    atomic_write_text(out / MAP_GEOJSON, dumps(map_geojson(est, R, t, origin), indent=1))
    atomic_write_text(out / TRAJECTORY_GEOJSON, dumps(trajectory_geojson(o.backend_name, est.times, poses,
                                                                         origin, truth), indent=1))


def evo_commands(o: RunOutputs) -> dict[str, str]:
    """The ``evo_ape`` commands (run inside the folder) whose rmse, mean, std and max are
    metrics.json's ``xy_error_*``, one per trajectory file.

    The files share their time stamps, so evo's nearest-time association (``t_max_diff``
    0.01 s) pairs each keyframe with its own truth; z = 0, so evo's translation error is the
    XY error. A whole-trajectory fit is ``--align`` (Umeyama, no scale, over every pose); a
    first-window fit is ``--align --n_to_align K`` (over the first K poses), our rigid fit over
    the first ``align_window`` s, which holds those K keyframes.
    """
    ape = f"evo_ape tum {GROUND_TRUTH} {{}} --pose_relation trans_part"
    plain = ape.format(TRAJECTORY)
    if o.score.fit == FIT_WHOLE:
        plain += " --align"
    elif o.score.fit == FIT_WINDOW:
        plain += f" --align --n_to_align {o.score.n_fit}"
    return {TRAJECTORY: plain, TRAJECTORY_ALIGNED: ape.format(TRAJECTORY_ALIGNED)}


def evo_window_command(o: RunOutputs) -> Optional[str]:
    """The ``evo_ape`` command whose statistics are the drift view's ``xy_error_window_fit_*``
    (a fit over the first ``align_window`` s beside a whole-trajectory fit of record), or None."""
    if not o.score.n_window:
        return None
    return (f"evo_ape tum {GROUND_TRUTH} {TRAJECTORY} --pose_relation trans_part "
            f"--align --n_to_align {o.score.n_window}")


def _fit_phrase(o: RunOutputs) -> str:
    """The fit of record in words, for headers and metrics.json."""
    sc, ev = o.score, o.recording.evaluation
    if sc.fit == FIT_WHOLE:
        return f"over the whole trajectory ({sc.n_fit} keyframes, as evo_ape --align)"
    return f"over the first {ev.align_window:g} s ({sc.n_fit} keyframes)"


def _frames(o: RunOutputs) -> tuple[str, str]:
    """How to name the estimate's own frame and the truth's frame in comments."""
    rec = o.recording
    truth = None if rec.truth is None else f"the {rec.truth.label} frame ({rec.axis_labels[0]}, {rec.axis_labels[1]})"
    if o.score is not None and not o.score.n_fit:
        return f"{truth}, shared by the estimate (no fit)", truth
    x, y, psi = rec.initial_pose
    return f"W, the backend's map frame (its first pose at x = {x:g} m, y = {y:g} m, psi = {psi:.6f} rad)", truth


def trajectory_comments(o: RunOutputs, aligned: bool) -> list[str]:
    """Header of ``trajectory.tum`` / ``trajectory_aligned.tum``: what, frame, time, evo."""
    own, truth_frame = _frames(o)
    lines = [f"linegraph {o.backend_name} on {o.recording.name}: the estimate at every keyframe"]
    if aligned:
        fit = (f"no fit (the rows of {TRAJECTORY})" if not o.score.n_fit else
               f"after the rigid 2D fit onto {GROUND_TRUTH} {_fit_phrase(o)}; "
               f"rotation {_rotation_deg(o.score):.6f} deg")
        lines.append(f"frame: {truth_frame}, {fit}")
    else:
        lines.append(f"frame: {own}, as the backend estimated it")
    lines.append("t: message time [s]; x, y [m]; z = 0; rotation about z by the estimated heading")
    if o.score is not None:
        lines.append(f"metrics.json xy_error_*: {evo_commands(o)[TRAJECTORY_ALIGNED if aligned else TRAJECTORY]}")
        if not aligned and evo_window_command(o):
            lines.append(f"metrics.json xy_error_window_fit_*: {evo_window_command(o)}")
    return lines


def truth_comments(o: RunOutputs) -> list[str]:
    """Header of ``ground_truth.tum``."""
    truth = o.recording.truth
    _, frame = _frames(o)
    return [f"{truth.label} interpolated (linear in x, y) at the keyframe times of {TRAJECTORY} it covers",
            f"frame: {frame}; t: message time [s], the same stamps as {TRAJECTORY}; z = 0",
            f"metrics.json xy_error_*: {evo_commands(o)[TRAJECTORY_ALIGNED]}"]


def evaluation_block(o: RunOutputs) -> dict[str, Any]:
    """metrics.json's ``evaluation``: how ``xy_error_*`` were computed and how evo repeats them."""
    truth, window, sc = o.recording.truth, o.recording.evaluation.align_window, o.score
    alignment = ("none: the estimate and the truth share a frame" if not sc.n_fit else
                 f"rigid 2D fit (rotation and translation, no scale; least squares) of the estimate onto the "
                 f"truth {_fit_phrase(o)}, applied to every keyframe")
    block = {"truth": truth.label, "truth_heading_measured": bool(truth.heading_known),
             "fit": {FIT_WHOLE: "whole trajectory", FIT_WINDOW: "first window"}.get(sc.fit, "none"),
             "alignment": alignment, "align_window_s": window, "align_pairs": sc.n_fit,
            "pairs": len(sc.errors), "coverage": float(sc.scored.mean()),
            "unscored": "keyframes outside the truth's span or inside a gap of it longer than "
                        f"{o.recording.evaluation.max_truth_gap:g} s; {GROUND_TRUTH} has no row for them",
            "error": "XY distance between each keyframe and the truth interpolated at its time",
            "files": {TRAJECTORY: "estimate, own frame", TRAJECTORY_ALIGNED: "estimate, truth's frame",
                      GROUND_TRUTH: "truth at the keyframe times"},
            "evo_ape": evo_commands(o),
            "evo_stats": "evo's rmse, mean, std, max = xy_error_rmse, _mean, _std, _max",
            "not_in_files": "online_xy_error_* (online poses) and dr_xy_error_* (dead-reckoning baseline)"}
    if sc.n_window:
        block["drift_view"] = (f"xy_error_window_fit_*: the same keyframes after a rigid fit over the first "
                               f"{window:g} s only ({sc.n_window} keyframes), so drift after it shows in full")
        block["evo_ape_window_fit"] = evo_window_command(o)
    return block


def _rotation_deg(sc: Score) -> float:
    return float(np.rad2deg(np.arctan2(sc.R[1, 0], sc.R[0, 0])))


def write_figures(out: Path, o: RunOutputs) -> None:
    """``trajectory.png`` and ``error.png``."""
    from linegraph.plotting import error_figure, trajectory_figure

    rec, est, name = o.recording, o.result.estimate, o.backend_name
    R, t = (np.eye(2), np.zeros(2)) if o.score is None else (o.score.R, o.score.t)
    segs = np.array([s @ R.T + t for s in est.landmark_segments()]).reshape(-1, 2, 2)
    truth = rec.truth
    dr = None if o.baseline_score is None else o.baseline_score.aligned
    mean = "" if o.score is None else f", mean XY error {o.score.stats['xy_error_mean']:.2f} m"
    echoes = None if rec.echoes is None else rec.echoes(est) @ R.T + t
    trajectory_figure(out / "trajectory.png", est.poses if o.score is None else o.score.aligned, name, segs,
                      None if truth is None else truth.poses, "truth" if truth is None else truth.label, dr,
                      rec.walls, rec.axis_labels, f"{rec.name}: {name}{mean}", echoes)
    if o.score is None:
        return
    errors = {name: (est.times[o.score.scored], o.score.errors)}
    if o.baseline_score is not None:
        errors["dr"] = (o.baseline.estimate.times[o.baseline_score.scored], o.baseline_score.errors)
    # the shaded window is the fit of record's; a whole-trajectory fit has none
    window = rec.evaluation.align_window if o.score.fit == FIT_WINDOW else None
    error_figure(out / "error.png", errors, float(est.times[0]), window,
                 f"{rec.name}: XY error against {truth.label}")
