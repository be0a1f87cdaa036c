"""The frontend figure: a simulated MB2250 polar image with the extracted lines over it.

``python -m linegraph.apps.studies.frontend_figure docs/frontend.png [--seed N]`` writes it. Left: the
polar image (bearing x range, as the sonar delivers it) with the category-c first-peak
points and the split-and-merge segments drawn back into polar coordinates. Right: the same
scan in the head frame (x forward, y left) with the true walls for comparison.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from linegraph.apps.bench.arenas import load_arena
from linegraph.frontend import extract_lines
from linegraph.frontend.image import extract_points
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import simulate_image, visible_lines
from linegraph.geometry import inverse_transform_points


def _polar_curve(seg, n: int = 60):
    p = np.linspace(seg.endpoints()[0], seg.endpoints()[1], n)
    return np.rad2deg(np.arctan2(p[:, 1], p[:, 0])), np.hypot(p[:, 0], p[:, 1])


def render_frontend_figure(path: str | Path, seed: int = 0, arena: str = "extraction_arena_3",
                           pose_index: int = 580) -> Path:
    """Simulate one frame (seed ``seed``), extract lines, write the two-panel PNG to ``path``."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    segments, poses = load_arena(arena)
    pose = poses[pose_index % len(poses)]
    rng = np.random.default_rng(seed)
    im = simulate_image(segments, pose, MB2250, rng)
    pts = extract_points(im.intensity, im.bearings, im.ranges, 0.01, MB2250.min_range)
    lines = extract_lines(*pts.category("c"))
    vis = visible_lines(im, segments, pose)

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(13, 5.6), gridspec_kw={"width_ratios": [1.1, 1]})
    b_deg = np.rad2deg(im.bearings)
    ax0.imshow(np.sqrt(np.clip(im.intensity.T, 0, 1)), origin="lower", aspect="auto", cmap="magma",
               extent=[b_deg[0], b_deg[-1], im.ranges[0], im.ranges[-1]])
    ax0.plot(np.rad2deg(pts.bearing[pts.peak]), pts.range[pts.peak], ",", color="cyan", alpha=0.6)
    for ln in lines:
        bb, rr = _polar_curve(ln.segment)
        ax0.plot(bb, rr, "-", color="lime", lw=1.6)
    ax0.set_xlim(b_deg[0], b_deg[-1])
    ax0.set_xlabel("bearing (deg, CCW from boresight)")
    ax0.set_ylabel("range (m)")
    ax0.set_title(f"simulated MB2250 polar image (sqrt intensity), {len(lines)} lines")

    fan = np.linspace(im.bearings[0], im.bearings[-1], 100)
    ax1.plot(np.r_[0, 10 * np.cos(fan), 0], np.r_[0, 10 * np.sin(fan), 0], color="0.7", lw=0.8)
    walls = inverse_transform_points(pose, segments.reshape(-1, 2)).reshape(-1, 2, 2)
    for k, w in enumerate(walls):
        ax1.plot(w[:, 0], w[:, 1], "-", color="0.45", lw=1.0, label="map walls" if k == 0 else None)
    for k, v in enumerate(vis):
        e = v.segment.endpoints()
        ax1.plot(e[:, 0], e[:, 1], "-", color="tab:blue", lw=5, alpha=0.35, label="visible (truth)" if k == 0 else None)
    xy = np.column_stack([pts.range * np.cos(pts.bearing), pts.range * np.sin(pts.bearing)])
    ax1.scatter(xy[:, 0], xy[:, 1], s=0.3, c=pts.intensity, cmap="magma", label="first-peak points")
    for k, ln in enumerate(lines):
        e = ln.segment.endpoints()
        ax1.plot(e[:, 0], e[:, 1], "-", color="lime", lw=1.8, label="split & merge (c)" if k == 0 else None)
    ax1.plot(0, 0, "k^", ms=8)
    ax1.set_xlim(-0.5, 10.5)
    ax1.set_ylim(-7.5, 7.5)
    ax1.set_aspect("equal")
    ax1.set_xlabel("x forward (m)")
    ax1.set_ylabel("y left (m)")
    ax1.set_title("head frame: points, extracted lines, truth")
    ax1.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description="write the frontend figure (simulated polar image + extracted lines)")
    p.add_argument("path", nargs="?", default="docs/frontend.png")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    print(render_frontend_figure(args.path, args.seed))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
