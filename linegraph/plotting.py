"""Figures: trajectories over the map, error over time, and the one place that picks the
matplotlib backend for the whole package (:func:`pyplot`)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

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



def plot_run(path: str | Path, gt_poses: np.ndarray, est_poses: np.ndarray, landmark_segments: np.ndarray,
             true_walls: Optional[np.ndarray] = None, dr_poses: Optional[np.ndarray] = None,
             err_times: Optional[np.ndarray] = None, errors: Optional[dict[str, np.ndarray]] = None,
             title: str = "") -> None:
    """Two panels: trajectories and mapped walls (left), XY error over time (right)."""
    plt = pyplot()
    ncols = 2 if errors else 1
    fig, axes = plt.subplots(1, ncols, figsize=(7 * ncols, 6), squeeze=False)
    ax = axes[0, 0]
    if true_walls is not None:
        for k, s in enumerate(true_walls):
            ax.plot(s[:, 0], s[:, 1], color="0.75", lw=4, solid_capstyle="butt", label="true walls" if k == 0 else None)
    for k, s in enumerate(landmark_segments):
        ax.plot(s[:, 0], s[:, 1], color="tab:red", lw=1.5, label="mapped lines" if k == 0 else None)
    ax.plot(gt_poses[:, 0], gt_poses[:, 1], "k-", lw=1, label="ground truth")
    if dr_poses is not None:
        ax.plot(dr_poses[:, 0], dr_poses[:, 1], color="tab:orange", lw=1, ls="--", label="dead reckoning")
    ax.plot(est_poses[:, 0], est_poses[:, 1], color="tab:blue", lw=1.2, label="estimate")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize=8, frameon=False)
    ax.set_title(title)
    if errors:
        ax = axes[0, 1]
        for name, e in errors.items():
            ax.plot(err_times[: len(e)], e, label=name)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("XY error [m]")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
