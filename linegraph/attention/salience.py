"""Salience map and the attentive choice of a pan angle (docs/METHOD.md §5, steps 4-7).

Over the grid of look points (:mod:`~linegraph.attention.grid`) and the local map
(:mod:`~linegraph.attention.local_map`), with the weights of :mod:`~linegraph.attention.weights`::

    S_comb = alpha_o G_o + alpha_a G_a + alpha_d G_d        alpha_* in [0, 1], summing to 1
    S_map  = k S_comb + (1 - k) S_IoLR(pan_g - pan_prev)    (A2; A1 is k = 1: no IoLR)
    winner = argmax_g S_map                                 (winner-take-all; ties: first point)

The winner's bearing becomes a pan command: optionally smoothed (circular mean of the last
``n`` winners), mapped to the PTU's mechanical range ``[-pi, pi]`` (a bearing of exactly
``+-pi`` is reachable at either limit; the one nearer ``prev_pan`` is taken) and quantised
to its resolution (2 deg). The PTU's rate limit is the PTU model's job
(:mod:`~linegraph.attention.ptu`): this module says *where* to look, not how fast to get there.

Frames: ``pose`` and ``segments`` are in the map frame W; grid, bearings and pans are in the
vehicle frame (x forward, y left, counter-clockwise positive). Smoothing history is kept
as **map-frame** look directions (``psi + bearing``): a turning vehicle would otherwise drag
remembered vehicle-frame bearings round with it.

**Nothing known** (no segment within ``r_max``): the answer is the next leg of a full sweep,
the far mechanical limit in the sweep direction (``+pi`` for ``sweep_dir = +1``), or the
opposite limit once ``prev_pan`` has reached it. Fed back with the reached pan and a
rate-limited PTU this sweeps the whole circle; the policies keep ``sweep_dir`` between calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from linegraph.attention.grid import GRID_KINDS, Grid, make_grid
from linegraph.attention.local_map import LocalMap, check_pose, local_map
from linegraph.attention.weights import SIGMA_IOLR, Weights, iolr, segment_weights
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle

#: Default weights of S_comb (docs/METHOD.md §5.4: good, picks corners).
ALPHA_A, ALPHA_O, ALPHA_D = 0.24, 0.51, 0.25
#: Default mix of S_comb and IoLR for A2 (the thesis's vehicle trial).
K_IOLR = 0.9
#: PTU resolution (rad) and mechanical pan limits.
PAN_RESOLUTION = np.deg2rad(2.0)
PAN_LIMITS = (-np.pi, np.pi)
#: Defaults of the sonar and grid (MB2250 field of view; the thesis's attention r_max).
DEFAULT_FOV = np.deg2rad(90.0)
DEFAULT_MAX_RANGE = 4.0
DEFAULT_GRID_SPACING = 0.5

ATTENTIVE_POLICIES = ("A1", "A2")


@dataclass(frozen=True)
class SalienceMaps:
    """Everything behind one choice, for plotting and tests; arrays are over ``grid`` (G,).

    ``pan_grid`` are the mechanical pans of the grid points, ``winner`` the index of the
    winning point (``None`` when the local map is empty), ``k`` the S_comb/IoLR mix used.
    """

    grid: Grid
    local: LocalMap
    weights: Weights
    s_comb: np.ndarray
    s_iolr: np.ndarray
    s_map: np.ndarray
    pan_grid: np.ndarray
    prev_pan: float
    k: float
    winner: Optional[int]

    @property
    def incidence(self) -> np.ndarray:
        return self.weights.incidence

    @property
    def overlap(self) -> np.ndarray:
        return self.weights.overlap

    @property
    def distance(self) -> np.ndarray:
        return self.weights.distance

    @property
    def winner_bearing(self) -> Optional[float]:
        return None if self.winner is None else float(self.grid.b[self.winner])


def check_alphas(alpha_a: float, alpha_o: float, alpha_d: float) -> tuple[float, float, float]:
    """Validate the S_comb weights: each in ``[0, 1]`` and summing to 1 (to 1e-6)."""
    a = np.array([alpha_a, alpha_o, alpha_d], dtype=float)
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1) or abs(a.sum() - 1.0) > 1e-6:
        raise ConfigError(f"alpha_a, alpha_o, alpha_d must lie in [0, 1] and sum to 1, got {a.tolist()}")
    return float(a[0]), float(a[1]), float(a[2])


def _check_pan(name: str, v: float, limits=PAN_LIMITS) -> float:
    v = float(v)
    if not np.isfinite(v):
        raise DataError(f"{name} must be finite, got {v}")
    if v < limits[0] - 1e-9 or v > limits[1] + 1e-9:
        raise DataError(f"{name} = {v:.6f} rad is outside the PTU's mechanical range [{limits[0]:.6f}, {limits[1]:.6f}]")
    return float(np.clip(v, *limits))


def quantise_pan(pan, resolution: float = PAN_RESOLUTION, limits=PAN_LIMITS):
    """Nearest PTU step ``resolution * round(pan / resolution)``, clipped to the limits.

    Clipping happens after rounding *to steps inside the limits*, so with 2 deg and
    ``[-pi, pi]`` (exactly 90 steps each side) both limits are themselves steps.
    """
    lo = np.ceil(limits[0] / resolution - 1e-9)
    hi = np.floor(limits[1] / resolution + 1e-9)
    q = np.clip(np.round(np.asarray(pan, dtype=float) / resolution), lo, hi) * resolution
    return float(q) if np.ndim(q) == 0 else q


def bearing_to_pan(bearing, prev_pan: float, limits=PAN_LIMITS):
    """Mechanical pan(s) looking along vehicle-frame ``bearing``: of ``bearing + 2 pi m``
    (m = 0, -1, 1) within the limits, the one nearest ``prev_pan`` (ties keep the bearing
    itself); vectorised.

    With limits ``[-pi, pi]`` this is the bearing itself except at ``+-pi``, where both
    limits look the same way and the nearer one wins. A bearing no candidate reaches
    (limits narrower than a full turn) goes to the limit nearer in angle.
    """
    b = np.asarray(bearing, dtype=float)
    prev = float(prev_pan)
    if abs(limits[0] + np.pi) < 1e-12 and abs(limits[1] - np.pi) < 1e-12:
        # Fast path for the full-turn PTU (the salience grid calls this on every point):
        # only a bearing at +-pi has a second solution.
        back = np.abs(b) >= np.pi - 1e-9
        best = np.where(back, np.pi if prev >= 0 else -np.pi, np.clip(b, -np.pi, np.pi))
        return float(best) if best.ndim == 0 else best
    cand = b[..., None] + np.array([0.0, -2 * np.pi, 2 * np.pi])
    ok = (cand >= limits[0] - 1e-9) & (cand <= limits[1] + 1e-9)
    cost = np.where(ok, np.abs(cand - prev), np.inf)
    best = np.take_along_axis(cand, np.argmin(cost, axis=-1)[..., None], axis=-1)[..., 0]
    none = ~ok.any(axis=-1)
    if np.any(none):
        lim = np.asarray(limits, dtype=float)
        near = np.argmin(np.abs(wrap_angle(b[..., None] - lim)), axis=-1)
        best = np.where(none, lim[near], best)
    best = np.clip(best, *limits)
    return float(best) if best.ndim == 0 else best


def circular_mean(angles: Sequence[float]) -> float:
    """``atan2(mean sin, mean cos)``; the last angle when they cancel (no defined mean)."""
    a = np.asarray(angles, dtype=float)
    s, c = np.sin(a).mean(), np.cos(a).mean()
    if np.hypot(s, c) < 1e-9:
        return float(wrap_angle(a[-1]))
    return float(np.arctan2(s, c))


def sweep_target(prev_pan: float, sweep_dir: int = 1, resolution: float = PAN_RESOLUTION, limits=PAN_LIMITS) -> tuple[float, int]:
    """Next leg of a full sweep: ``(target, direction)``.

    The target is the mechanical limit in ``sweep_dir``; when ``prev_pan`` is already within
    half a step of it, the direction flips and the target is the other limit.
    """
    d = 1 if sweep_dir >= 0 else -1
    lo, hi = quantise_pan(limits[0], resolution, limits), quantise_pan(limits[1], resolution, limits)
    far = hi if d > 0 else lo
    if abs(prev_pan - far) <= 0.5 * resolution:
        d = -d
        far = hi if d > 0 else lo
    return far, d


def _policy_k(policy: str, k: float) -> float:
    if policy not in ATTENTIVE_POLICIES:
        raise ConfigError(f"choose_pan implements the attentive policies {ATTENTIVE_POLICIES}, not {policy!r}; "
                          "use linegraph.attention.make_policy for P1, P2, P3")
    if not (np.isfinite(k) and 0.0 <= k <= 1.0):
        raise ConfigError(f"k (the S_comb / IoLR mix) must lie in [0, 1], got {k}")
    return 1.0 if policy == "A1" else float(k)


def salience_maps(pose, segments, prev_pan: float = 0.0, policy: str = "A2", *, fov: float = DEFAULT_FOV,
                  max_range: float = DEFAULT_MAX_RANGE, grid_spacing: float = DEFAULT_GRID_SPACING,
                  grid: str = "square", alpha_a: float = ALPHA_A, alpha_o: float = ALPHA_O, alpha_d: float = ALPHA_D,
                  k: float = K_IOLR, sigma_iolr: float = SIGMA_IOLR) -> SalienceMaps:
    """The three weights, ``S_comb``, ``S_IoLR`` and ``S_map`` over the grid around ``pose``.

    ``policy`` ``"A1"`` uses ``S_map = S_comb``; ``"A2"`` mixes in IoLR with weight
    ``1 - k``. ``S_IoLR`` is returned for both (it is what A2 would add). Raises
    :class:`~linegraph.errors.DataError` (a ``ValueError``) on non-finite input and
    :class:`~linegraph.errors.ConfigError` on bad parameters.
    """
    if grid not in GRID_KINDS:
        raise ConfigError(f"unknown grid kind {grid!r}; choose from {', '.join(GRID_KINDS)}")
    fov = float(fov)
    if not (np.isfinite(fov) and 0 < fov <= 2 * np.pi):
        raise ConfigError(f"fov must lie in (0, 2 pi] rad, got {fov}")
    k_used = _policy_k(policy, k)
    a_a, a_o, a_d = check_alphas(alpha_a, alpha_o, alpha_d)
    prev = _check_pan("prev_pan", prev_pan)
    pose = check_pose(pose)
    g = make_grid(grid, max_range, grid_spacing)
    lmap = local_map(pose, segments, g.max_range)
    w = segment_weights(g, lmap, fov, g.max_range)
    s_comb = a_o * w.overlap + a_a * w.incidence + a_d * w.distance
    pan_grid = bearing_to_pan(g.b, prev)
    s_iolr = iolr(pan_grid, prev, sigma_iolr)
    s_map = s_comb if k_used == 1.0 else k_used * s_comb + (1.0 - k_used) * s_iolr
    winner = int(np.argmax(s_map)) if len(lmap) else None
    return SalienceMaps(g, lmap, w, s_comb, s_iolr, s_map, pan_grid, prev, k_used, winner)


def attend(pose, segments, prev_pan: float = 0.0, policy: str = "A2", *, history: Sequence[float] = (),
           smooth: int = 1, sweep_dir: int = 1, resolution: float = PAN_RESOLUTION, **params) -> tuple[float, Optional[float], int]:
    """One attentive decision: ``(pan, winner_world_direction, sweep_dir)``.

    ``history`` are earlier winners as map-frame directions (newest last); with
    ``smooth = n > 1`` the look direction is the circular mean of the last ``n - 1`` of them
    and the current winner. ``winner_world_direction`` is ``None`` when the local map is
    empty; then the pan is :func:`sweep_target` and ``sweep_dir`` may flip.
    """
    if int(smooth) < 1:
        raise ConfigError(f"smooth (number of winners averaged) must be >= 1, got {smooth}")
    m = salience_maps(pose, segments, prev_pan, policy, **params)
    if m.winner is None:
        pan, d = sweep_target(m.prev_pan, sweep_dir, resolution)
        return pan, None, d
    psi = float(np.asarray(pose, dtype=float)[2])
    world = float(wrap_angle(psi + m.winner_bearing))
    n = int(smooth)
    if n > 1 and len(history):
        past = [float(h) for h in list(history)[-(n - 1):]]
        if not np.all(np.isfinite(past)):
            raise DataError(f"history has a non-finite direction: {past}")
        look = circular_mean(past + [world])
    else:
        look = world
    pan = quantise_pan(bearing_to_pan(wrap_angle(look - psi), m.prev_pan), resolution)
    return pan, world, sweep_dir


def choose_pan(pose, segments, prev_pan: float = 0.0, policy: str = "A2", fov: float = DEFAULT_FOV,
               max_range: float = DEFAULT_MAX_RANGE, grid_spacing: float = DEFAULT_GRID_SPACING, **params) -> float:
    """Pan angle (vehicle frame, rad, on the PTU's 2-degree grid in ``[-pi, pi]``) to look at next.

    ``pose = (x, y, psi)`` and ``segments`` (``(N, 2, 2)`` endpoints) are in the map frame;
    ``prev_pan`` is the PTU's current (reached) pan, which IoLR penalises moving away from
    mechanically. ``policy``: ``"A2"`` (with IoLR, ``k = 0.9``) or ``"A1"`` (without).
    Further ``params``: ``grid`` (``"square"``/``"spiral"``), ``alpha_a``, ``alpha_o``,
    ``alpha_d``, ``k``, ``sigma_iolr``, ``history`` and ``smooth`` (temporal smoothing, see
    :func:`attend`), ``sweep_dir``, ``resolution``.

    Empty local map (nothing within ``max_range``): the next leg of a full sweep, the pan
    limit in ``sweep_dir`` (default ``+pi``), or ``-pi`` once ``prev_pan`` is at ``+pi``
    (see :func:`sweep_target`). Non-finite input raises ``ValueError``.
    """
    pan, _, _ = attend(pose, segments, prev_pan, policy, fov=fov, max_range=max_range,
                       grid_spacing=grid_spacing, **params)
    return pan
