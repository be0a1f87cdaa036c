"""Information-driven pan choice (**beyond** the thesis; docs/METHOD.md §5, last paragraph).

The salience map scores *where the walls are*; this policy scores *what looking there does
to the pose estimate*. For a candidate pan ``c`` and each landmark ``n`` with line
``m_n = (rho_n, theta_n)`` in W, covariance ``P_n``, and extent (endpoints), the predicted
vehicle-frame line is ``h_n(x) = (rho_n - x cos theta_n - y sin theta_n, theta_n - psi)``
(docs/METHOD.md §2, :func:`linegraph.line_model.to_vehicle`) with Jacobians ``H_n = dh/dx``
(2x3, world pose coordinates) and ``L_n = dh/dm``. Treating the landmark's uncertainty as
extra measurement noise,

    S_n  = R + L_n P_n L_n^T                                    (2x2)
    J(c) = sum_{n visible at c} H_n^T S_n^-1 H_n                (3x3 pose information)
    gain(c) = 0.5 log det(I + P J(c)) = 0.5 (log det P - log det (P^-1 + J(c))^-1)

i.e. the expected reduction of the pose entropy (nats) after one sonar frame at pan ``c``
(``criterion="full"``), or of the position marginal's entropy (``"xy"``, the default: the
experiments score XY error),
with ``P`` the backend's pose marginal (predicted to the next sonar time).

**Joint form.** In SLAM the landmarks are correlated with the pose (and with each other): a
wall mapped from the present, drifted pose says little about where the vehicle is. When the
backend gives the joint covariance ``Sigma`` of ``(pose, m_1..m_N)`` (EKF, UKF), the gain is
the exact linear-Gaussian update of the pose block for the stacked observation of the
visible landmarks, ``A_n = [H_n, 0.., L_n, ..0]`` (rows of the visible ``n`` only)::

    S = A Sigma A^T + blockdiag(R),   G = Sigma[pose, :] A^T,   P' = P - G S^-1 G^T

and ``gain(c)`` compares ``P'`` with ``P`` as above. Without it (factor graphs) the
marginal form treats each landmark as independent of the pose. A landmark counts
as *visible* at ``c`` when at least ``min_length`` of its extent lies within ``max_range``
and within ``fov/2`` of the sonar axis ``psi + c`` (occlusion is ignored: cheap, and the
walls of a tank or a pier rarely hide each other at 4 m).

The PTU is rate limited, so a pan ``n_c`` sonar intervals away is discounted::

    n_c = ceil(|c - pan_prev| / (rate T)),   utility(c) = gain(c) gamma^max(n_c - 1, 0)

(``gamma = 0.5``): a slightly better view far round the mechanical range loses against a good
one reachable now, but a much better one still wins. ``pan_prev`` is the *reached* pan and the
difference is mechanical (no wrap), as for IoLR.

When no landmark is visible at any pan (start of a mission, nothing within range) the
policy falls back to the attentive A2 choice (:class:`~linegraph.attention.policies.Attentive`),
which does the initial full sweep and sweeps again when the local map is empty; and, like
A2, it looks along the motion while the vehicle is on new ground
(:meth:`~linegraph.attention.policies.Attentive.on_new_ground`).

All of it is vectorised over candidates x landmarks x sample points along each landmark.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from linegraph.attention.policies import Attentive, Policy, reached_pan
from linegraph.attention.salience import PAN_LIMITS, PAN_RESOLUTION, quantise_pan
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle
from linegraph.line_model import to_vehicle

#: Name of the policy in experiment tables.
INFO_NAME = "IG"


def pan_candidates(resolution: float = PAN_RESOLUTION, limits=PAN_LIMITS) -> np.ndarray:
    """Every mechanical pan on the PTU's step grid within ``limits`` (rad)."""
    lo = int(np.ceil(limits[0] / resolution - 1e-9))
    hi = int(np.floor(limits[1] / resolution + 1e-9))
    return np.arange(lo, hi + 1) * resolution


