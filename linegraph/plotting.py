"""Figures of a run (trajectories over the map, XY error over time) and the one place that
picks the matplotlib backend for the whole package (:func:`pyplot`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import numpy as np


def pyplot():
    """``matplotlib.pyplot``, on the Agg backend unless one was chosen already.

    A notebook kernel (ipykernel sets ``MPLBACKEND``) keeps its inline backend; scripts,
    tests and CI, with no display, render to files with Agg.
    """
    import os

    import matplotlib

    if not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def trajectory_figure(path: str | Path, est_poses: np.ndarray, label: str, landmark_segments: np.ndarray,
                      truth_poses: Optional[np.ndarray] = None, truth_label: str = "ground truth",
                      dr_poses: Optional[np.ndarray] = None, walls: Optional[np.ndarray] = None,
                      axis_labels: Sequence[str] = ("x [m]", "y [m]"), title: str = "",
                      echoes: Optional[np.ndarray] = None) -> None:
    """The estimate, the truth and dead reckoning over the mapped walls (and the true ones, and
    the sonar echoes placed with the estimate in light grey), equal axes."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 8))
    if echoes is not None and len(echoes):
        ax.scatter(echoes[:, 0], echoes[:, 1], s=0.2, color="0.8", lw=0, rasterized=True,
                   label="sonar echoes (placed with the estimate)")
    for k, s in enumerate(walls if walls is not None else ()):
        ax.plot(s[:, 0], s[:, 1], color="0.75", lw=4, solid_capstyle="butt", label="true walls" if k == 0 else None)
    for k, s in enumerate(landmark_segments):
        ax.plot(s[:, 0], s[:, 1], color="tab:red", lw=1.2, label="mapped walls" if k == 0 else None)
    if truth_poses is not None:
        ax.plot(truth_poses[:, 0], truth_poses[:, 1], "k-", lw=1, label=truth_label)
    if dr_poses is not None:
        ax.plot(dr_poses[:, 0], dr_poses[:, 1], color="tab:orange", ls="--", lw=1, label="dead reckoning")
    ax.plot(est_poses[:, 0], est_poses[:, 1], color="tab:blue", lw=1.2, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel(axis_labels[0])
    ax.set_ylabel(axis_labels[1])
    ax.legend(fontsize=8, loc="upper right", markerscale=20)
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def error_figure(path: str | Path, errors: dict[str, tuple[np.ndarray, np.ndarray]], t0: float,
                 align_window: Optional[float] = None, title: str = "") -> None:
    """XY error over time, one line per ``name: (times, errors)``; the alignment window shaded."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name, (t, e) in errors.items():
        ax.plot(np.asarray(t) - t0, e, label=name)
    if align_window is not None:
        ax.axvspan(0, align_window, color="0.9", label="alignment window")
    ax.set_xlabel("time since start [s]")
    ax.set_ylabel("XY error [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
