"""The one evaluator: XY error of a trajectory against its truth, after an optional rigid fit.

Only the part of the trajectory the truth covers is scored: estimates before the truth's first
sample, after its last, or inside a gap of it longer than
:class:`~linegraph.recording.Evaluation` ``max_truth_gap`` are left out (a truth source
often comes up last and stops first), and how much was scored is reported beside the errors
(``*_coverage``, the fraction of estimates; ``*_scored_span_s``). Truth is interpolated at each
scored estimate's time (linear in ``x, y``, circular in ``psi``; never extrapolated:
:func:`linegraph.geometry.interpolate_poses` with ``ends="raise", angle="circular"``). With
``align_window = W`` the rotation ``R`` and translation ``t`` minimising
``sum |R p_i + t - g_i|^2`` over the scored estimates with ``t_i - t_0 <= W`` (Kabsch, 2D) are
applied to the whole trajectory, so drift after the window shows in full; with ``None`` the
estimate and the truth share their frame (the simulator's) and no fit hides anything.
Statistics (mean, STD, max, RMSE, final) are over the scored estimates, and with ``split_at``
also over those before ``split_at`` s (``*_first_half``) and from it on (``*_second_half``).
With ``whole_fit`` the fit of record is over the whole scored trajectory instead (what
``evo_ape --align`` computes), and the first-window fit, when there is a window, is reported
beside it as the drift view (``*_window_fit_*``, with its halves); with a window and no
``whole_fit`` the whole-trajectory fit is reported beside the window's (``*_full_fit_*``). So a
key without ``window_fit`` / ``full_fit`` in its name is always of the fit of record
(:attr:`Score.fit`), and each of those two names always means the same fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from linegraph.errors import DataError
from linegraph.geometry import interpolate_poses, wrap_angle
from linegraph.recording import Evaluation, Truth


def xy_errors(est_times, est_poses, gt_times, gt_poses) -> np.ndarray:
    """Euclidean XY error of each estimate against ground truth interpolated at its time."""
    gt = interpolate_poses(est_times, gt_times, gt_poses, ends="raise", angle="circular")
    return np.hypot(est_poses[:, 0] - gt[:, 0], est_poses[:, 1] - gt[:, 1])


def error_stats(err: np.ndarray, prefix: str = "xy_error") -> dict[str, float]:
    """Mean, STD, max, RMSE and final value of an error series."""
    err = np.asarray(err, float)
    if err.size == 0:
        raise DataError("no estimates to evaluate")
    return {f"{prefix}_mean": float(err.mean()), f"{prefix}_std": float(err.std()), f"{prefix}_max": float(err.max()),
            f"{prefix}_rmse": float(np.sqrt(np.mean(err ** 2))), f"{prefix}_final": float(err[-1])}


def align_rigid_2d(src: np.ndarray, dst: np.ndarray, mask: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation ``R`` and translation ``t`` with ``R src + t ~ dst`` (Kabsch, 2D).

    ``mask`` selects the points used for the fit (e.g. the first 300 s).
    """
    src = np.asarray(src, float)[:, :2]
    dst = np.asarray(dst, float)[:, :2]
    if mask is not None:
        src, dst = src[mask], dst[mask]
    if len(src) < 2:
        raise DataError("align_rigid_2d needs at least two points")
    ms, md = src.mean(0), dst.mean(0)
    H = (src - ms).T @ (dst - md)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, md - R @ ms


def apply_rigid_2d(R: np.ndarray, t: np.ndarray, poses: np.ndarray) -> np.ndarray:
    out = np.array(poses, float, copy=True)
    out[:, :2] = poses[:, :2] @ R.T + t
    out[:, 2] = wrap_angle(poses[:, 2] + np.arctan2(R[1, 0], R[0, 0]))
    return out


def fit_mask(times: np.ndarray, window: float) -> np.ndarray:
    """The estimates the rigid fit uses: ``t_i - t_0 <= window``. Times are increasing, so they
    are the first ``mask.sum()`` estimates (what ``evo_ape --n_to_align`` counts)."""
    times = np.asarray(times, float)
    return times - times[0] <= window


