"""The salience weights of docs/METHOD.md §5.3 and the inhibition of large rotation (5.5).

For every grid point ``g`` (range ``r_g``, bearing ``b_g``, vehicle frame) and every local
segment ``i`` (normal ``(rho_i, theta_i)``, span ``span_i`` centred on bearing ``c_i``; see
:mod:`linegraph.attention.local_map`), with ``F`` the sonar's field of view and ``r_max``
its range; each kernel is a Gaussian scaled so its peak is 1, and each weight is the mean
over the ``N_L`` local segments::

    incidence  d_a = wrap(b_g - theta_i)                     G_a = mean_i exp(-d_a^2 / (2 (pi/6)^2))
    overlap    d_o = clip((F + span_i)/2 - |wrap(b_g - c_i)|, 0, F)
                                                            G_o = mean_i [d_o > 0] exp(-(d_o - F)^2 / (2 (F/2)^2))
    distance   d_d = |r_g - rho_i / cos(d_a)|  if the ray vehicle->g meets segment i,
                     min_k |g - p_ik|           otherwise (the nearer endpoint)
                                                            G_d = mean_i exp(-d_d^2 / (2 (r_max/6)^2))

    IoLR       S_IoLR = exp(-(pan_g - pan_prev)^2 / (2 (pi/2)^2))   (mechanical difference, no wrap)

Overlap: the kernel alone would give ``exp(-2) = 0.135`` to a segment with no overlap at
all (``d_o = 0``), contradicting "a segment outside the FoV scores nothing" (a requirement of
this package, which wins over the thesis); we keep its kernel wherever the FoV and the segment overlap and
gate it to 0 where they do not.

Distance: the ray from the vehicle along ``b_g`` meets segment ``i`` exactly when ``b_g``
lies inside the segment's span, ``|wrap(b_g - c_i)| <= span_i / 2`` (the same quantity the
overlap uses), and it meets the line at range ``rho_i / cos(d_a)``.

Everything is one pass of numpy broadcasting over a ``(N_L, G)`` array -- segments along
the first axis so the mean over segments is a sum of contiguous rows -- and the
intermediates (``d_a``, ``|wrap(b_g - c_i)|``) are shared between the weights.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from linegraph.attention.grid import Grid
from linegraph.attention.local_map import LocalMap

TWO_PI = 2.0 * np.pi

#: Standard deviation of the incidence kernel (docs/METHOD.md §5.3).
SIGMA_INCIDENCE = np.pi / 6
#: Standard deviation of the IoLR kernel (docs/METHOD.md §5.5).
SIGMA_IOLR = np.pi / 2


@dataclass(frozen=True)
class Weights:
    """The three weights over the grid, each ``(G,)`` in ``[0, 1]``."""

    incidence: np.ndarray
    overlap: np.ndarray
    distance: np.ndarray


#: Kernel precision. float32 halves the memory traffic of the (N_L, G) passes (about 30%
#: faster at 0.1 m spacing); the weights differ from float64 by < 1e-6, far below anything
#: that matters for choosing a look direction. Sums over segments accumulate in float64.
_DTYPE = np.float32


class _Workspace(threading.local):
    """Per-thread scratch arrays for :func:`segment_weights`, reused between calls.

    Why: a fresh ``(N_L, G)`` array (400 kB at 20 segments on a 0.1 m grid) is a new
    ``mmap`` whose pages fault in on first touch; that, not the arithmetic, dominated the
    time (about 2x). Reusing buffers keeps every ufunc in place.
    """

    def __init__(self) -> None:
        self.points = -1
        self.capacity = 0

    def get(self, n_seg: int, n_pts: int):
        # Keep buffers for the largest segment count seen on this grid size and hand out
        # their leading rows (contiguous views): a map whose local segment count changes
        # from call to call must not reallocate every time.
        if n_pts != self.points or n_seg > self.capacity:
            cap = max(n_seg, self.capacity if n_pts == self.points else 0)
            self.f = [np.empty((cap, n_pts), _DTYPE) for _ in range(3)] + [np.empty((2 * cap, n_pts), _DTYPE)]
            self.m = [np.empty((cap, n_pts), dtype=bool) for _ in range(2)]
            self.points, self.capacity = n_pts, cap
        A, B, C, E = (a[: (2 * n_seg if i == 3 else n_seg)] for i, a in enumerate(self.f))
        return (A, B, C, E), tuple(m[:n_seg] for m in self.m)


_WORK = _Workspace()


def _col(v) -> np.ndarray:
    """A per-segment column vector in kernel precision."""
    return np.asarray(v, dtype=_DTYPE)[:, None]


def _abs_wrapped(a: np.ndarray, tmp: np.ndarray) -> np.ndarray:
    """``|wrap(a)|`` in place for ``a`` in ``(-2 pi, 2 pi)``: ``min(|a|, 2 pi - |a|)``.

    Both the grid bearings and the segment angles lie in ``(-pi, pi]``, so their difference
    does; three cheap ufuncs instead of a modulo.
    """
    np.abs(a, out=a)
    np.subtract(TWO_PI, a, out=tmp)
    return np.minimum(a, tmp, out=a)


def segment_weights(grid: Grid, lmap: LocalMap, fov: float, max_range: float) -> Weights:
    """``G_a``, ``G_o``, ``G_d`` over ``grid`` for the local map (zeros when it is empty).

    ``fov`` is the sonar's horizontal field of view ``F`` (rad), ``max_range`` ``r_max`` (m),
    which sets the distance kernel's width ``r_max / 6``.
    """
    n_seg, n_pts = len(lmap), len(grid)
    if n_seg == 0:
        z = np.zeros(n_pts)
        return Weights(z, z.copy(), z.copy())
    inv_n = 1.0 / n_seg
    (A, B, C, E), (M1, M2) = _WORK.get(n_seg, n_pts)
    pg = grid.packed

    # Incidence: A = |d_a|, d_a = wrap(b_g - theta_i).
    np.subtract(pg.b, _col(lmap.theta), out=A)
    _abs_wrapped(A, B)
    np.square(A, out=B)
    B *= -0.5 / SIGMA_INCIDENCE**2
    np.exp(B, out=B)
    g_a = B.sum(axis=0, dtype=float) * inv_n

    # Overlap: C = |wrap(b_g - c_i)|, B = d_o = clip((F + span)/2 - C, 0, F), gated by d_o > 0.
    np.subtract(pg.b, _col(lmap.centre), out=C)
    _abs_wrapped(C, B)
    np.subtract(_col(0.5 * (fov + lmap.span)), C, out=B)
    np.clip(B, 0.0, fov, out=B)
    np.greater(B, 0.0, out=M1)
    B -= fov
    np.square(B, out=B)
    B *= -0.5 / (0.5 * fov) ** 2
    np.exp(B, out=B)
    B *= M1
    g_o = B.sum(axis=0, dtype=float) * inv_n

    # Distance. Hit (M1): the ray meets the segment -- b_g inside its span -- in front of the
    # vehicle; cos(d_a) = n_i . u_g > 0 there unless the segment's line passes through the
    # vehicle (rho = 0), where the ray runs along the line and we use the endpoints.
    # (One matrix product n @ u rather than np.cos(d_a): the same value, far cheaper.)
    np.less_equal(C, _col(0.5 * lmap.span), out=M1)
    normals = np.stack([np.cos(lmap.theta), np.sin(lmap.theta)], axis=1).astype(_DTYPE)
    np.matmul(normals, pg.u, out=A)
    np.greater(A, 1e-6, out=M2)
    M1 &= M2
    np.maximum(A, 1e-6, out=A)
    np.divide(_col(lmap.rho), A, out=A)
    np.subtract(pg.r, A, out=A)
    np.square(A, out=A)  # finite: at most (rho / 1e-6)^2
    # Miss: B = squared distance to the nearer endpoint, |g - p|^2 = r_g^2 + (|p|^2 - 2 g . p),
    # the bracket for both endpoints of every segment from one product [-2p, |p|^2] @ [g; 1].
    ep = np.concatenate([lmap.endpoints[:, 0, :], lmap.endpoints[:, 1, :]])
    coef = np.concatenate([-2.0 * ep, np.einsum("ij,ij->i", ep, ep)[:, None]], axis=1).astype(_DTYPE)
    np.matmul(coef, pg.xy1, out=E)
    np.minimum(E[:n_seg], E[n_seg:], out=B)
    B += pg.r2
    np.maximum(B, 0.0, out=B)  # rounding can dip a hair below 0 on an endpoint
    # B <- where(M1, A, B) as arithmetic: a masked select with a scattered mask costs ~10x
    # an arithmetic ufunc, and both terms are finite so 0 * (A - B) is exactly 0.
    A -= B
    A *= M1
    B += A
    B *= -0.5 / (max_range / 6.0) ** 2
    np.exp(B, out=B)
    g_d = B.sum(axis=0, dtype=float) * inv_n
    return Weights(g_a, g_o, g_d)


def iolr(pan_grid, prev_pan: float, sigma: float = SIGMA_IOLR) -> np.ndarray:
    """``S_IoLR = exp(-(pan_g - pan_prev)^2 / (2 sigma^2))`` with the **mechanical** difference.

    ``pan_g`` are PTU positions (not bearings): the PTU cannot wrap, so ``-pi + eps`` to
    ``pi`` is a near-full turn and scores ``exp(-8) ~ 3e-4``; the difference is therefore
    deliberately *not* wrapped.
    """
    d = np.asarray(pan_grid, dtype=float) - float(prev_pan)
    return np.exp(-0.5 * np.square(d) / sigma**2)
