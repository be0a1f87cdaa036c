"""3D sonar simulation over a triangle mesh with Open3D's ``RaycastingScene`` (docs/METHOD.md §4.2, beyond).

World frame W: x, y as in the 2D maps, z up (depth is negative z), metres. The vehicle is at
``(x, y, z)`` with heading ``psi``. The sonar head sits at the vehicle origin on a pan-tilt
unit: ``pan`` rotates about the vehicle's z axis (CCW positive, added to ``psi``), ``tilt``
about the head's y axis, **positive tilt pointing the boresight down**. In the head frame a
ray of bearing ``b`` (CCW from the boresight) and elevation ``e`` (up positive) has direction
``(cos e cos b, cos e sin b, sin e)``; in W it is ``R_z(psi + pan) R_y(tilt)`` of that.

Each beam is sampled by ``n_vertical`` rays across its vertical beam width; every ray hit
adds the incidence-dependent Gaussian profile (amplitude divided by ``n_vertical``) at its
slant range, so the result is the same :class:`~linegraph.frontend.simulate.PolarImage` as
the 2D simulator (with ``hit_segment`` the hit triangle's label, e.g. the 2D segment an
extruded wall came from). Incidence ``beta``: ``cos beta = |d . n|`` with the triangle normal.

Open3D is imported inside the functions that need it (it is slow to import).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linegraph.frontend.sensors import MB2250, SonarModel
from linegraph.frontend.simulate import (ImageNoise, PolarImage, resolve_noise, _as_segments, add_image_noise,
                                         render_returns)


@dataclass
class Mesh:
    """Triangle mesh: ``vertices`` (V, 3) m in W, ``triangles`` (T, 3) vertex indices,
    ``labels`` (T,) an integer per triangle (extruded wall: its 2D segment index; other
    parts: ids <= -2; -1 means "no hit" in a PolarImage)."""

    vertices: np.ndarray
    triangles: np.ndarray
    labels: np.ndarray

    def __add__(self, other: "Mesh") -> "Mesh":
        return Mesh(np.vstack([self.vertices, other.vertices]),
                    np.vstack([self.triangles, other.triangles + len(self.vertices)]),
                    np.concatenate([self.labels, other.labels]))

    @staticmethod
    def empty() -> "Mesh":
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int), np.zeros(0, dtype=int))


def extrude_segments(segments, z_min: float = -6.0, z_max: float = 0.5) -> Mesh:
    """Vertical walls: each 2D segment becomes a quad (two triangles) from ``z_min`` to ``z_max``."""
    seg = _as_segments(segments)
    n = len(seg)
    p0, p1 = seg[:, 0], seg[:, 1]
    v = np.concatenate([np.column_stack([p0, np.full(n, z_min)]), np.column_stack([p1, np.full(n, z_min)]),
                        np.column_stack([p1, np.full(n, z_max)]), np.column_stack([p0, np.full(n, z_max)])])
    i = np.arange(n)
    a, b, c, d = i, i + n, i + 2 * n, i + 3 * n
    tri = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return Mesh(v, tri, np.concatenate([i, i]))


def box(center, size, yaw: float = 0.0, label: int = -4) -> Mesh:
    """Axis-aligned (then yawed about z) box of ``size = (sx, sy, sz)`` centred at ``center``."""
    sx, sy, sz = (0.5 * float(s) for s in size)
    corners = np.array([[x, y, z] for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)])
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    v = corners @ R.T + np.asarray(center, dtype=float)
    # faces (outward normals by right-hand winding): -z, +z, -y, +y, -x, +x
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tri = np.array([t for q in quads for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))])
    return Mesh(v, tri, np.full(len(tri), label))


def pillar(cx: float, cy: float, radius: float, z_min: float = -6.0, z_max: float = 0.5, sides: int = 24,
           label: int = -2) -> Mesh:
    """A vertical cylinder (prism of ``sides`` faces, no caps) -- a pier pile."""
    a = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([cx + radius * np.cos(a), cy + radius * np.sin(a)])
    segs = np.stack([ring, np.roll(ring, -1, axis=0)], axis=1)
    m = extrude_segments(segs, z_min, z_max)
    return Mesh(m.vertices, m.triangles, np.full(len(m.triangles), label))


def cross_beam(p0, p1, z: float, height: float = 0.3, width: float = 0.3, label: int = -3) -> Mesh:
    """A horizontal beam between the 2D points ``p0`` and ``p1`` at height ``z`` (its centre)."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    mid = 0.5 * (p0 + p1)
    d = p1 - p0
    return box((mid[0], mid[1], z), (np.hypot(*d), width, height), float(np.arctan2(d[1], d[0])), label)


