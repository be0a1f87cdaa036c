"""One job for every command that runs a backend over a recording and writes its folder.

``run_job`` makes the backend, runs the loop and hands the run to ``complete_job``, which
runs dead reckoning on the same events as the baseline to beat, scores both against the truth
(when there is one) with the recording's evaluation, collects the metrics and writes the
outputs (:mod:`linegraph.evaluation.outputs`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BackendConfig, BackendObserver, make_backend
from linegraph.config import to_dict
from linegraph.errors import CoverageWarning, DataError, one_line
from linegraph.evaluation.evaluate import Score, coverage_stats, fit_entries, score, truth_covers
from linegraph.estimation.loop import RunResult, run
from linegraph.evaluation.outputs import RunOutputs, check_run_folder, write_outputs
from linegraph.recording import Evaluation, Recording, Truth


@dataclass
class JobResult:
    """The metrics, the run, its score and the dead-reckoning baseline (None for ``dr`` itself)."""

    metrics: dict[str, Any]
    run: RunResult
    score: Optional[Score]
    baseline: Optional[RunResult] = None
    baseline_score: Optional[Score] = None


def run_metrics(name: str, result: RunResult) -> dict[str, Any]:
    """Size and speed of a run: keyframes, landmarks, duration (keyframe span), real-time factor,
    the estimated odometry scale when there is one, and the per-keyframe update time."""
    est = result.estimate
    duration = float(est.times[-1] - est.times[0]) if len(est.times) else 0.0
    m: dict[str, Any] = {"backend": name, "keyframes": int(len(est.times)), "landmarks": len(est.landmarks),
                         "duration_s": duration, "runtime_s": result.runtime_s,
                         "realtime_factor": duration / max(result.runtime_s, 1e-9)}
    if est.odometry_scale is not None:
        m["odometry_scale"] = float(est.odometry_scale)
    if len(result.update_times):
        m["update_ms_median"] = float(np.median(result.update_times) * 1e3)
        m["update_ms_p95"] = float(np.percentile(result.update_times, 95) * 1e3)
    return m


def run_job(recording: Recording, backend_name: str, backend_config: BackendConfig = BackendConfig(),
            out: Optional[str | Path] = None, config: Optional[dict] = None, plot: bool = True,
            progress: bool = False, observers: Sequence[BackendObserver] = ()) -> JobResult:
    """Run ``backend_name`` over ``recording``; write ``out`` (with ``config`` as config.json) when given.

    ``out`` is checked before the run starts, so an unwritable folder fails at once."""
    if out is not None:
        check_run_folder(out)
    backend = make_backend(backend_name, backend_config, recording.initial_pose)
    for obs in observers:
        backend.add_observer(obs)
    result = run(backend, recording.events, progress=progress, total=len(recording.events),
                 desc=f"{recording.name} {backend_name}")
    return complete_job(recording, backend_name, backend_config, result, out, config, plot)


def complete_job(recording: Recording, backend_name: str, backend_config: BackendConfig, result: RunResult,
                 out: Optional[str | Path] = None, config: Optional[dict] = None, plot: bool = True,
                 metrics: Optional[dict[str, Any]] = None) -> JobResult:
    """Score a finished run of ``backend_name`` over ``recording`` and write ``out`` when given.

    The second half of :func:`run_job`, for a run made elsewhere (the online API replays a
    bag message by message); ``metrics`` are added to the run's own (online latency)."""
    metrics = {**run_metrics(backend_name, result), **recording.info, **(metrics or {})}
    job = JobResult(metrics, result, None)
    if recording.truth is not None:
        _score_against_truth(job, recording, backend_name, backend_config)
    if recording.extra_metrics is not None:
        metrics.update(recording.extra_metrics(result.estimate))
    if out is not None:
        # without a command's config, record at least what was run
        config = config or {"backend_name": backend_name, "backend": to_dict(backend_config)}
        write_outputs(out, RunOutputs(recording, backend_name, result, metrics, config, job.score,
                                      job.baseline, job.baseline_score), plot=plot)
    return job


def _score_against_truth(job: JobResult, recording: Recording, backend_name: str, cfg: BackendConfig) -> None:
    """Score the run and its dead-reckoning baseline; add the errors to ``job.metrics``.

    A truth that covers too little of the run to score it is a warning, not a failure: the
    estimate is the user's work and is always written."""
    est, truth, ev = job.run.estimate, recording.truth, recording.evaluation
    job.score = _score_or_warn(job.metrics, est.times, est.poses, truth, ev, "xy_error", recording.name)
    if job.score is None:
        return
    _warn_partial_coverage(job.score, truth, ev, recording.name)
    job.metrics.update(fit_entries(job.score, ev))  # which fit every unsuffixed xy_error_* is after
    job.metrics.update(job.score.stats)
    job.metrics["align_window_s"] = ev.align_window
    job.metrics["align_rotation_deg"] = float(np.rad2deg(np.arctan2(job.score.R[1, 0], job.score.R[0, 0])))
    online = _score_or_warn(job.metrics, job.run.online_times, job.run.online_poses, truth, ev, "online_xy_error",
                            recording.name)
    if online is not None:
        job.metrics.update(online.stats)
    if backend_name == "dr":
        return
    # dead reckoning on the same events costs almost nothing and is the baseline to beat
    job.baseline = run(make_backend("dr", cfg, recording.initial_pose), recording.events)
    b = job.baseline.estimate
    job.baseline_score = _score_or_warn(job.metrics, b.times, b.poses, truth, ev, "dr_xy_error", recording.name)
    if job.baseline_score is not None:
        job.metrics.update(job.baseline_score.stats)
        job.metrics["ratio_to_dr_mean"] = (job.score.stats["xy_error_mean"]
                                           / job.baseline_score.stats["dr_xy_error_mean"])


def _score_or_warn(metrics: dict, times, poses, truth: Truth, ev: Evaluation, prefix: str,
                   name: str) -> Optional[Score]:
    """:func:`score`, or None with one :class:`CoverageWarning` (and the reason in
    ``metrics[prefix + "_unscored_reason"]``) when the truth cannot score the trajectory."""
    try:
        return score(times, poses, truth, ev, prefix=prefix)
    except DataError as err:
        scored = truth_covers(np.asarray(times, float), truth.times, ev.max_truth_gap)
        metrics.update(coverage_stats(times, scored, prefix))
        metrics[f"{prefix}_unscored_reason"] = one_line(err)
        warnings.warn(f"{name}: {prefix} not scored ({one_line(err)}); the estimate is written unscored",
                      CoverageWarning, stacklevel=3)
        return None


def _warn_partial_coverage(sc: Score, truth: Truth, ev: Evaluation, name: str) -> None:
    """One warning when the truth scores less than ``ev.min_coverage`` of the keyframes."""
    fraction = float(sc.scored.mean())
    if fraction < ev.min_coverage:
        warnings.warn(f"{name}: the truth ({truth.label}, {truth.times[0]:.3f}-{truth.times[-1]:.3f} s) covers "
                      f"{fraction:.1%} of the keyframes ({int(sc.scored.sum())} of {sc.scored.size}); the errors "
                      f"are over that part only (xy_error_coverage in metrics.json)", CoverageWarning, stacklevel=3)
