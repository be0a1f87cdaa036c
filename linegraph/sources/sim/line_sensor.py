"""A line sensor for the line world: the visible parts of wall segments as noisy lines.

For a sensor at pose ``s`` (in W) every wall is sampled every ``sample_step`` metres; a
sample is visible when it is within ``max_range``, within half the field of view of the
sensor's x axis, and the ray from the sensor to it crosses no other wall first. Each run of
consecutive visible samples at least ``min_length`` long is one observation: its true line
in the sensor frame, perturbed by ``N(0, R)``, reported canonical, with the visible extent
projected on the noisy line. Sensor-frame lines are moved to the vehicle frame with
``g(z)`` of the mounting pose (covariance ``G_z R G_z^T``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from linegraph.frontend.scan import sensor_line_to_vehicle
from linegraph.geometry import Segment, compose, inverse_transform_points
from linegraph.stream import LineObservation


@dataclass(frozen=True)
class LineSensorConfig:
    """Range (m), field of view (rad), minimum visible length (m), line noise ``R`` as
    standard deviations ``(sigma_rho m, sigma_theta rad)``, mounting pose in the vehicle frame."""

    max_range: float = 10.0
    fov: float = np.deg2rad(90.0)
    min_length: float = 0.5
    sigma_rho: float = 0.05
    sigma_theta: float = np.deg2rad(1.0)
    sample_step: float = 0.05
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def R(self) -> np.ndarray:
        return np.diag([self.sigma_rho ** 2, self.sigma_theta ** 2])


def _ray_blocked(origin: np.ndarray, targets: np.ndarray, walls: np.ndarray, own: np.ndarray) -> np.ndarray:
    """For rays origin -> target (P of them), whether any wall other than ``own[p]`` cuts the
    ray strictly before the target. ``walls`` (S, 2, 2). Vectorised as a P x S test."""
    d = targets - origin  # (P, 2)
    a = walls[:, 0]  # (S, 2)
    e = walls[:, 1] - walls[:, 0]
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (P, S)
    w = a[None, :, :] - origin[None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / denom  # along the ray
        u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / denom  # along the wall
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (t < 1.0 - 1e-6) & (u >= 0.0) & (u <= 1.0)
    hit[np.arange(len(targets)), own] = False
    return hit.any(axis=1)


def _walls_within(origin: np.ndarray, walls: np.ndarray, radius: float) -> np.ndarray:
    """Indices (ascending) of the walls with a point within ``radius`` of ``origin``: the
    distance from ``origin`` to each segment, ``|a + clip(t, 0, 1) e - origin|`` with
    ``t = (origin - a).e / |e|^2``."""
    a = walls[:, 0]
    e = walls[:, 1] - a
    t = np.clip(np.einsum("ij,ij->i", origin - a, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
    d = a + t[:, None] * e - origin
    return np.flatnonzero(np.einsum("ij,ij->i", d, d) <= radius * radius)


def visible_parts(sensor_pose: Sequence[float], walls: np.ndarray, cfg: LineSensorConfig) -> list[tuple[int, np.ndarray]]:
    """``[(wall index, (2,2) world endpoints of a visible run), ...]`` for a sensor at ``sensor_pose``.

    Only walls within ``max_range`` are sampled: a farther wall has no sample in range and
    cannot cut a ray shorter than the range (the ray lies inside the range disk), so the
    result is the same as over all walls, at a cost set by the walls nearby, not the map
    (the long surveys of :mod:`linegraph.sources.sim.survey` have thousands)."""
    origin = np.asarray(sensor_pose[:2], dtype=float)
    walls = np.asarray(walls, dtype=float)
    near = _walls_within(origin, walls, cfg.max_range + 1e-6) if len(walls) else np.zeros(0, dtype=int)
    return [(int(near[i]), ends) for i, ends in _visible_parts_of(origin, sensor_pose, walls[near], cfg)]


def _visible_parts_of(origin: np.ndarray, sensor_pose, walls: np.ndarray, cfg: LineSensorConfig) -> list:
    """:func:`visible_parts` over the walls given (indices into them)."""
    samples, owner = [], []
    if not len(walls):
        return []
    for i, (p0, p1) in enumerate(walls):
        n = max(2, int(np.ceil(np.linalg.norm(p1 - p0) / cfg.sample_step)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        samples.append(p0 + s * (p1 - p0))
        owner.append(np.full(n, i))
    pts = np.vstack(samples)
    own = np.concatenate(owner)
    local = inverse_transform_points(sensor_pose, pts)
    r = np.hypot(local[:, 0], local[:, 1])
    b = np.arctan2(local[:, 1], local[:, 0])
    ok = (r <= cfg.max_range) & (np.abs(b) <= 0.5 * cfg.fov) & (r > 1e-3)
    idx = np.flatnonzero(ok)
    if idx.size:
        blocked = _ray_blocked(origin, pts[idx], walls, own[idx])
        ok[idx[blocked]] = False
    out = []
    start = 0
    for i, n in enumerate(len(s) for s in samples):
        vis = ok[start:start + n]
        wall_pts = pts[start:start + n]
        # runs of consecutive visible samples
        edges = np.flatnonzero(np.diff(np.concatenate([[0], vis.astype(int), [0]])))
        for a, b_ in zip(edges[::2], edges[1::2]):
            run = wall_pts[a:b_]
            if len(run) >= 2 and np.linalg.norm(run[-1] - run[0]) >= cfg.min_length:
                out.append((i, np.stack([run[0], run[-1]])))
        start += n
    return out


def observe_lines(pose: Sequence[float], walls: np.ndarray, cfg: LineSensorConfig, rng: np.random.Generator,
                  pan: float = 0.0) -> tuple[list[LineObservation], list[int]]:
    """Noisy vehicle-frame observations of the visible walls from vehicle ``pose`` (W).

    ``pan`` turns the sensor about its mount (a pan-tilt unit). Returns the observations and
    the index of the wall each came from (ground truth for evaluation).
    """
    mount = (cfg.mount[0], cfg.mount[1], cfg.mount[2] + pan)
    sensor_pose = compose(pose, mount)
    obs, ids = [], []
    for wall, ends in visible_parts(sensor_pose, walls, cfg):
        local = inverse_transform_points(sensor_pose, ends)
        true = Segment.from_endpoints(local[0], local[1])
        noisy = np.array([true.rho, true.theta]) + rng.normal(0.0, [cfg.sigma_rho, cfg.sigma_theta])
        obs.append(sensor_line_to_vehicle(mount, noisy, cfg.R, local))
        ids.append(wall)
    return obs, ids