def visible_lengths(pose, endpoints: np.ndarray, pans: np.ndarray, fov: float, max_range: float,
                    sample_step: float = 0.05) -> np.ndarray:
    """``(C, N)`` length (m) of each landmark's extent inside the sonar wedge at each pan.

    ``endpoints`` ``(N, 2, 2)`` in W; the wedge is range ``<= max_range`` and bearing within
    ``fov/2`` of ``pan`` in the vehicle frame. Each segment is sampled every ``sample_step``
    (at its sample midpoints, so a count times the step is a length).
    """
    pose = np.asarray(pose, dtype=float)
    E = np.asarray(endpoints, dtype=float).reshape(-1, 2, 2)
    pans = np.asarray(pans, dtype=float).ravel()
    if len(E) == 0:
        return np.zeros((len(pans), 0))
    lengths = np.linalg.norm(E[:, 1] - E[:, 0], axis=1)
    k = max(2, int(np.ceil(lengths.max() / sample_step)))
    # Sample k midpoints per segment; shorter segments get the same count but a smaller step.
    s = (np.arange(k) + 0.5) / k
    pts = E[:, None, 0] + s[None, :, None] * (E[:, None, 1] - E[:, None, 0])  # (N, k, 2)
    d = pts - pose[:2]
    c, si = np.cos(pose[2]), np.sin(pose[2])
    lx = c * d[..., 0] + si * d[..., 1]  # vehicle frame: R(psi)^T (p - t)
    ly = -si * d[..., 0] + c * d[..., 1]
    r = np.hypot(lx, ly)
    b = np.arctan2(ly, lx)
    in_range = r <= max_range  # (N, k)
    off = np.abs(wrap_angle(b[None] - pans[:, None, None]))  # (C, N, k)
    vis = (off <= 0.5 * fov) & in_range[None]
    return vis.sum(axis=2) * (lengths / k)[None, :]


def segment_distance(pose, endpoints: np.ndarray) -> np.ndarray:
    """``(N,)`` distance from the pose's position to each ``(2, 2)`` segment in ``endpoints``."""
    E = np.asarray(endpoints, dtype=float).reshape(-1, 2, 2)
    p = np.asarray(pose, dtype=float)[:2]
    a, d = E[:, 0], E[:, 1] - E[:, 0]
    s = np.clip(np.einsum("ni,ni->n", p - a, d) / np.maximum(np.einsum("ni,ni->n", d, d), 1e-12), 0.0, 1.0)
    return np.linalg.norm(a + s[:, None] * d - p, axis=1)


