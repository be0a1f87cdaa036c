"""Where the marina map's near-duplicate landmarks come from (docs/MARINA.md, "Where the
duplicates come from"): ``python -m linegraph.apps.studies.marina_duplicates [--old-map] [--set KEY=VALUE]``.

Runs the marina job (iSAM2 unless ``--set backend_name=...``; ``--old-map``: without the
streak test and absorbed lines, the map of many near-duplicates this study was written on;
``--set walls.graph.min_bearing_span_deg=0 --set walls.graph.min_pings=4 --set
'walls.graph.absorb=[10,3]' --set walls.graph.absorb_as=drop`` the earlier two options), records which landmark every
line observation went to (a :class:`~linegraph.estimation.backends.BackendObserver`, merges followed),
and prints, for each overlapping same-face near-duplicate pair of the final map (10 deg /
3 m, :mod:`linegraph.estimation.mapping.quality`), with ``big`` the landmark of more observations:

* both landmarks' sizes (length, observations);
* ``co-seen``: of the keyframes that saw ``small``, how many also saw ``big``;
* ``small vs big``: the mean angle between ``small``'s observations (placed with the final
  estimate) and ``big``'s line, and their spread;
* ``others``: the mean absolute angle residual of the *other* lines of those keyframes
  against their own landmarks. Small means the keyframe's heading is right, so a large
  ``small vs big`` is the line itself, not the pose.

Then, for the most-observed landmarks, how straight each face is: the perpendicular offset
of its lines' midpoints (placed with the estimate) from its line, spread overall and the
worst mean over eighths of its length (a kinked wall shows a large one). DGPS is not read,
except with ``--channel DX,DY``: then, read afterwards, the rms of the XY error (after the
job's fit) along and across that direction (the channel's, east/north metres), per half.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BackendObserver
from linegraph.estimation.backends.merging import branch_difference
from linegraph.apps.commandline import command_config, command_parser, float_list
from linegraph.geometry import transform_points
from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina
from linegraph.line_model import to_world
from linegraph.estimation.mapping.quality import same_face_index_pairs
from linegraph.sources.marina.config import WallFamilies, WallSettings
from linegraph.sources.marina.consistency import keyframe_cloud_pairs
from linegraph.sources.marina.source import build_stream, load_data
from linegraph.plotting import pyplot


class ObservationLog(BackendObserver):
    """Every ``(keyframe, landmark, observation)`` of a run, with merges followed to the kept landmark."""

    def __init__(self) -> None:
        self.lines: list[tuple[int, int, object]] = []
        self._kept: dict[int, int] = {}

    def on_line(self, k, landmark_id, observation, new) -> None:
        self.lines.append((k, landmark_id, observation))

    def on_merge(self, kept, retired) -> None:
        self._kept[retired] = kept

    def root(self, j: int) -> int:
        while j in self._kept:
            j = self._kept[j]
        return j


def angle_to(line: np.ndarray, pose: np.ndarray, obs) -> float:
    """Degrees from ``line`` (W) to the observation placed with ``pose``, in ``line``'s branch
    (:func:`~linegraph.estimation.backends.merging.branch_difference` gives ``line - observation``)."""
    m, _, _ = to_world(pose, obs.z)
    d, _ = branch_difference(np.asarray(line, dtype=float), m)
    return float(np.rad2deg(-d[1]))


def pair_rows(log: ObservationLog, estimate) -> tuple[list[str], list[tuple[int, int, float]]]:
    """One line of text per same-face duplicate pair (module docstring), and each pair's
    ``(big, small, mean angle of small's lines to big's line in deg)``."""
    lms = {lm.id: lm for lm in estimate.landmarks}
    ids = list(lms)
    poses = np.asarray(estimate.poses)
    by_lm: dict[int, list] = {}
    by_kf: dict[int, list] = {}
    for k, j, obs in log.lines:
        by_lm.setdefault(log.root(j), []).append((k, obs))
        by_kf.setdefault(k, []).append((log.root(j), obs))
    rows, pair_ids = [], []
    for a, b in same_face_index_pairs(estimate.landmark_segments(), estimate.landmark_fronts(), 10.0, 3.0):
        big, small = sorted((lms[ids[a]], lms[ids[b]]), key=lambda lm: -lm.n_obs)
        seen_big = {k for k, _ in by_lm.get(big.id, [])}
        mine = by_lm.get(small.id, [])
        rot = np.array([angle_to(big.line, poses[k], o) for k, o in mine])
        others = [abs(angle_to(lms[j].line, poses[k], o)) for k in {k for k, _ in mine}
                  for j, o in by_kf[k] if j in lms and j not in (big.id, small.id)]
        pair_ids.append((big.id, small.id, float(rot.mean())))
        rows.append(f"L{big.id} ({big.segment().length:.0f} m, {big.n_obs} obs) / L{small.id} "
                    f"({small.segment().length:.0f} m, {small.n_obs} obs): co-seen "
                    f"{sum(k in seen_big for k, _ in mine)}/{len(mine)}; small vs big {rot.mean():+.1f} "
                    f"+- {rot.std():.1f} deg; others {np.mean(others) if others else np.nan:.1f} deg")
    return rows, pair_ids


def straightness_rows(log: ObservationLog, estimate, n: int = 6) -> list[str]:
    """Midpoint offsets of the ``n`` most-observed landmarks (module docstring)."""
    poses = np.asarray(estimate.poses)
    rows = []
    for lm in sorted(estimate.landmarks, key=lambda lm: -lm.n_obs)[:n]:
        normal = np.array([np.cos(lm.line[1]), np.sin(lm.line[1])])
        tangent = np.array([-normal[1], normal[0]])
        mids = np.array([transform_points(poses[k], o.endpoints()).mean(0)
                         for k, j, o in log.lines if log.root(j) == lm.id])
        off, along = mids @ normal - lm.line[0], mids @ tangent
        edges = np.linspace(along.min(), along.max() + 1e-9, 9)
        part = [off[(along >= a) & (along < b)].mean() for a, b in zip(edges[:-1], edges[1:])
                if np.any((along >= a) & (along < b))]
        rows.append(f"L{lm.id} ({lm.segment().length:.0f} m, {len(mids)} lines): midpoint offset sd "
                    f"{off.std():.2f} m, worst eighth {max(part, key=abs):+.2f} m")
    return rows


def pair_figure(path, log: ObservationLog, estimate, stream, pairs: Sequence[tuple[int, int]]) -> None:
    """For each ``(big, small)`` pair: the echoes of the first keyframe that saw ``small``
    (placed with the estimate), both landmarks, and that keyframe's line."""
    plt = pyplot()
    clouds = dict(keyframe_cloud_pairs(stream, estimate))
    lms = {lm.id: lm for lm in estimate.landmarks}
    poses = np.asarray(estimate.poses)
    fig, axes = plt.subplots(1, len(pairs), figsize=(5 * len(pairs), 5), squeeze=False)
    for ax, (big, small) in zip(axes[0], pairs):
        k, obs = next((k, o) for k, j, o in log.lines if log.root(j) == small)
        echoes = transform_points(poses[k], clouds[k])
        ax.scatter(echoes[:, 0], echoes[:, 1], s=2, c="0.6", label=f"echoes of keyframe {k}")
        for j, colour in ((big, "tab:red"), (small, "tab:blue")):
            e = lms[j].segment().endpoints()
            ax.plot(e[:, 0], e[:, 1], color=colour, lw=1.5, label=f"landmark L{j}")
        e = transform_points(poses[k], obs.endpoints())
        ax.plot(e[:, 0], e[:, 1], "c--", lw=2, label=f"keyframe {k}'s line (to L{small})")
        ends = np.concatenate([lms[big].segment().endpoints(), lms[small].segment().endpoints()])
        ax.set_xlim(ends[:, 0].min() - 8, ends[:, 0].max() + 8)
        ax.set_ylim(ends[:, 1].min() - 8, ends[:, 1].max() + 8)
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def channel_rows(score, times: np.ndarray, direction: Sequence[float], split_at: float) -> list[str]:
    """RMS of the error along and across ``direction`` before and after ``split_at`` s (module docstring)."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    e = score.aligned[score.scored, :2] - score.truth_at[:, :2]
    times = np.asarray(times)[score.scored]
    late = times - times[0] >= split_at
    rows = []
    for name, part in (("first half", ~late), ("second half", late)):
        along, across = e[part] @ d, e[part] @ np.array([-d[1], d[0]])
        rows.append(f"{name}: rms along {np.sqrt(np.mean(along ** 2)):.2f} m, across {np.sqrt(np.mean(across ** 2)):.2f} m")
    return rows


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Print the duplicate pairs of a marina run (module docstring); ``--set`` / ``--config`` as ``linegraph marina``."""
    p = command_parser("python -m linegraph.apps.studies.marina_duplicates", __doc__.split("\n\n")[0], MarinaJobConfig)
    p.add_argument("--channel", default=None, metavar="DX,DY", type=float_list,
                   help="also print the DGPS error along and across this direction, per half")
    p.add_argument("--figure", default=None, metavar="PNG",
                   help="draw the four most rotated pairs (pair_figure)")
    p.add_argument("--old-map", action="store_true",
                   help="run without one landmark per wall (no streak test, no absorb, every family), as the "
                        "map was before; other options with --set walls.graph.KEY=VALUE")
    args = p.parse_args(argv)
    cfg = command_config(MarinaJobConfig, args)
    if args.old_map:
        cfg = replace(cfg, walls=WallFamilies(graph=WallSettings(), filter=WallSettings()))
    log = ObservationLog()
    res = run_marina(cfg, plot=False, progress=False, observers=[log])
    rows, pair_ids = pair_rows(log, res.run.estimate)
    print(f"{cfg.backend_name}: {len(res.run.estimate.landmarks)} landmarks, {len(rows)} same-face duplicate pairs "
          f"(10 deg / 3 m)")
    print("\n".join(rows))
    print("straightness of the most-observed faces:")
    print("\n".join(straightness_rows(log, res.run.estimate)))
    if args.channel is not None:
        print(f"DGPS, read afterwards (channel direction {args.channel}):")
        print("\n".join(channel_rows(res.score, res.run.estimate.times, args.channel,
                                      cfg.marina.split_at)))
    if args.figure:
        marina = cfg.resolved()[0]
        stream = build_stream(load_data(cfg.data, marina.verify_checksums), marina)
        pair_figure(args.figure, log, res.run.estimate, stream, [(b, s) for b, s, _ in sorted(pair_ids, key=lambda p: -abs(p[2]))[:4]])
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
