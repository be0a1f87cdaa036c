"""The three 10 m x 10 m line-extraction arenas (docs/METHOD.md §6) and their sonar paths.

The arenas are *data*: the scenarios ``extraction_arena_{1,2,3}`` (the map format of
:mod:`linegraph.sources.sim.world`, plus a ``sonar_poses`` list of ``[x, y, psi]`` in the map frame,
one per frame), read by :func:`load_arena` through :func:`linegraph.sources.sim.world.load_map`. This
module is also how they were made (``python -m linegraph.apps.bench.arenas [FOLDER]`` rewrites
them); the benchmarks only read the files, which stay fixed once results are published.

1. *Room with columns*: square walls, four square columns (0.6-0.8 m), one partial wall.
2. *Irregular hall*: chamfered corners (oblique walls), an L-shaped inner wall, rotated
   columns.
3. *Clutter*: square walls, two columns and fourteen random short lines (0.4-1.5 m).

The path is a smooth closed loop of 1000 poses with a heading that wobbles about the
tangent (so walls are seen from many angles); obstacles are placed at least 0.6 m from it.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from linegraph.errors import DataError
from linegraph.sources.sim.world import load_map
from linegraph.geometry import wrap_angle

N_POSES = 1000
ARENAS = ("extraction_arena_1", "extraction_arena_2", "extraction_arena_3")


def load_arena(name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(segments (N,2,2), poses (M,3))`` of an arena scenario (or a map file path)."""
    m = load_map(name)
    poses = np.asarray(m.extra.get("sonar_poses", []), dtype=float).reshape(-1, 3)
    if len(poses) == 0:
        raise DataError(f"{name}: no 'sonar_poses' in the map file")
    return m.segments, poses


def _box(cx, cy, w, h, angle=0.0) -> list[list[float]]:
    c, s = np.cos(angle), np.sin(angle)
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]]) @ np.array([[c, s], [-s, c]])
    corners += [cx, cy]
    return [[*corners[i], *corners[(i + 1) % 4]] for i in range(4)]


def _polyline(points, closed=False) -> list[list[float]]:
    pts = list(points) + ([points[0]] if closed else [])
    return [[*pts[i], *pts[i + 1]] for i in range(len(pts) - 1)]


def _path(rng: np.random.Generator, n: int = N_POSES) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ph = rng.uniform(0, 2 * np.pi, 2)
    x = 5.0 + 3.0 * np.cos(t) + 0.7 * np.cos(2 * t + ph[0])
    y = 5.0 + 3.0 * np.sin(t) + 0.7 * np.sin(3 * t + ph[1])
    heading = np.arctan2(np.gradient(y), np.gradient(x)) + 0.6 * np.sin(5 * t + ph[0])
    return np.column_stack([x, y, wrap_angle(heading)])


def _clear(segs, path, clearance: float) -> bool:
    seg = np.asarray(segs, dtype=float).reshape(-1, 2, 2)
    p = path[:, :2]
    a, b = seg[:, 0], seg[:, 1]
    v = b - a
    w = p[:, None, :] - a[None]
    u = np.clip((w * v[None]).sum(-1) / (v * v).sum(-1)[None], 0, 1)
    d = np.linalg.norm(w - u[..., None] * v[None], axis=-1)
    return bool(d.min() >= clearance)


def _place(rng, path, make, n: int, clearance: float = 0.6, tries: int = 2000) -> list:
    out = []
    for _ in range(tries):
        if len(out) >= n:
            break
        segs = make(rng)
        if _clear(segs, path, clearance):
            out.extend(segs)
    return out


def make_arena(k: int) -> dict:
    """Build arena ``k`` (1, 2 or 3) deterministically (seed ``100 + k``)."""
    rng = np.random.default_rng(100 + k)
    path = _path(rng)
    if k == 1:
        segs = _polyline([(0, 0), (10, 0), (10, 10), (0, 10)], closed=True)
        segs += _place(rng, path, lambda r: _box(*r.uniform(1.0, 9.0, 2), *([r.uniform(0.6, 0.8)] * 2)), 16)
        segs += _place(rng, path, lambda r: [[*(p := r.uniform(1, 9, 2)), *(p + [r.uniform(1.5, 2.5), 0])]], 1)
        desc = "room with square columns and a partial wall"
    elif k == 2:
        segs = _polyline([(1.5, 0), (8.5, 0), (10, 1.5), (10, 7), (8, 10), (2, 10), (0, 8.5), (0, 1.5)], closed=True)
        segs += _place(rng, path, lambda r: _polyline([(p := r.uniform(2, 6.5, 2)), p + [1.6, 0], p + [1.6, 1.2]]), 2)
        segs += _place(rng, path, lambda r: _box(*r.uniform(1.0, 9.0, 2), 0.7, 0.5, r.uniform(0, np.pi)), 12)
        desc = "irregular hall: chamfered corners, L-shaped inner wall, rotated columns"
    elif k == 3:
        segs = _polyline([(0, 0), (10, 0), (10, 10), (0, 10)], closed=True)
        segs += _place(rng, path, lambda r: _box(*r.uniform(1.0, 9.0, 2), 0.6, 0.6), 8)

        def short(r):
            p = r.uniform(0.5, 9.5, 2)
            a = r.uniform(0, np.pi)
            return [[*p, *(p + r.uniform(0.4, 1.5) * np.array([np.cos(a), np.sin(a)]))]]
        segs += _place(rng, path, short, 14)
        desc = "clutter: walls, two columns, random short lines"
    else:
        raise ValueError(f"arena must be 1, 2 or 3, got {k}")
    return {"name": f"extraction_arena_{k}", "description": f"Line-extraction arena {k} (10 m x 10 m): {desc}. "
            "sonar_poses: [x, y, psi] of the sonar head in the map frame, one per frame.",
            "units": "m", "segments": np.round(np.asarray(segs, dtype=float), 4).tolist(),
            "sonar_poses": np.round(path, 5).tolist()}


def write_arenas(folder: str | Path) -> list[Path]:
    """Write the three arena files into ``folder`` (created if missing)."""
    Path(folder).mkdir(parents=True, exist_ok=True)
    out = []
    for k in (1, 2, 3):
        p = Path(folder) / f"extraction_arena_{k}.json"
        p.write_text(json.dumps(make_arena(k), indent=1))
        out.append(p)
    return out


if __name__ == "__main__":  # pragma: no cover
    import sys

    from linegraph.sources.data import scenario_dir
    for p in write_arenas(sys.argv[1] if len(sys.argv) > 1 else scenario_dir()):
        print(p)