def landmark_information(pose, lines: np.ndarray, covs: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` pose information ``H^T (R + L P_m L^T)^-1 H`` of one observation of each line.

    ``H = [[-cos theta, -sin theta, 0], [0, 0, -1]]`` and ``L = [[1, x sin theta - y cos
    theta], [0, 1]]``, the Jacobians of :func:`~linegraph.line_model.to_vehicle` (the
    canonical flip negates a row of both and cancels in the product, so it is left out).
    """
    lines = np.asarray(lines, dtype=float).reshape(-1, 2)
    covs = np.asarray(covs, dtype=float).reshape(-1, 2, 2)
    _, H, L = to_vehicle(pose, lines, canonical=False)
    S = np.asarray(R, dtype=float)[None] + L @ covs @ np.swapaxes(L, 1, 2)
    return np.swapaxes(H, 1, 2) @ np.linalg.solve(S, H)


def joint_posterior(pose, joint_cov: np.ndarray, lines: np.ndarray, R: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """``(C, 3, 3)`` pose covariance after one frame seeing ``visible[c]`` (see the module's
    joint form). ``joint_cov`` is ``(3 + 2N)``-square over ``(pose, lines in order)`` (W)."""
    lines = np.asarray(lines, dtype=float).reshape(-1, 2)
    n = len(lines)
    Sig = np.asarray(joint_cov, dtype=float)
    if Sig.shape != (3 + 2 * n, 3 + 2 * n) or not np.all(np.isfinite(Sig)):
        raise DataError(f"joint_cov must be a finite {(3 + 2 * n,) * 2} matrix for {n} landmarks, got {Sig.shape}")
    _, H, L = to_vehicle(pose, lines, canonical=False)
    A = np.zeros((n, 2, 3 + 2 * n))
    A[:, :, :3] = H
    k = np.arange(n)
    A[k, :, 3 + 2 * k], A[k, :, 4 + 2 * k] = L[:, :, 0], L[:, :, 1]
    A = A.reshape(2 * n, -1)
    S = A @ Sig @ A.T + np.kron(np.eye(n), np.asarray(R, dtype=float))  # (2N, 2N)
    G = Sig[:3] @ A.T  # (3, 2N)
    # Rows of landmarks not seen at pan c are switched off: their block of S becomes I and
    # their columns of G zero, so they contribute nothing to P'.
    m = np.repeat(np.asarray(visible, dtype=float), 2, axis=1)  # (C, 2N)
    S_c = m[:, :, None] * S[None] * m[:, None, :] + np.eye(2 * n)[None] * (1.0 - m)[:, :, None]
    G_c = G[None] * m[:, None, :]
    return Sig[None, :3, :3] - G_c @ np.linalg.solve(S_c, np.swapaxes(G_c, 1, 2))


def _entropy_gain(P: np.ndarray, post: np.ndarray, k: int = 2) -> np.ndarray:
    """``0.5 (log det P_k - log det P'_k)`` per candidate over the leading ``k`` coordinates
    (2: position, 3: whole pose); 0 where a determinant is not > 0."""
    s0, l0 = np.linalg.slogdet(P[:k, :k])
    s1, l1 = np.linalg.slogdet(0.5 * (post[:, :k, :k] + np.swapaxes(post[:, :k, :k], 1, 2)))
    return 0.5 * np.where((s1 > 0) & (s0 > 0), l0 - l1, 0.0)


def information_gain(pose_cov: np.ndarray, info: np.ndarray, visible: np.ndarray, criterion: str = "xy") -> np.ndarray:
    """``(C,)`` expected entropy reductions with ``J(c) = sum_n visible[c, n] info[n]``.

    ``criterion="full"``: ``0.5 log det(I + P J)`` over the whole pose; ``"xy"`` (default):
    ``0.5 (log det P_xy - log det P'_xy)`` over the position marginal of the posterior
    ``P' = (P^-1 + J)^-1 = (I + P J)^-1 P`` -- the XY error is what the experiments score, and
    heading information only counts through its correlation with position.
    """
    P = np.asarray(pose_cov, dtype=float)
    J = np.einsum("cn,nij->cij", visible.astype(float), info)
    M = np.eye(3)[None] + P[None] @ J
    if criterion == "full":
        sign, logdet = np.linalg.slogdet(M)
        # I + P J has the spectrum of I + P^1/2 J P^1/2 >= 1; a non-positive sign is round-off only.
        return 0.5 * np.where(sign > 0, logdet, 0.0)
    if criterion != "xy":
        raise ConfigError(f"criterion must be 'xy' or 'full', got {criterion!r}")
    post = np.linalg.solve(M, np.broadcast_to(P, M.shape))
    return _entropy_gain(P, post)


class InformationPolicy(Policy):
    """``IG``: the pan with the largest discounted expected pose-entropy reduction.

    Needs the backend's marginals, so the closed loop calls :meth:`next_pan_from_estimate`
    (``needs_estimate = True``) with the pose covariance predicted to the next sonar time.
    :meth:`next_pan` (the common interface) works from segments only and falls back to A2.
    """

    name = INFO_NAME
    needs_estimate = True

    def __init__(self, fov: float = np.deg2rad(90.0), max_range: float = 4.0, R: Optional[np.ndarray] = None,
                 min_length: float = 0.3, period: float = 1.0, pan_rate: float = np.deg2rad(30.0),
                 gamma: float = 0.5, min_gain: float = 1e-3, criterion: str = "xy", sample_step: float = 0.1,
                 resolution: float = PAN_RESOLUTION, **attentive):
        super().__init__(resolution)
        if not (0 < gamma <= 1):
            raise ConfigError(f"gamma must lie in (0, 1], got {gamma}")
        if period <= 0 or pan_rate <= 0:
            raise ConfigError("period and pan_rate must be > 0")
        self.fov, self.max_range, self.min_length = float(fov), float(max_range), float(min_length)
        self.R = np.diag([0.02 ** 2, np.deg2rad(1.0) ** 2]) if R is None else np.asarray(R, dtype=float)
        self.period, self.pan_rate, self.gamma, self.min_gain = float(period), float(pan_rate), float(gamma), float(min_gain)
        if criterion not in ("xy", "full"):
            raise ConfigError(f"criterion must be 'xy' or 'full', got {criterion!r}")
        self.criterion = criterion
        self.sample_step = float(sample_step)
        self.pans = pan_candidates(resolution)
        self.fallback = Attentive("A2", resolution=resolution, fov=fov, max_range=max_range, **attentive)
        self.last_gains: Optional[np.ndarray] = None

    def reset(self) -> None:
        self.fallback.reset()
        self.last_gains = None

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        return self.fallback.next_pan(t, pose, velocity_dir, segments, ptu_state)

    def utilities(self, pose, pose_cov, lines, covs, endpoints, prev_pan: float,
                  joint_cov: Optional[np.ndarray] = None) -> np.ndarray:
        """``(C,)`` discounted gains over :attr:`pans` (see the module docstring); the joint
        form when ``joint_cov`` (pose and ``lines``, in order) is given."""
        # Only landmarks with some part within range can be seen at any pan (a cheap pre-filter:
        # the distance from the pose to each segment).
        near = segment_distance(pose, endpoints) <= self.max_range
        vis = np.zeros((len(self.pans), len(lines)), dtype=bool)
        if near.any():
            vis[:, near] = visible_lengths(pose, endpoints[near], self.pans, self.fov, self.max_range,
                                           self.sample_step) >= self.min_length
        if joint_cov is not None:
            post = joint_posterior(pose, joint_cov, lines, self.R, vis)
            gain = _entropy_gain(np.asarray(joint_cov)[:3, :3], post, 2 if self.criterion == "xy" else 3)
        else:
            gain = information_gain(pose_cov, landmark_information(pose, lines, covs, self.R), vis, self.criterion)
        steps = np.ceil(np.abs(self.pans - prev_pan) / (self.pan_rate * self.period) - 1e-9)
        return gain * self.gamma ** np.maximum(steps - 1.0, 0.0)

    def next_pan_from_estimate(self, t: float, pose, velocity_dir, pose_cov, landmarks: Sequence, ptu_state,
                               joint_cov: Optional[np.ndarray] = None) -> float:
        """Pan command from the pose, its covariance ``pose_cov`` (3x3, W) and the landmarks
        (objects with ``line``, ``cov``, ``segment().endpoints()``, as in :class:`~linegraph.stream.Landmark`);
        ``joint_cov`` (pose and ``landmarks`` in order, :attr:`Estimate.joint_cov`) selects the joint form."""
        prev = reached_pan(ptu_state)
        P = np.asarray(pose_cov, dtype=float)
        if P.shape != (3, 3) or not np.all(np.isfinite(P)):
            raise DataError(f"pose_cov must be a finite 3x3 matrix, got shape {P.shape}")
        segs = np.stack([lm.segment().endpoints() for lm in landmarks]) if landmarks else np.zeros((0, 2, 2))
        # The fallback keeps its own state (initial sweep); ask it first so the sweep completes.
        # On new ground it looks along the motion, and so does IG: the gain, like the salience,
        # knows only mapped walls, and walls mapped from the present pose give the marginal
        # form's gain without correcting anything.
        fb = self.fallback.next_pan(t, pose, velocity_dir, segs, ptu_state)
        if self.fallback.sweeping or self.fallback.guarded or not landmarks:
            return fb
        lines = np.array([lm.line for lm in landmarks])
        covs = np.array([lm.cov for lm in landmarks])
        u = self.utilities(pose, P, lines, covs, segs, prev, joint_cov)
        self.last_gains = u
        if float(u.max()) < self.min_gain:
            return fb
        # Ties (flat utility): the candidate mechanically nearest the reached pan.
        best = np.flatnonzero(u >= u.max() - 1e-12)
        return float(quantise_pan(self.pans[best[np.argmin(np.abs(self.pans[best] - prev))]], self.resolution))
