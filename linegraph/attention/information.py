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
backend gives the joint covariance ``Sigma`` of ``(pose, m_1..m_N)``
(``Backend.pose_landmark_covariance``; EKF, UKF: the filter state's; iSAM2: its joint marginal;
batch: its last solve's, at the keyframes it solves), the gain is the
exact linear-Gaussian update of the pose block for the stacked observation of the visible
landmarks, ``A_n = [H_n, 0.., L_n, ..0]`` (rows of the visible ``n`` only)::

    S = A Sigma A^T + blockdiag(R),   G = Sigma[pose, :] A^T,   P' = P - G S^-1 G^T

and ``gain(c)`` compares ``P'`` with ``P`` as above (over the landmarks within range only:
the others are seen at no pan). Without it the marginal form treats each landmark as
independent of the pose. A landmark counts as *visible* at ``c`` when at least
``min_length`` of its extent lies within ``max_range`` and within ``fov/2`` of the sonar axis
``psi + c`` (occlusion is ignored: cheap, and the walls of a tank or a pier rarely hide each
other at 4 m).

**Ambiguous walls** (:func:`ambiguous`) count as not visible: a landmark whose predicted
observation lies within the association gate ``ALIAS_GATE`` of a parallel, overlapping
neighbour's (the opposite faces of a pillar once the pose has drifted by their width) may
be associated with either, and a wrong association moves the pose by the spacing.

The PTU is rate limited, so a pan ``n_c`` sonar intervals away is discounted::

    n_c = ceil(|c - pan_prev| / (rate T)),   d_c = gamma^max(n_c - 1, 0)

(``gamma = 0.5``): a slightly better view far round the mechanical range loses against a good
one reachable now, but a much better one still wins. ``pan_prev`` is the *reached* pan and the
difference is mechanical (no wrap), as for IoLR.

**Unseen space** (``explore``, default on; docs/ATTENTION.md, "Attention that never hurts"). The gain, like the
salience, knows only mapped walls; on a first pass it looks at what was just mapped (pier C:
the quay behind) and never at the unmapped side, which is what the vehicle needs on its way
back. So the utility adds the value of looking where no frame has looked yet::

    utility(c) = d_c gain(c) + d_c g_best u(c),     g_best = max_c d_c gain(c)

with ``u(c)`` the unseen share of the wedge at ``c``, each point weighted by how long it
stays within range as the vehicle goes on (:meth:`~linegraph.attention.coverage.Coverage.unseen_in_reach`):
optimism about the unknown -- an unseen view is valued as if it held a wall as useful as the
best one in view now -- and what is mapped ahead is seen again on the following frames and
passed, what is mapped behind is not. Once every direction has been looked at (a tank after
the initial sweep) ``u`` is 0 and the policy is the gain alone.

When no landmark is visible at any pan (start of a mission, nothing within range) the
policy falls back to the attentive A2 choice (:class:`~linegraph.attention.policies.Attentive`),
which does the initial full sweep and sweeps again when the local map is empty.

All of it is vectorised over candidates x landmarks x sample points along each landmark.
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import numpy as np

from linegraph.attention.coverage import Coverage
from linegraph.attention.local_map import visible_lengths
from linegraph.attention.policies import Attentive, Policy, course_angle, reached_pan
from linegraph.attention.salience import DEFAULT_GRID_SPACING, PAN_LIMITS, PAN_RESOLUTION, quantise_pan
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle
from linegraph.line_model import to_vehicle

#: Name of the policy in experiment tables.
INFO_NAME = "IG"
#: Gate of the ambiguity test: the backends' association gate ``chi2_2(0.99) = -2 ln(0.01)``
#: (:class:`linegraph.estimation.backends.AssociationConfig` with its default ``alpha``), so that a wall
#: counts as ambiguous exactly when the association could pick its neighbour instead.
ALIAS_GATE = float(-2.0 * np.log(0.01))


def pan_candidates(resolution: float = PAN_RESOLUTION, limits=PAN_LIMITS) -> np.ndarray:
    """Every mechanical pan on the PTU's step grid within ``limits`` (rad)."""
    lo = int(np.ceil(limits[0] / resolution - 1e-9))
    hi = int(np.floor(limits[1] / resolution + 1e-9))
    return np.arange(lo, hi + 1) * resolution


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