def make_scene(mesh: Mesh):
    """An Open3D ``RaycastingScene`` holding ``mesh`` (float32 vertices)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.triangles, dtype=np.uint32)))
    return scene


def ray_directions(bearings, elevations, psi: float, pan: float, tilt: float) -> np.ndarray:
    """Unit ray directions in W, shape ``(n_elevations, n_bearings, 3)`` (see module doc)."""
    b = np.asarray(bearings, dtype=float)[None, :]
    e = np.asarray(elevations, dtype=float)[:, None]
    d = np.stack(np.broadcast_arrays(np.cos(e) * np.cos(b), np.cos(e) * np.sin(b), np.sin(e)), axis=-1)
    ct, st = np.cos(tilt), np.sin(tilt)
    Ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])    # +tilt: boresight down
    h = psi + pan
    ch, sh = np.cos(h), np.sin(h)
    Rz = np.array([[ch, -sh, 0], [sh, ch, 0], [0, 0, 1]])
    return d @ (Rz @ Ry).T


def simulate_image_3d(mesh: Mesh, pose, pan: float = 0.0, tilt: float = 0.0, sensor: SonarModel = MB2250,
                      rng: np.random.Generator | None = None, noise: ImageNoise | None = None,
                      n_vertical: int | None = None, scene=None) -> PolarImage:
    """Polar image of ``mesh`` from the vehicle ``pose = (x, y, z, psi)`` (W) at ``pan``, ``tilt`` (rad).

    ``n_vertical`` rays per beam (default: one per degree of vertical beam width, at least
    one). Pass a ``scene`` from :func:`make_scene` to reuse it across frames. Randomness as in
    :func:`~linegraph.frontend.simulate.simulate_image` (``rng=None``: clean image).
    """
    noise = resolve_noise(rng, noise)
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"pose must be finite (x, y, z, psi), got {pose}")
    import open3d as o3d

    if scene is None:
        scene = make_scene(mesh)
    nv = n_vertical or max(1, int(np.ceil(sensor.beam_width_v_deg)))
    half = 0.5 * np.deg2rad(sensor.beam_width_v_deg)
    elev = np.zeros(1) if nv == 1 else np.linspace(-half, half, nv)
    bearings = sensor.bearings()
    ranges = sensor.ranges()
    d = ray_directions(bearings, elev, pose[3], pan, tilt)                     # (nv, B, 3)
    rays = np.concatenate([np.broadcast_to(pose[:3], d.shape), d], axis=-1).reshape(-1, 6)
    ans = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    t = ans["t_hit"].numpy().astype(float).reshape(nv, -1)
    prim = ans["primitive_ids"].numpy().astype(np.int64).reshape(nv, -1)
    nrm = ans["primitive_normals"].numpy().astype(float).reshape(nv, -1, 3)
    ok = np.isfinite(t) & (t >= sensor.min_range) & (t <= sensor.max_range)
    cosb = np.abs(np.einsum("vbk,vbk->vb", d, nrm))
    beta = np.arccos(np.clip(cosb, 0.0, 1.0))
    img = np.zeros((len(bearings), len(ranges)), dtype=np.float32)
    for j in range(nv):  # one layer per call: (row, col) pairs stay unique within a call
        rows = np.flatnonzero(ok[j])
        render_returns(img, ranges, rows, t[j], beta[j], sensor, rng, noise, gain=1.0 / nv)
    add_image_noise(img, rng, noise)
    # ground truth per beam: the first (nearest) return over the vertical rays
    t_ok = np.where(ok, t, np.inf)
    first = np.argmin(t_ok, axis=0)
    cols = np.arange(len(bearings))
    r_first = t_ok[first, cols]
    hit = np.isfinite(r_first)
    labels = np.asarray(mesh.labels)
    seg = np.full(len(bearings), -1)
    seg[hit] = labels[prim[first, cols][hit]]
    return PolarImage(img, bearings, ranges, np.where(hit, r_first, np.nan), seg,
                      np.where(hit, beta[first, cols], np.nan))
