"""GM-PHD line mapper on known poses (Vo & Ma 2006), docs/METHOD.md §3.

The map is the PHD (intensity) ``v(m) = sum_j w_j N(m; m_j, P_j)`` over lines
``m = (rho, theta)`` in W; ``sum_j w_j`` is the expected number of lines. One frame at a
known pose, observations ``z_i`` moved to W (``z_W = g(z)``, ``R_W = G_z R G_z^T``):

1. :func:`predict` (static map)::  ``w <- p_S w``, ``P <- P + Q``; with ``survival = "fov"``
   only the components in view (``p_D > 0``) lose weight, ``w <- w`` elsewhere.
2. :func:`update`::

       missed:    w (1 - p_D(m_j)),  m_j, P_j
       detected:  w_ij = p_D w_j q_ij / (kappa + sum_l p_D w_l q_il),
                  q_ij = N(e_ij; 0, S_ij),  S_ij = H P_j H^T + R_i,  K = P_j H^T S_ij^-1,
                  m_ij = m_j - K e_ij,  P_ij = (I - K H) P_j (I - K H)^T + K R_i K^T

   with the flip-aware difference ``e_ij = h(m_j) - z_i`` and ``H = diag(s, 1)``
   (:func:`linegraph.estimation.mapping._lines.line_difference`); ``kappa`` the uniform clutter
   intensity ``lambda_c / (rho_max 2 pi)`` over ``[0, rho_max] x (-pi, pi]``.
   ``p_D(m)`` is ``p_detection`` when the (infinite) line crosses the sensor's field of
   view (:func:`detection_probability`) and 0 otherwise -- else every line out of view
   would be killed by the missed-detection term; with ``detection = "occlusion"`` only
   when enough of it is visible past the other mapped lines
   (:func:`linegraph.estimation.mapping.occlusion.occlusion_detection`).
3. **Measurement-driven birth**: each measurement spawns a component at ``(z_W, R_W)``
   with weight ``birth_weight * kappa / (kappa + sum_l p_D w_l q_il)`` -- the share of
   the measurement the existing map does not explain (an adaptive birth: a measurement of
   a mapped line adds almost nothing). Births join the mixture after the update, so they
   are first confirmed (or not) by the next frame.
4. :func:`prune` (weight < 1e-5), :func:`merge` (Mahalanobis < 4), :func:`cap` (100
   largest); :func:`extract` the components of weight > 0.5.

Each step is a separate function on an immutable-by-convention :class:`GaussianMixture`;
:class:`GMPHDMapper` chains them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle
from linegraph.line_model import to_vehicle
from linegraph.estimation.mapping._lines import canonicalise, flip_cov, inv2, line_difference, observation_to_world
from linegraph.estimation.mapping.occlusion import occlusion_detection
from linegraph.stream import LineObservation

#: PHDConfig.detection: the p_D models
DETECTION_MODELS = ("footprint", "occlusion")
#: PHDConfig.survival: where p_S applies
SURVIVAL_MODELS = ("everywhere", "fov")

@dataclass(frozen=True)
class PHDConfig:
    """GM-PHD parameters (docs/METHOD.md §3 defaults). ``clutter_rate`` is the expected number
    of clutter lines per frame, spread uniformly over ``rho in [0, rho_max]``, all angles."""

    p_survival: float = 0.97
    p_detection: float = 0.99
    clutter_rate: float = 1.0
    rho_max: float = 20.0
    birth_weight: float = 0.1
    birth_cov_scale: float = 1.0
    prune_threshold: float = 1e-5
    merge_threshold: float = 4.0
    max_components: int = 100
    extract_threshold: float = 0.5
    #: process noise added to every component per frame, std of (rho m, theta rad)
    process_sigma: tuple[float, float] = (0.0, 0.0)
    #: the sensor's footprint, for p_D
    max_range: float = 10.0
    fov: float = np.deg2rad(90.0)
    #: p_D model: "footprint" (the infinite line crosses the sensor's sector) or "occlusion" (the
    #: mapper's own extracted lines occlude, :mod:`linegraph.estimation.mapping.occlusion`): an infinite line
    #: crosses the sector far more often than its wall does, and a line predicted in view but
    #: not seen loses (1 - p_D) of its weight at once
    detection: str = "footprint"
    #: with detection "occlusion", the visible length in the sector (m) below which p_D is 0
    min_visible_length: float = 0.5
    #: where p_S applies: "everywhere" (Vo & Ma) or "fov", only to components with p_D > 0, so a
    #: static line out of view keeps its weight (as RFS-SLAM treats features outside the field
    #: of view, Mullane et al. 2011): a 90 deg sensor leaves most walls unseen most of the time
    survival: str = "everywhere"

    def __post_init__(self) -> None:
        if self.detection not in DETECTION_MODELS:
            raise ConfigError(f"detection must be one of {DETECTION_MODELS}, not {self.detection!r}")
        if self.survival not in SURVIVAL_MODELS:
            raise ConfigError(f"survival must be one of {SURVIVAL_MODELS}, not {self.survival!r}")
        if not self.min_visible_length >= 0:
            raise ConfigError(f"min_visible_length must be >= 0, got {self.min_visible_length}")
        for name in ("p_survival", "p_detection"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {v}")
        if self.clutter_rate < 0 or self.rho_max <= 0:
            raise ConfigError("clutter_rate must be >= 0 and rho_max > 0")
        if self.max_components < 1 or self.merge_threshold < 0 or self.prune_threshold < 0:
            raise ConfigError("max_components >= 1, merge_threshold >= 0, prune_threshold >= 0 required")

    @property
    def clutter_intensity(self) -> float:
        """``kappa = lambda_c / (rho_max 2 pi)``; a floor of 1e-12 keeps ``kappa = 0`` usable."""
        return max(self.clutter_rate / (self.rho_max * 2.0 * np.pi), 1e-12)


@dataclass
class GaussianMixture:
    """``weights`` (J,), ``means`` (J, 2) lines ``(rho, theta)`` in W, ``covs`` (J, 2, 2)."""

    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    means: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    covs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))

    def __post_init__(self) -> None:
        self.weights = np.asarray(self.weights, dtype=float).reshape(-1)
        self.means = np.asarray(self.means, dtype=float).reshape(-1, 2)
        self.covs = np.asarray(self.covs, dtype=float).reshape(-1, 2, 2)
        J = len(self.weights)
        if self.means.shape[0] != J or self.covs.shape[0] != J:
            raise DataError(f"mixture: {J} weights, {len(self.means)} means, {len(self.covs)} covariances")
        if not (np.all(np.isfinite(self.weights)) and np.all(np.isfinite(self.means)) and np.all(np.isfinite(self.covs))):
            raise DataError("mixture: non-finite values")

    def __len__(self) -> int:
        return len(self.weights)

    @property
    def expected_count(self) -> float:
        """Expected number of lines: the sum of the weights."""
        return float(self.weights.sum())

    def subset(self, idx) -> "GaussianMixture":
        return GaussianMixture(self.weights[idx], self.means[idx], self.covs[idx])

    @staticmethod
    def concat(parts: Sequence["GaussianMixture"]) -> "GaussianMixture":
        parts = [p for p in parts if len(p)]
        if not parts:
            return GaussianMixture()
        return GaussianMixture(np.concatenate([p.weights for p in parts]), np.concatenate([p.means for p in parts]),
                               np.concatenate([p.covs for p in parts]))


@dataclass(frozen=True)
class MappedLine:
    """An extracted map line: ``line`` (rho, theta) in W, ``cov`` 2x2, ``weight``."""

    line: np.ndarray
    cov: np.ndarray
    weight: float


# -- the steps --------------------------------------------------------------------------------

def predict(gm: GaussianMixture, cfg: PHDConfig, p_d: Optional[np.ndarray] = None) -> GaussianMixture:
    """Static map: ``w <- p_S w``, ``P <- P + Q`` with ``Q = diag(process_sigma^2)``.

    With ``cfg.survival == "fov"`` ``p_S`` applies only inside the sensor's footprint, given
    by ``p_d`` (J,) the detection probability of each component::

        w_j <- p_S w_j  if p_D(m_j) > 0,   else w_j
    """
    Q = np.diag(np.square(np.asarray(cfg.process_sigma, dtype=float)))
    if cfg.survival == "fov":
        if p_d is None:
            raise ConfigError("predict: survival 'fov' needs the components' p_D")
        weights = np.where(p_d > 0, cfg.p_survival, 1.0) * gm.weights
    else:
        weights = cfg.p_survival * gm.weights
    return GaussianMixture(weights, gm.means.copy(), gm.covs + Q)


def detection_probability(means: np.ndarray, pose: Sequence[float], cfg: PHDConfig, pan: float = 0.0,
                          samples: int = 33) -> np.ndarray:
    """``p_D`` (J,) for lines in W seen from ``pose``: ``cfg.p_detection`` when the line
    crosses the sensor's sector (radius ``max_range``, ``fov`` about heading ``psi + pan``).

    The line seen from the sensor (:func:`linegraph.line_model.to_vehicle` from
    ``(x, y, psi + pan)``) is ``rho_v = rho - x cos theta - y sin theta``,
    ``theta_v = wrap(theta - psi - pan)``; its chord inside the range disc is sampled and any
    sample within half the field of view counts.
    """
    means = np.atleast_2d(means)
    if len(means) == 0:
        return np.zeros(0)
    x, y, psi = (float(v) for v in pose)
    rho, th = to_vehicle((x, y, psi + pan), means, canonical=False)[0].T
    half = np.sqrt(np.maximum(cfg.max_range ** 2 - rho ** 2, 0.0))
    s = np.linspace(-1.0, 1.0, samples)[None, :] * half[:, None]          # J x K along the line
    px = rho[:, None] * np.cos(th)[:, None] - s * np.sin(th)[:, None]
    py = rho[:, None] * np.sin(th)[:, None] + s * np.cos(th)[:, None]
    inside = np.abs(np.arctan2(py, px)) <= 0.5 * cfg.fov
    seen = (np.abs(rho) < cfg.max_range) & inside.any(axis=1)
    return np.where(seen, cfg.p_detection, 0.0)


def update(gm: GaussianMixture, z_world: np.ndarray, R_world: np.ndarray, p_d: np.ndarray,
           cfg: PHDConfig) -> tuple[GaussianMixture, GaussianMixture]:
    """The GM-PHD update (module docstring, step 2) and the measurement-driven births (step 3).

    Args:
        gm: predicted mixture (J components).
        z_world: (M, 2) measured lines in W; ``R_world`` (M, 2, 2) their covariances.
        p_d: (J,) detection probability of each component.

    Returns ``(posterior, births)``; vectorised over components x measurements.
    """
    z_world = np.asarray(z_world, dtype=float).reshape(-1, 2)
    R_world = np.asarray(R_world, dtype=float).reshape(-1, 2, 2)
    M, J = len(z_world), len(gm)
    kappa = cfg.clutter_intensity
    missed = GaussianMixture((1.0 - p_d) * gm.weights, gm.means.copy(), gm.covs.copy())
    if M == 0:
        return missed, GaussianMixture()
    if J == 0:
        bm, bc = canonicalise(z_world, cfg.birth_cov_scale * R_world)
        return missed, GaussianMixture(np.full(M, cfg.birth_weight), bm, bc)
    E = np.empty((M, J, 2))
    Sg = np.empty((M, J))
    for i in range(M):                     # M is a handful per frame; inner work vectorised over J
        E[i], Sg[i] = line_difference(gm.means, z_world[i])
    HP = flip_cov(np.broadcast_to(gm.covs, (M, J, 2, 2)), Sg)      # H P H^T, H = diag(s, 1)
    S = HP + R_world[:, None]
    Sinv, det = inv2(S)
    d2 = np.einsum("mja,mjab,mjb->mj", E, Sinv, E)
    q = np.exp(-0.5 * d2) / (2.0 * np.pi * np.sqrt(np.maximum(det, 1e-300)))
    num = (p_d * gm.weights)[None, :] * q                         # M x J
    denom = kappa + num.sum(axis=1, keepdims=True)
    w = num / denom
    # K = P H^T S^-1; H^T = H = diag(s, 1): scale P's first column by s
    PHt = np.array(np.broadcast_to(gm.covs, (M, J, 2, 2)))
    PHt[..., :, 0] *= Sg[..., None]
    K = np.einsum("mjab,mjbc->mjac", PHt, Sinv)
    means = gm.means[None] - np.einsum("mjab,mjb->mja", K, E)
    # Joseph form (I - K H) P (I - K H)^T + K R K^T keeps each 2x2 covariance PSD
    H = np.zeros((M, J, 2, 2))
    H[..., 0, 0] = Sg
    H[..., 1, 1] = 1.0
    A = np.eye(2) - np.einsum("mjab,mjbc->mjac", K, H)
    covs = np.einsum("mjab,jbc,mjdc->mjad", A, gm.covs, A) + np.einsum("mjab,mbc,mjdc->mjad", K, R_world, K)
    covs = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    means, covs = canonicalise(means.reshape(-1, 2), covs.reshape(-1, 2, 2))
    detected = GaussianMixture(w.reshape(-1), means, covs)
    unexplained = (kappa / denom[:, 0])
    bw = cfg.birth_weight * unexplained
    keep = bw > cfg.prune_threshold
    bm, bc = canonicalise(z_world[keep], cfg.birth_cov_scale * R_world[keep])
    return GaussianMixture.concat([missed, detected]), GaussianMixture(bw[keep], bm, bc)


def prune(gm: GaussianMixture, threshold: float = 1e-5) -> GaussianMixture:
    """Drop the components of weight below ``threshold`` (no renormalisation: the weight sum
    is the expected number of lines)."""
    return gm.subset(np.flatnonzero(gm.weights >= threshold))


def merge(gm: GaussianMixture, threshold: float = 4.0) -> GaussianMixture:
    """Vo & Ma's merging: repeatedly take the heaviest remaining component ``j`` and merge all
    ``i`` with ``(m_i - m_j)^T P_i^-1 (m_i - m_j) <= threshold``::

        w = sum w_i,   m = sum w_i m_i / w,   P = sum w_i (P_i + (m - m_i)(m - m_i)^T) / w

    Each ``m_i`` is first written in the form facing ``m_j`` (flip-aware, covariance
    flipped along); angle differences are wrapped and the angle mean is the weighted
    circular mean. The result is canonical.
    """
    n = len(gm)
    if n == 0:
        return GaussianMixture()
    Pinv, _ = inv2(gm.covs)
    remaining = np.ones(n, dtype=bool)
    out_w, out_m, out_P = [], [], []
    while remaining.any():
        idx = np.flatnonzero(remaining)
        j = idx[np.argmax(gm.weights[idx])]
        D, s = line_difference(gm.means[idx], gm.means[j])        # m_i (facing m_j) - m_j
        d2 = np.einsum("ka,kab,kb->k", D, flip_cov(Pinv[idx], s), D)
        sel = d2 <= threshold
        sel[np.flatnonzero(idx == j)[0]] = True
        members = idx[sel]
        Dm, sm = D[sel], s[sel]
        w = gm.weights[members]
        wt = w.sum()
        mean_d = np.array([(w * Dm[:, 0]).sum() / wt,
                           np.arctan2((w * np.sin(Dm[:, 1])).sum(), (w * np.cos(Dm[:, 1])).sum())])
        E = Dm - mean_d
        E[:, 1] = wrap_angle(E[:, 1])
        P = (np.einsum("k,kab->ab", w, flip_cov(gm.covs[members], sm)) + np.einsum("k,ka,kb->ab", w, E, E)) / wt
        m = gm.means[j] + mean_d
        out_w.append(wt)
        out_m.append(m)
        out_P.append(0.5 * (P + P.T))
        remaining[members] = False
    means, covs = canonicalise(np.array(out_m), np.array(out_P))
    return GaussianMixture(np.array(out_w), means, covs)


def cap(gm: GaussianMixture, max_components: int = 100) -> GaussianMixture:
    """Keep the ``max_components`` heaviest components (heaviest first)."""
    if max_components < 1:
        raise ConfigError(f"max_components must be >= 1, got {max_components}")
    order = np.argsort(-gm.weights, kind="stable")
    return gm.subset(order[:max_components])


def extract(gm: GaussianMixture, threshold: float = 0.5) -> list[MappedLine]:
    """The map: every component with weight above ``threshold``, heaviest first. (Vo & Ma
    repeat a component ``round(w)`` times; two identical walls do not occur here, so each
    is reported once with its weight.)"""
    order = np.argsort(-gm.weights, kind="stable")
    return [MappedLine(gm.means[i].copy(), gm.covs[i].copy(), float(gm.weights[i]))
            for i in order if gm.weights[i] > threshold]


# -- the mapper -------------------------------------------------------------------------------

class GMPHDMapper:
    """GM-PHD mapping on known poses: :meth:`step` per sonar frame, :meth:`map` to read it.

    ``config.detection`` chooses the ``p_D`` model and ``config.survival`` where ``p_S``
    applies; ``detection_fn(pose, means) -> p_D`` may replace the configured ``p_D`` model.
    """

    def __init__(self, config: PHDConfig = PHDConfig(),
                 detection_fn: Optional[Callable[[np.ndarray, np.ndarray], np.ndarray]] = None):
        self.config = config
        self.mixture = GaussianMixture()
        self.detection_fn = detection_fn
        self.steps = 0

    def step(self, pose: Sequence[float], observations: Sequence[LineObservation], pan: float = 0.0) -> None:
        """One frame at the known ``pose`` (W) with its vehicle-frame ``observations``.

        ``p_D`` is evaluated once, on the prior means: the static-map prediction leaves the
        means unchanged, and ``p_S`` may depend on ``p_D`` (``survival = "fov"``).
        """
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise DataError(f"pose must be a finite (x, y, psi), got {pose!r}")
        cfg = self.config
        p_d = self.detection(pose, self.mixture.means, pan)
        gm = predict(self.mixture, cfg, p_d)
        if observations:
            zr = [observation_to_world(pose, o) for o in observations]
            z_w = np.array([a for a, _ in zr])
            R_w = np.array([b for _, b in zr])
        else:
            z_w, R_w = np.zeros((0, 2)), np.zeros((0, 2, 2))
        post, births = update(gm, z_w, R_w, p_d, cfg)
        gm = GaussianMixture.concat([post, births])
        gm = prune(gm, cfg.prune_threshold)
        gm = merge(gm, cfg.merge_threshold)
        self.mixture = cap(gm, cfg.max_components)
        self.steps += 1

    def detection(self, pose: np.ndarray, means: np.ndarray, pan: float = 0.0) -> np.ndarray:
        """``p_D`` (J,) of lines ``means`` in W from ``pose``: ``detection_fn`` when given, else
        ``config.detection`` -- the sensor's sector (:func:`detection_probability`) or the
        sector occluded by the map extracted so far (:func:`~linegraph.estimation.mapping.occlusion.occlusion_detection`)."""
        cfg = self.config
        if self.detection_fn is not None:
            p_d = self.detection_fn(pose, means)
        elif cfg.detection == "occlusion":
            sensor = (pose[0], pose[1], pose[2] + pan)
            p_d = occlusion_detection(sensor, means, self.lines(), cfg.p_detection, cfg.max_range, cfg.fov,
                                      cfg.min_visible_length)
        else:
            p_d = detection_probability(means, pose, cfg, pan)
        return np.asarray(p_d, dtype=float)

    def map(self) -> list[MappedLine]:
        return extract(self.mixture, self.config.extract_threshold)

    def lines(self) -> np.ndarray:
        """``(K, 2)`` extracted lines."""
        m = self.map()
        return np.array([x.line for x in m]).reshape(-1, 2)

    @property
    def expected_count(self) -> float:
        return self.mixture.expected_count
