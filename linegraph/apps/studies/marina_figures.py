"""Evidence figure for the sonar mounting: map entropy against the head's zero direction.

For both rotation senses ``s = +1, -1`` and zero directions ``a0`` over the full circle, every
scan point within ``max_range`` is placed with compass dead reckoning at its ping time
(:func:`linegraph.sources.marina.calibration.place_points`) and the entropy ``H`` (nats) of the 2D
histogram of all points is computed (:func:`~linegraph.sources.marina.calibration.map_entropy`).
Lower is sharper. Coarse panel: 2-deg steps, 0.5-m cells, every 4th point; fine panel:
0.5-deg steps about the best coarse angle, 0.25-m cells, all points. No DGPS is used.

``python -m linegraph.apps.studies.marina_figures OUT.png`` writes the figure from the bundled data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from linegraph.sources.datasets import load_bundled, point_times
from linegraph.sources.marina.calibration import mounting_sweep
from linegraph.geometry import interpolate_poses
from linegraph.sources.marina.navigation import NavConfig, dead_reckon, navigation_series
from linegraph.apps.pipeline import read_tum
from linegraph.evaluation.outputs import GROUND_TRUTH, TRAJECTORY_ALIGNED
from linegraph.plotting import pyplot


def mounting_entropy(data, nav_cfg=None, max_range: float = 50.0):
    """Coarse and fine entropy sweeps; returns ``(coarse SweepResult, fine SweepResult)``."""
    nav = navigation_series(data.dvl, data.mti, nav_cfg or NavConfig())
    track = dead_reckon(nav)  # calibrated compass: the whole map needs absolute heading
    tp = point_times(data.scans, data.pings)
    ok = (tp >= nav.t[0]) & (tp <= nav.t[-1]) & (data.scans.range <= max_range)
    poses = interpolate_poses(tp[ok], nav.t, track, ends="hold", angle="circular")
    a, r = data.scans.theta[ok], data.scans.range[ok]
    sub = slice(None, None, 4)  # the coarse sweep only needs the shape of the curve
    coarse = mounting_sweep(poses[sub], a[sub], r[sub], np.deg2rad(np.arange(0.0, 360.0, 2.0)), cell=0.5)
    s_best, a_best, _ = coarse.best()
    fine_angles = a_best + np.deg2rad(np.arange(-8.0, 8.01, 0.5))
    fine = mounting_sweep(poses, a, r, fine_angles, senses=(s_best,), cell=0.25)
    return coarse, fine


def mounting_figure(data, out: Path) -> dict:
    """Write the two-panel entropy figure to ``out``; return the numbers shown."""
    coarse, fine = mounting_entropy(data)
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for i, s in enumerate(coarse.senses):
        ax[0].plot(np.rad2deg(coarse.angles), coarse.H[i], label=f"sense s = {int(s):+d}")
    ax[0].set_xlabel("zero direction a0 [deg]")
    ax[0].set_ylabel("map entropy [nats]")
    ax[0].set_title("coarse: 2-deg steps, 0.5-m cells, 1/4 of the points")
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    s_best, a_best, h_best = fine.best()
    ax[1].plot(np.rad2deg(fine.angles), fine.H[0], "o-", ms=3)
    ax[1].axvline(np.rad2deg(a_best), color="k", ls=":", label=f"best {np.rad2deg(a_best):.1f} deg")
    ax[1].set_xlabel("zero direction a0 [deg]")
    ax[1].set_title(f"fine: s = {s_best:+d}, 0.5-deg steps, 0.25-m cells, all points")
    ax[1].legend()
    ax[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    best = {int(s): (float(np.rad2deg(coarse.angles[np.argmin(coarse.H[i])])), float(coarse.H[i].min()))
            for i, s in enumerate(coarse.senses)}
    return {"coarse_best_per_sense": best, "fine_best_deg": float(np.rad2deg(a_best)) % 360.0,
            "fine_best_entropy": h_best,
            "fine": dict(zip(np.round(np.rad2deg(fine.angles) % 360.0, 1).tolist(), np.round(fine.H[0], 4).tolist()))}


def compare_runs_figure(run_dirs: dict, out: Path) -> dict:
    """Trajectories (aligned) over DGPS and XY error over time for several finished runs.

    ``run_dirs`` maps a backend name to the folder a ``linegraph marina`` run wrote; the
    figure is built from their ``trajectory_aligned.tum`` / ``ground_truth.tum`` only. Returns the
    mean XY error per backend, recomputed from those files.
    """
    plt = pyplot()

    fig, (ax_map, ax_err) = plt.subplots(1, 2, figsize=(13, 6), gridspec_kw={"width_ratios": [1, 1.6]})
    means, gt_drawn = {}, False
    for name, folder in run_dirs.items():
        t, p = read_tum(Path(folder) / TRAJECTORY_ALIGNED)
        tg, g = read_tum(Path(folder) / GROUND_TRUTH)
        if not gt_drawn:
            ax_map.plot(g[:, 0], g[:, 1], "k-", lw=1.5, label="DGPS")
            gt_drawn = True
        err = np.hypot(p[:, 0] - g[:, 0], p[:, 1] - g[:, 1])
        means[name] = float(err.mean())
        ax_map.plot(p[:, 0], p[:, 1], lw=1, label=name)
        ax_err.plot(t - t[0], err, lw=1, label=f"{name} (mean {err.mean():.2f} m)")
    ax_map.set_aspect("equal")
    ax_map.set_xlabel("east [m]")
    ax_map.set_ylabel("north [m]")
    ax_map.legend(fontsize=8)
    ax_err.axvspan(0, 300, color="0.9", label="alignment window")
    ax_err.set_xlabel("time since start [s]")
    ax_err.set_ylabel("XY error [m]")
    ax_err.grid(alpha=0.3)
    ax_err.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return means


def main(argv=None) -> int:
    """``python -m linegraph.apps.studies.marina_figures OUT.png``: the sonar-mounting figure of docs/MARINA.md."""
    p = argparse.ArgumentParser(prog="python -m linegraph.apps.studies.marina_figures", description=main.__doc__)
    p.add_argument("out", metavar="OUT.png", help="the figure to write")  # a parser, so --help is no file name
    args = p.parse_args(argv)
    print(mounting_figure(load_bundled(), Path(args.out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