def fit_rotation_sd_deg(aligned: np.ndarray, truth_at: np.ndarray, mask: np.ndarray) -> float:
    """How well the rigid fit over ``mask`` pins the rotation (deg): with the fit's residuals
    ``e_i`` (per axis ``s^2 = sum |e_i|^2 / 2n``) and the truth's spread about its centroid ``c``,
    ``sd(phi) = s / sqrt(sum |g_i - c|^2)``. A lower bound: the residuals of a drifting estimate
    are correlated along the path. At a distance ``d`` from ``c`` it moves a point by ``d sd(phi)``."""
    g = truth_at[mask, :2]
    e = aligned[mask, :2] - g
    spread = float(np.sum((g - g.mean(0)) ** 2))
    s = float(np.sqrt(np.sum(e ** 2) / (2 * max(len(g), 1))))
    return float(np.degrees(s / np.sqrt(spread))) if spread > 0 else float("inf")


def align_first_window(times: np.ndarray, poses: np.ndarray, gt_t: np.ndarray, gt: np.ndarray,
                       window: float = 300.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigid fit of ``poses`` onto truth over ``t - times[0] <= window``; returns
    ``(aligned poses, R, t)``. Estimates outside the truth's time span are refused."""
    truth_at = interpolate_poses(times, gt_t, gt, ends="raise", angle="circular")
    _, R, t = fit_first_window(times, poses, truth_at, window)
    return apply_rigid_2d(R, t, poses), R, t


def fit_first_window(times: np.ndarray, poses: np.ndarray, truth_at: np.ndarray,
                     window: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rigid fit of ``poses`` onto ``truth_at`` (the truth at the same ``times``) over
    ``t - times[0] <= window``: ``(the fit's mask, R, t)``; fewer than two estimates in the
    window is a :class:`DataError`."""
    mask = fit_mask(times, window)
    if mask.sum() < 2:
        raise DataError(f"fewer than two estimates in the first {window} s")
    R, t = align_rigid_2d(poses, truth_at, mask)
    return mask, R, t


def truth_covers(times: np.ndarray, truth_times: np.ndarray, max_gap: float) -> np.ndarray:
    """Which of ``times`` the truth covers: ``T_0 <= t <= T_N`` and the two truth samples that
    bracket ``t`` at most ``max_gap`` apart (a time on a sample is covered by it)."""
    times = np.asarray(times, dtype=float)
    tt = np.asarray(truth_times, dtype=float)
    if times.size == 0 or tt.size < 2:
        return np.zeros(times.shape, dtype=bool)
    k = np.clip(np.searchsorted(tt, times, side="right"), 1, len(tt) - 1)
    lo, hi = tt[k - 1], tt[k]
    on_sample = (np.abs(times - lo) <= 1e-9) | (np.abs(times - hi) <= 1e-9)
    return (times >= tt[0] - 1e-9) & (times <= tt[-1] + 1e-9) & (on_sample | (hi - lo <= max_gap))


@dataclass
class Score:
    """A trajectory scored against its truth over the part the truth covers: all poses in the
    truth's frame (``aligned``), which of them are ``scored``, and for those the truth at the
    same times (``truth_at``), the XY error of each, its statistics, the fit ``R, t`` and how
    many (first) scored estimates the fit used (0: no fit; all of them for a whole fit).
    ``fit`` names the fit of record (:data:`FIT_NONE`, :data:`FIT_WINDOW`, :data:`FIT_WHOLE`);
    ``n_window`` is how many estimates the first-window fit beside it (the drift view) used."""

    aligned: np.ndarray
    truth_at: np.ndarray
    errors: np.ndarray
    stats: dict[str, float]
    R: np.ndarray
    t: np.ndarray
    n_fit: int
    scored: np.ndarray
    fit: str = "none"
    n_window: int = 0


#: the fits of record a :class:`Score` can have
FIT_NONE, FIT_WINDOW, FIT_WHOLE = "none", "window", "whole"


def fit_entries(sc: Score, evaluation: Evaluation) -> dict[str, object]:
    """metrics.json's names of the fit of record: ``fit`` ("whole trajectory", "first W s",
    "none") and ``fit_window_s`` (W for a first-window fit, else None)."""
    if sc.fit == FIT_WHOLE:
        return {"fit": "whole trajectory", "fit_window_s": None}
    if sc.fit == FIT_WINDOW:
        return {"fit": f"first {evaluation.align_window:g} s", "fit_window_s": evaluation.align_window}
    return {"fit": "none", "fit_window_s": None}


def coverage_stats(times: np.ndarray, scored: np.ndarray, prefix: str) -> dict[str, float]:
    """How much of the trajectory was scored: the fraction of estimates (``{prefix}_coverage``),
    their count and the time span from the first to the last scored one."""
    times = np.asarray(times, dtype=float)
    span = float(times[scored][-1] - times[scored][0]) if scored.any() else 0.0
    return {f"{prefix}_coverage": float(scored.mean()) if scored.size else 0.0,
            f"{prefix}_scored": int(scored.sum()), f"{prefix}_unscored": int((~scored).sum()),
            f"{prefix}_scored_span_s": span}


def score(times: np.ndarray, poses: np.ndarray, truth: Truth, evaluation: Evaluation = Evaluation(),
          prefix: str = "xy_error") -> Score:
    """Score ``poses`` at ``times`` against ``truth`` as ``evaluation`` says (module docstring),
    over the estimates the truth covers (:func:`truth_covers`). Fewer than two of them (or than
    two in the fit's window) is a :class:`DataError`."""
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    scored = truth_covers(times, truth.times, evaluation.max_truth_gap)
    if scored.sum() < 2:
        raise DataError(f"the truth ({truth.label}, {truth.times[0]:.3f}-{truth.times[-1]:.3f} s) covers "
                        f"{int(scored.sum())} of the {len(times)} estimates, too few to score")
    ts, ps = times[scored], poses[scored]
    g = interpolate_poses(ts, truth.times, truth.poses, ends="raise", angle="circular")
    window = None
    if evaluation.align_window is not None:
        window, R_w, t_w = fit_first_window(ts, ps, g, evaluation.align_window)
    if evaluation.whole_fit:
        fit, mask = FIT_WHOLE, np.ones(len(ts), dtype=bool)
        R, t = align_rigid_2d(ps, g)
    elif window is not None:
        fit, mask, R, t = FIT_WINDOW, window, R_w, t_w
    else:
        fit, mask, R, t = FIT_NONE, None, np.eye(2), np.zeros(2)
    aligned = poses if mask is None else apply_rigid_2d(R, t, poses)
    err = np.hypot(aligned[scored, 0] - g[:, 0], aligned[scored, 1] - g[:, 1])
    stats = {**error_stats(err, prefix), **coverage_stats(times, scored, prefix)}
    if mask is not None:
        stats[f"{prefix}_align_rotation_sd_deg"] = fit_rotation_sd_deg(aligned[scored], g, mask)
    if fit == FIT_WINDOW:
        stats.update(_beside_stats(ps, g, np.ones(len(ts), dtype=bool), None, f"{prefix}_full_fit"))
    elif fit == FIT_WHOLE and window is not None:
        stats.update(_beside_stats(ps, g, window, ts, f"{prefix}_window_fit", evaluation.split_at))
    if evaluation.split_at is not None:
        stats.update(_split_stats(ts, err, evaluation.split_at, prefix))
    n_fit = 0 if mask is None else int(mask.sum())
    n_window = int(window.sum()) if fit == FIT_WHOLE and window is not None else 0
    return Score(aligned, g, err, stats, R, t, n_fit, scored, fit, n_window)


def _beside_stats(poses: np.ndarray, g: np.ndarray, mask: np.ndarray, times: Optional[np.ndarray], prefix: str,
                  split_at: Optional[float] = None) -> dict[str, float]:
    """The statistics after the other fit, the one beside the fit of record: the rigid fit of
    the scored ``poses`` onto ``g`` over ``mask`` (the whole trajectory, as ``evo_ape --align``
    makes it: its shape without the heading error a short first window's fit carries to the
    far end; or the first window: the drift view, and with ``split_at`` its halves, the first
    of which no later truth has touched), with its rotation and how well its residuals pin it."""
    R, t = align_rigid_2d(poses, g, mask)
    fitted = apply_rigid_2d(R, t, poses)
    err = np.hypot(fitted[:, 0] - g[:, 0], fitted[:, 1] - g[:, 1])
    stats = {**error_stats(err, prefix), f"{prefix}_rotation_deg": float(np.degrees(np.arctan2(R[1, 0], R[0, 0]))),
             f"{prefix}_rotation_sd_deg": fit_rotation_sd_deg(fitted, g, mask)}
    if split_at is not None and times is not None:
        stats.update(_split_stats(times, err, split_at, prefix))
    return stats


def _split_stats(times: np.ndarray, err: np.ndarray, split_at: float, prefix: str) -> dict[str, float]:
    """The statistics before and from ``split_at`` s after the first scored estimate."""
    stats: dict[str, float] = {}
    late = times - times[0] >= split_at
    if late.any():
        stats.update(error_stats(err[late], f"{prefix}_second_half"))
    if (~late).any():
        # the part a DGPS-guided choice may look at (docs/MARINA.md, the fair protocol)
        stats.update(error_stats(err[~late], f"{prefix}_first_half"))
    return stats
