"""Candidate look points around the vehicle (docs/METHOD.md §5.2), in the vehicle frame.

Two layouts, both limited to the disc ``r <= r_max`` and both with spacing about ``g_s``:

* **square**: rows and columns from the top-left corner ``(-r_max, +r_max)`` of the
  ``2 r_max`` square, ``x_i = -r_max + i g_s``, ``y_j = r_max - j g_s``; points outside the
  disc are dropped, and so is the vehicle itself (``r = 0`` has no bearing).
* **spiral**: an Archimedean spiral ``r = a phi`` with ``a = g_s / (2 pi)`` (so successive
  layers are ``g_s`` apart), sampled every ``g_s`` of arc length. The arc length is
  ``s(phi) = a/2 (phi sqrt(1 + phi^2) + asinh(phi))``; since ``r`` grows strictly with
  ``phi``, every point lies at a distinct range.

Each point carries its Cartesian ``(x, y)`` and polar ``(r, b)`` coordinates, ``b`` the
bearing in ``(-pi, pi]`` (x forward, y left). Grids depend only on ``(kind, r_max, g_s)``
and are cached (read-only arrays), so a control loop pays for each grid once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from linegraph.errors import ConfigError

GRID_KINDS = ("square", "spiral")


@dataclass(frozen=True)
class Grid:
    """Look points in the vehicle frame: ``x, y`` (m), range ``r`` (m), bearing ``b`` (rad),
    all float64 and read-only (grids are shared through a cache). :attr:`packed` holds the
    float32 copies the weight kernels work on.
    """

    kind: str
    max_range: float
    spacing: float
    x: np.ndarray
    y: np.ndarray
    r: np.ndarray
    b: np.ndarray

    @cached_property
    def packed(self) -> "PackedGrid":
        """The grid as the weight kernels want it (float32, row vectors), built once."""
        f = np.float32
        arrays = [np.ascontiguousarray(a, dtype=f) for a in (
            self.b[None, :], self.r[None, :], (self.r * self.r)[None, :],
            np.stack([np.cos(self.b), np.sin(self.b)]), np.stack([self.x, self.y, np.ones_like(self.x)]))]
        for a in arrays:
            a.setflags(write=False)
        return PackedGrid(*arrays)

    def __len__(self) -> int:
        return int(self.x.size)


@dataclass(frozen=True)
class PackedGrid:
    """Float32 row vectors ``b, r, r2`` (1, G), unit rays ``u = (cos b, sin b)`` (2, G) and
    homogeneous points ``xy1 = (x, y, 1)`` (3, G): with these, every dot product the weights
    need (ray . normal, point . endpoint) is one matrix product."""

    b: np.ndarray
    r: np.ndarray
    r2: np.ndarray
    u: np.ndarray
    xy1: np.ndarray


def _check(max_range: float, spacing: float) -> tuple[float, float]:
    max_range, spacing = float(max_range), float(spacing)
    if not (np.isfinite(max_range) and max_range > 0):
        raise ConfigError(f"grid max_range must be a positive finite number, got {max_range}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ConfigError(f"grid spacing must be a positive finite number, got {spacing}")
    if spacing > 2 * max_range:
        raise ConfigError(f"grid spacing {spacing} m exceeds the grid's diameter {2 * max_range} m")
    # A pathological spacing would build a huge grid; 4e6 points is far beyond any use.
    if (max_range / spacing) ** 2 * np.pi > 4e6:
        raise ConfigError(f"grid spacing {spacing} m is too fine for max_range {max_range} m (over 4e6 points)")
    return max_range, spacing


def _frozen(kind: str, max_range: float, spacing: float, x: np.ndarray, y: np.ndarray) -> Grid:
    r = np.hypot(x, y)
    b = np.arctan2(y, x)
    b[b == -np.pi] = np.pi  # keep bearings in (-pi, pi] like wrap_angle
    arrays = [np.ascontiguousarray(a, dtype=float) for a in (x, y, r, b)]
    for a in arrays:
        a.setflags(write=False)
    return Grid(kind, max_range, spacing, *arrays)


def square_grid(max_range: float, spacing: float) -> Grid:
    """Square grid from the top-left corner of the ``2 r_max`` square, clipped to the disc."""
    max_range, spacing = _check(max_range, spacing)
    n = int(np.floor(2 * max_range / spacing + 1e-9)) + 1
    steps = np.arange(n) * spacing
    xs = -max_range + steps
    ys = max_range - steps
    # Rows run top (y = +r_max) to bottom, columns left to right: the order only matters for
    # tie-breaking in winner-take-all, and a fixed order keeps results reproducible.
    X, Y = np.meshgrid(xs, ys)
    x, y = X.ravel(), Y.ravel()
    r = np.hypot(x, y)
    keep = (r <= max_range * (1 + 1e-12)) & (r > 1e-9 * max_range)
    return _frozen("square", max_range, spacing, x[keep], y[keep])


def _spiral_arc(phi: np.ndarray, a: float) -> np.ndarray:
    return 0.5 * a * (phi * np.sqrt(1.0 + phi * phi) + np.arcsinh(phi))


def spiral_grid(max_range: float, spacing: float) -> Grid:
    """Archimedean spiral ``r = g_s phi / (2 pi)`` sampled every ``g_s`` of arc length."""
    max_range, spacing = _check(max_range, spacing)
    a = spacing / (2 * np.pi)
    phi_max = max_range / a
    s_max = _spiral_arc(np.array(phi_max), a)
    s = spacing * np.arange(1, int(np.floor(s_max / spacing + 1e-9)) + 1)
    # Invert s(phi) by Newton's method, vectorised; s'(phi) = a sqrt(1 + phi^2). Start from
    # the large-phi form s ~ a phi^2 / 2 (and s ~ a phi near 0) -- both over-estimate s at
    # the start value's phi, so the iteration converges from above without overshooting 0.
    phi = np.minimum(np.sqrt(2 * s / a), s / a)
    for _ in range(50):
        step = (_spiral_arc(phi, a) - s) / (a * np.sqrt(1.0 + phi * phi))
        phi = phi - step
        if np.max(np.abs(step)) < 1e-12 * max(1.0, phi_max):
            break
    phi = np.clip(phi, 0.0, phi_max)
    r = a * phi
    return _frozen("spiral", max_range, spacing, r * np.cos(phi), r * np.sin(phi))


@lru_cache(maxsize=32)
def _cached(kind: str, max_range: float, spacing: float) -> Grid:
    return square_grid(max_range, spacing) if kind == "square" else spiral_grid(max_range, spacing)


def make_grid(kind: str, max_range: float, spacing: float) -> Grid:
    """The (cached) grid of ``kind`` (``"square"`` or ``"spiral"``)."""
    if kind not in GRID_KINDS:
        raise ConfigError(f"unknown grid kind {kind!r}; choose from {', '.join(GRID_KINDS)}")
    max_range, spacing = _check(max_range, spacing)
    return _cached(kind, max_range, spacing)
