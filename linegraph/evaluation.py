"""Trajectory evaluation: XY error against ground truth, TUM files, metrics.

TUM format: one pose per line, ``t x y z qx qy qz qw`` (z = 0, rotation about z by psi),
readable by ``evo``. Errors are origin-aligned: no fit hides drift unless a caller aligns
explicitly (:func:`align_rigid_2d`, used for the marina's first-300-s alignment).
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from linegraph.errors import DataError
from linegraph.geometry import rot2, wrap_angle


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


def interpolate_poses(t_query: np.ndarray, times: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``(x, y)`` and circular interpolation of ``psi`` at ``t_query``.

    Query times outside ``[times[0], times[-1]]`` raise: extrapolated truth is no truth.
    """
    times = np.asarray(times, float)
    if np.any(np.diff(times) <= 0):
        raise DataError("interpolate_poses: reference times must be strictly increasing")
    tq = np.asarray(t_query, float)
    if tq.size and (tq.min() < times[0] - 1e-9 or tq.max() > times[-1] + 1e-9):
        raise DataError(f"query times [{tq.min()}, {tq.max()}] outside reference [{times[0]}, {times[-1]}]")
    x = np.interp(tq, times, poses[:, 0])
    y = np.interp(tq, times, poses[:, 1])
    c = np.interp(tq, times, np.cos(poses[:, 2]))
    s = np.interp(tq, times, np.sin(poses[:, 2]))
    return np.column_stack([x, y, np.arctan2(s, c)])


def xy_errors(est_times, est_poses, gt_times, gt_poses) -> np.ndarray:
    """Euclidean XY error of each estimate against ground truth interpolated at its time."""
    gt = interpolate_poses(est_times, gt_times, gt_poses)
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


__all__ = ["write_tum", "read_tum", "interpolate_poses", "xy_errors", "error_stats", "align_rigid_2d",
           "apply_rigid_2d", "rot2"]