def ambiguous(pose, pose_cov: np.ndarray, lines: np.ndarray, covs: np.ndarray, endpoints: np.ndarray,
              R: np.ndarray, gate: float, max_gap: float) -> np.ndarray:
    """``(N,)`` whether an observation of landmark ``n`` could as well associate with another
    landmark ``m``: the predicted vehicle-frame lines differ by ``d = h_m - h_n`` with
    ``d^T S_n^-1 d <= gate`` (``S_n = H P H^T + L P_n L^T + R``, the association's innovation
    covariance) and the two extents lie within ``max_gap`` along the line (the association's
    overlap test) -- opposite faces of a pillar once the pose has drifted by their width."""
    lines = np.asarray(lines, dtype=float).reshape(-1, 2)
    n = len(lines)
    if n < 2:
        return np.zeros(n, dtype=bool)
    z, H, L = to_vehicle(pose, lines, canonical=True)
    S = H @ np.asarray(pose_cov, dtype=float) @ np.swapaxes(H, 1, 2) + L @ covs @ np.swapaxes(L, 1, 2) + R
    d = z[None, :, :] - z[:, None, :]  # (n, m, 2): h_m - h_n
    d[..., 1] = wrap_angle(d[..., 1])
    D2 = np.einsum("nmi,nij,nmj->nm", d, np.linalg.inv(S), d)
    E = np.asarray(endpoints, dtype=float).reshape(-1, 2, 2)
    u = np.stack([-np.sin(lines[:, 1]), np.cos(lines[:, 1])], axis=1)  # direction along each line
    t = np.einsum("mki,ni->nmk", E, u)  # (n, m, 2): m's endpoints along n's direction
    lo, hi = t.min(axis=2), t.max(axis=2)
    own_lo, own_hi = np.diagonal(lo)[:, None], np.diagonal(hi)[:, None]
    gap = np.maximum(0.0, np.maximum(lo, own_lo) - np.minimum(hi, own_hi))
    close = (D2 <= gate) & (gap <= max_gap)
    np.fill_diagonal(close, False)
    return close.any(axis=1)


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
                 resolution: float = PAN_RESOLUTION, explore: bool = True, alias_gate: Optional[float] = ALIAS_GATE,
                 alias_gap: float = 1.0, **attentive):
        super().__init__(resolution)
        if not (0 < gamma <= 1):
            raise ConfigError(f"gamma must lie in (0, 1], got {gamma}")
        if period <= 0 or pan_rate <= 0:
            raise ConfigError("period and pan_rate must be > 0")
        if alias_gate is not None and not alias_gate > 0:
            raise ConfigError(f"alias_gate must be > 0 (or None: off), got {alias_gate}")
        self.fov, self.max_range, self.min_length = float(fov), float(max_range), float(min_length)
        self.R = np.diag([0.02 ** 2, np.deg2rad(1.0) ** 2]) if R is None else np.asarray(R, dtype=float)
        self.period, self.pan_rate, self.gamma, self.min_gain = float(period), float(pan_rate), float(gamma), float(min_gain)
        if criterion not in ("xy", "full"):
            raise ConfigError(f"criterion must be 'xy' or 'full', got {criterion!r}")
        self.criterion = criterion
        self.sample_step = float(sample_step)
        self.pans = pan_candidates(resolution)
        self.fallback = Attentive("A2", resolution=resolution, fov=fov, max_range=max_range, **attentive)
        self.explore = bool(explore)
        self.alias_gate, self.alias_gap = alias_gate, float(alias_gap)
        # cells of the salience grid's spacing: the scale at which the attention already resolves space
        self.coverage = Coverage(fov, max_range, float(attentive.get("grid_spacing", DEFAULT_GRID_SPACING)))
        self.last_gains: Optional[np.ndarray] = None

    def reset(self) -> None:
        self.fallback.reset()
        self.coverage.reset()
        self.last_gains = None

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        return self.fallback.next_pan(t, pose, velocity_dir, segments, ptu_state)

    def utilities(self, pose, pose_cov, lines, covs, endpoints, prev_pan: float,
                  joint_of: Optional[Callable[[np.ndarray], Optional[np.ndarray]]] = None) -> np.ndarray:
        """``(C,)`` discounted gains over ``self.pans`` (see the module docstring). ``joint_of(idx)``:
        the joint covariance of the pose and the landmarks ``idx`` (positions in ``lines``, in
        order), or ``None``; with it the joint form, over the landmarks within range only (the
        others are seen at no pan, so they change nothing)."""
        # Only landmarks with some part within range can be seen at any pan (a cheap pre-filter:
        # the distance from the pose to each segment).
        near = np.flatnonzero(segment_distance(pose, endpoints) <= self.max_range)
        vis = np.zeros((len(self.pans), len(near)), dtype=bool)
        if len(near):
            vis[:] = visible_lengths(pose, endpoints[near], self.pans, self.fov, self.max_range,
                                     self.sample_step) >= self.min_length
        if self.alias_gate is not None and len(near):
            # a view of a wall the association may confuse with a neighbour risks a wrong
            # constraint; it is not counted as information
            vis[:, ambiguous(pose, pose_cov, lines[near], covs[near], endpoints[near], self.R,
                             self.alias_gate, self.alias_gap)] = False
        joint = joint_of(near) if joint_of is not None and vis.any() else None
        if joint is not None:
            post = joint_posterior(pose, joint, lines[near], self.R, vis)
            gain = _entropy_gain(np.asarray(joint)[:3, :3], post, 2 if self.criterion == "xy" else 3)
        else:
            gain = information_gain(pose_cov, landmark_information(pose, lines[near], covs[near], self.R), vis,
                                    self.criterion)
        steps = np.ceil(np.abs(self.pans - prev_pan) / (self.pan_rate * self.period) - 1e-9)
        return gain * self.gamma ** np.maximum(steps - 1.0, 0.0)

    def exploration(self, pose, prev_pan: float, value: float, course: Optional[float]) -> np.ndarray:
        """``(C,)`` value of looking into space no frame has covered: ``value`` times the
        reach-weighted unseen fraction of each wedge (:meth:`Coverage.unseen_in_reach`),
        discounted like the gain."""
        steps = np.ceil(np.abs(self.pans - prev_pan) / (self.pan_rate * self.period) - 1e-9)
        return value * self.coverage.unseen_in_reach(pose, self.pans, course) * self.gamma ** np.maximum(steps - 1.0, 0.0)

    def next_pan_from_estimate(self, t: float, pose, velocity_dir, pose_cov, landmarks: Sequence, ptu_state,
                               joint_of: Optional[Callable[[np.ndarray], Optional[np.ndarray]]] = None,
                               frame_pose=None) -> float:
        """Pan command from the pose, its covariance ``pose_cov`` (3x3, W) and the landmarks
        (objects with ``line``, ``cov``, ``segment().endpoints()``, as in :class:`~linegraph.stream.Landmark`);
        ``joint_of`` (see :meth:`utilities`) selects the joint form. ``frame_pose``: the pose of
        the sonar frame just taken at the reached pan (it goes into the coverage; ``None``
        before the first frame)."""
        prev = reached_pan(ptu_state)
        if frame_pose is not None:
            self.coverage.add(np.asarray(frame_pose, dtype=float), prev)
        P = np.asarray(pose_cov, dtype=float)
        if P.shape != (3, 3) or not np.all(np.isfinite(P)):
            raise DataError(f"pose_cov must be a finite 3x3 matrix, got shape {P.shape}")
        segs = np.stack([lm.segment().endpoints() for lm in landmarks]) if landmarks else np.zeros((0, 2, 2))
        # The fallback keeps its own state (initial sweep); ask it first so the sweep completes.
        fb = self.fallback.next_pan(t, pose, velocity_dir, segs, ptu_state)
        if self.fallback.sweeping or self.fallback.guarded or not landmarks:
            return fb
        lines = np.array([lm.line for lm in landmarks])
        covs = np.array([lm.cov for lm in landmarks])
        u = self.utilities(pose, P, lines, covs, segs, prev, joint_of)
        if self.explore:
            u = u + self.exploration(pose, prev, float(u.max()), course_angle(velocity_dir))
        self.last_gains = u
        if float(u.max()) < self.min_gain:
            return fb
        # Ties (flat utility): the candidate mechanically nearest the reached pan.
        best = np.flatnonzero(u >= u.max() - 1e-12)
        return float(quantise_pan(self.pans[best[np.argmin(np.abs(self.pans[best] - prev))]], self.resolution))
