"""Evaluation against DGPS: local metres, time interpolation, rigid 2D fit over the first 300 s.

DGPS ``(lat, lon)`` -> ``(east, north)`` m about the first fix
(:func:`linegraph.datasets.latlon_to_local`); truth is linearly interpolated at each estimate
time; ``R, t`` minimise ``sum |R p_i + t - g_i|^2`` over the estimates with
``t_i - t_0 <= align_window`` only (Kabsch), and are applied to the whole trajectory, so
drift after the window shows in full. Statistics (mean, STD, max, RMSE) are over all estimates.
"""

from __future__ import annotations

import numpy as np

from linegraph.datasets import latlon_to_local
from linegraph.errors import DataError
from linegraph.evaluation import align_rigid_2d, apply_rigid_2d, error_stats, interpolate_poses


def dgps_track(dgps) -> tuple[np.ndarray, np.ndarray]:
    """DGPS as ``(times, (n, 3) east, north, 0)`` in local metres (psi unknown: 0)."""
    e, n = latlon_to_local(dgps.lat_deg, dgps.lon_deg)
    ok = np.isfinite(e) & np.isfinite(n)
    if ok.sum() < 2:
        raise DataError("DGPS: fewer than two finite fixes")
    return np.asarray(dgps.time)[ok], np.column_stack([e[ok], n[ok], np.zeros(ok.sum())])


def align_first_window(times: np.ndarray, poses: np.ndarray, gt_t: np.ndarray, gt: np.ndarray,
                       window: float = 300.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rigid fit of ``poses`` onto truth over ``t - times[0] <= window``; returns
    ``(aligned poses, R, t)``. Estimates outside the truth's time span are refused."""
    g = interpolate_poses(times, gt_t, gt)
    mask = times - times[0] <= window
    if mask.sum() < 2:
        raise DataError(f"fewer than two estimates in the first {window} s")
    R, t = align_rigid_2d(poses, g, mask)
    return apply_rigid_2d(R, t, poses), R, t


def evaluate(times, poses, gt_t, gt, window: float = 300.0, prefix: str = "xy_error"):
    """Aligned poses, per-estimate XY error and its statistics."""
    aligned, R, t = align_first_window(times, poses, gt_t, gt, window)
    g = interpolate_poses(times, gt_t, gt)
    err = np.hypot(aligned[:, 0] - g[:, 0], aligned[:, 1] - g[:, 1])
    return aligned, err, error_stats(err, prefix), (R, t)
