"""What the EKF- and UKF-SLAM backends share: state layout, Kalman update, bookkeeping.

State (docs/METHOD.md §3)::

    x = [x, y, psi, rho_0, theta_0, rho_1, theta_1, ...]        (all in W)
    P = (3 + 2n) x (3 + 2n)

Landmark ``i`` lives in slots ``3 + 2i`` (rho) and ``4 + 2i`` (theta). Landmark lines are
kept canonical (``rho >= 0``) after every change: a flip ``(rho, theta) -> (-rho, theta + pi)``
is the linear map ``diag(-1, 1)`` on the two slots, so ``P``'s rho row and column change sign.

The line observation used by both filters is the four-configuration residual of
:mod:`linegraph.line_model`, ``e = h(pose, m) - z`` (``h`` the form of the
prediction that faces the measured normal, angle part wrapped); the innovation is ``-e``.

Everything here is vectorised over sigma points / landmarks where it matters; one filter step
at 200 landmarks costs a few ``O(n^2)`` matrix operations.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Optional, Sequence

import numpy as np

from linegraph.backends.association import (associate, front_normal, mahalanobis, merge_extent,
                                            observation_endpoints_world, observation_face)
from linegraph.backends.base import (STEP_ERRORS, Backend, PoseBelief, check_heading_growth, checked_landmark_ids,
                                     initial_covariance, reported_as, step_error)
from linegraph.backends.config import BackendConfig
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle
from linegraph.robust import robust_weight
from linegraph.stream import Control, Estimate, Heading, Landmark, LineObservation, LineScan, stack_poses



# -- vectorised motion model (sigma points) --------------------------------------------------

def motion_batch(poses: np.ndarray, u: np.ndarray, T: float) -> np.ndarray:
    """Exact arc motion model of :func:`linegraph.factors.odometry.motion_model` for ``k``
    poses ``(k, 3)`` and controls ``(k, 3)`` at once (psi wrapped).

    ``dx_body = v_x A - v_y B``, ``dy_body = v_x B + v_y A`` with ``A = sin(wT)/w``,
    ``B = (1 - cos wT)/w`` (Taylor series below ``|wT| < 1e-6``), rotated by ``psi``.
    """
    poses = np.atleast_2d(poses)
    u = np.broadcast_to(np.atleast_2d(u), poses.shape)
    vx, vy, w = u[:, 0], u[:, 1], u[:, 2]
    a = w * T
    small = np.abs(a) < 1e-6
    w_safe = np.where(small, 1.0, w)
    A = np.where(small, T * (1.0 - a * a / 6.0), np.sin(a) / w_safe)
    B = np.where(small, T * (a / 2.0 - a ** 3 / 24.0), (1.0 - np.cos(a)) / w_safe)
    dx = vx * A - vy * B
    dy = vx * B + vy * A
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = np.empty_like(poses, dtype=float)
    out[:, 0] = poses[:, 0] + c * dx - s * dy
    out[:, 1] = poses[:, 1] + s * dx + c * dy
    out[:, 2] = wrap_angle(poses[:, 2] + a)
    return out


# -- Kalman pieces ---------------------------------------------------------------------------

#: a negative eigenvalue of a covariance no larger than this times its largest one is round-off
#: (a long run of rank-2 downdates of an ill-conditioned P accumulates ~1e-13 relative): it is
#: floored; anything larger means the covariance has lost positive definiteness for real
ROUND_OFF = 1e-9
#: the eigenvalue floor (relative to the largest eigenvalue) a round-off repair puts back: keeps
#: the condition number <= 1e12, where a Cholesky factorisation still succeeds
EIG_FLOOR = 1e-12


def symmetrise(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


def floor_eigenvalues(P: np.ndarray, what: str = "the covariance") -> np.ndarray:
    """``P`` made positive definite when only round-off pushed it off, else a :class:`DataError`.

    With ``P = V diag(w) V^T`` (symmetrised): if ``w_min >= -ROUND_OFF w_max`` the result is
    ``V diag(max(w, EIG_FLOOR w_max)) V^T`` (eigen-clipping); otherwise the negative
    eigenvalue is real and the error names ``what``. Only called when a Cholesky factorisation
    failed -- a guard, not part of a normal step (it costs ``O(N^3)``).
    """
    w, V = np.linalg.eigh(symmetrise(P))
    scale = max(float(w[-1]), 0.0)
    if not scale > 0 or w[0] < -ROUND_OFF * scale:
        raise DataError(f"{what} is not positive definite (eigenvalues from {w[0]:.3g} to {w[-1]:.3g}, beyond "
                        "round-off); look for over-confident, inconsistent or absurd covariances in the input")
    return symmetrise((V * np.maximum(w, EIG_FLOOR * scale)) @ V.T)


def _is_pd(A: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(A)
        return True
    except np.linalg.LinAlgError:
        return False


def checked_state(x: np.ndarray, P: np.ndarray, full: bool = False) -> np.ndarray:
    """``P`` after checking the state: ``x`` finite, ``P``'s diagonal finite and positive, the
    pose block and every landmark's 2x2 marginal positive definite -- ``O(N)``, run at every
    keyframe -- and with ``full``, ``P`` itself (one ``O(N^3)`` Cholesky factorisation: the
    state can hold hundreds of landmarks, so only at the end of a run). A failure within
    round-off is repaired by :func:`floor_eigenvalues`, anything worse is a :class:`DataError`."""
    if not np.isfinite(x).all():
        raise DataError("the estimate became non-finite; look for absurd values or covariances in the input")
    d = P.diagonal()
    if not np.isfinite(d).all():
        raise DataError("the covariance became non-finite; look for absurd covariances in the input")
    if _marginals_pd(P, d) and (not full or _is_pd(P)):
        return P
    P = floor_eigenvalues(P, "the state covariance")
    if full and not _is_pd(P):
        raise DataError("the state covariance is not positive definite even after the eigenvalue floor")
    return P


def _marginals_pd(P: np.ndarray, d: np.ndarray) -> bool:
    """Every variance positive, every landmark's 2x2 marginal and the pose block positive
    definite (Sylvester: leading minors ``> 0``; in floats, a keyframe's check costs ~10 us)."""
    off = P.diagonal(1)[3::2]                                  # P[rho_i, theta_i]
    if not (d.min() > 0 and (d[3::2] * d[4::2] - off * off > 0).all()):
        return False
    (a, b, c), (_, e, f), (_, _, i) = P[:3, :3].tolist()
    return a * e - b * b > 0 and a * (e * i - f * f) - b * (b * i - f * c) + c * (b * f - e * c) > 0


def kalman_update(x: np.ndarray, P: np.ndarray, cols: np.ndarray, Hc: np.ndarray, nu: np.ndarray,
                  R: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Linearised Kalman update with a sparse ``H`` (non-zero only in columns ``cols``).

    ``H = [0 .. Hc .. 0]`` (m x N), innovation ``nu = z - h(x)`` (m,), noise ``R`` (m x m)::

        S = H P H^T + R,   K = P H^T S^-1,   x' = x + K nu
        P' = (I - K H) P (I - K H)^T + K R K^T                       (Joseph form)

    The Joseph product is expanded with ``U = P H^T`` so it costs ``O(N^2 m)``, not
    ``O(N^3)``: ``P' = P - U K^T - K U^T + K S K^T``; every term is written in a symmetric
    pair, and the result is symmetrised against round-off. Returns ``(x', P', nu^T S^-1 nu)``.

    Numerically that expansion is ``P - K S K^T``: its round-off is ``~eps ||P||`` absolute,
    which an update (or a run of them) that shrinks ``P`` by many orders makes large next to
    ``P'`` -- enough to leave ``lambda_min < -ROUND_OFF lambda_max`` or a later ``S`` that is not
    positive definite. So ``P'`` gets the bound ``delta`` on that round-off
    (:func:`round_off_bound`) added to its diagonal: then ``P' >= `` the exact update of ``P``,
    which is positive semi-definite for a positive semi-definite ``P`` (and monotone in it),
    so a run of updates stays so; ``delta ~ (m + 4) u ||P||_F`` is below any variance that
    float64 can resolve next to ``lambda_max``. docs/METHOD.md §3 compares it with the Joseph
    product, a square-root form and an eigenvalue floor (``linegraph bench kalman``).

    ``S`` must be positive definite: with ``R`` positive definite it can only fail to be when
    ``P`` has lost positive definiteness along ``H``, which is reported (a :class:`DataError`),
    not repaired -- a repaired ``S`` would hide a broken ``P`` and the update would be garbage.
    """
    U = P[:, cols] @ Hc.T                       # N x m
    S = symmetrise(Hc @ U[cols] + R)
    try:
        cf = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        raise DataError("the innovation covariance S = H P H^T + R is not positive definite: the state "
                        "covariance has lost positive definiteness") from None
    # K = U S^-1 via the Cholesky factor (S symmetric PD)
    Kt = np.linalg.solve(cf.T, np.linalg.solve(cf, U.T))   # m x N
    K = Kt.T
    x = x + K @ nu
    KS = K @ S
    P_new = symmetrise(P - U @ Kt - K @ U.T + KS @ Kt)
    P_new.flat[::P_new.shape[0] + 1] += round_off_bound(P, U, Kt, KS)
    d2 = float(nu @ np.linalg.solve(S, nu))
    return x, P_new, d2


def round_off_bound(P: np.ndarray, U: np.ndarray, Kt: np.ndarray, KS: np.ndarray) -> float:
    """A bound on the 2-norm of the round-off of :func:`kalman_update`'s ``P'``.

    Each entry of ``(P - U K^T - K U^T + (K S) K^T)`` symmetrised is three length-``m`` dot
    products and four additions, so its error is at most ``gamma (|P| + 2 |U| |K|^T + |K S| |K|^T)``
    entrywise with ``gamma = (m + 4) u`` (``u = eps / 2``, Higham's ``gamma_n``); with
    ``||E||_2 <= ||E||_F`` and ``|| |A| |B| ||_F <= ||A||_F ||B||_F``::

        ||E||_2 <= gamma (||P||_F + 2 ||U||_F ||K||_F + ||K S||_F ||K||_F)

    ``||P||_F`` is one ``O(N^2)`` pass, the rest ``O(N m)``.
    """
    gamma = (Kt.shape[0] + 4) * 0.5 * np.finfo(float).eps
    return gamma * (_frobenius(P) + (2.0 * _frobenius(U) + _frobenius(KS)) * _frobenius(Kt))


def _frobenius(A: np.ndarray) -> float:
    return math.sqrt(float(np.vdot(A, A)))            # np.linalg.norm's checks cost more at N = 9


def check_innovation(d2: float, max_nis: float, what: str) -> None:
    """Refuse an update whose normalised innovation squared ``d2 = nu^T S^-1 nu`` exceeds
    ``max_nis`` (``filter.max_nis``) or is not finite: the filter's covariances then no longer
    describe its errors, and applying the update would only make that worse."""
    if not d2 <= max_nis:
        raise DataError(f"{what} has NIS {d2:.3g} > filter.max_nis = {max_nis:g}: the filter's "
                        "covariances no longer describe its errors; the line covariances R (or the compass "
                        "sigma, or the odometry Q) are likely over-confident")


# -- unscented transform pieces ---------------------------------------------------------------

def ut_weights(n: int, alpha: Optional[float], beta: float = 2.0, kappa: float = 0.0):
    """Scaled unscented transform weights for an ``n``-dimensional (augmented) state.

    ``lambda = alpha^2 (n + kappa) - n``, ``c = n + lambda``, ``W0m = lambda / c``,
    ``W0c = W0m + 1 - alpha^2 + beta``, ``Wi = 1 / (2c)`` for the ``2n`` outer points
    (docs/METHOD.md §3). ``alpha=None`` picks ``alpha^2 = 3 / (n + kappa)`` so that ``c = 3``:
    the sigma points then sit ``sqrt(3)`` standard deviations out whatever the number of
    landmarks (a fixed alpha would push the pose points ever further out as the map grows,
    ``alpha sqrt(n)`` sigmas, far into the non-linearity of ``psi``).

    Returns ``(c, W0m, W0c, Wi, alpha2)``; ``W0m + 2 n Wi == 1``.
    """
    if n < 1:
        raise ConfigError(f"unscented transform needs n >= 1, got {n}")
    alpha2 = 3.0 / (n + kappa) if alpha is None else float(alpha) ** 2
    if alpha2 <= 0:
        raise ConfigError(f"alpha must be > 0, got {alpha}")
    lam = alpha2 * (n + kappa) - n
    c = n + lam
    if c <= 0:
        raise ConfigError(f"n + lambda must be > 0 (n={n}, alpha={alpha}, kappa={kappa})")
    W0m = lam / c
    W0c = W0m + 1.0 - alpha2 + beta
    Wi = 1.0 / (2.0 * c)
    return c, W0m, W0c, Wi, alpha2


def ut_moments(Y0: np.ndarray, Yplus: np.ndarray, Yminus: np.ndarray, angles: Sequence[int],
               W0m: float, W0c: float, Wi: float):
    """Mean and covariance of the unscented transform from the images of the sigma points.

    ``Y0`` (d,) is the image of the centre point; ``Yplus``/``Yminus`` (r, d) the images of
    the ``r`` pairs ``x +/- sqrt(c) L_k`` that do not map onto ``Y0`` (the others contribute
    ``Y0`` and are folded in exactly through the weights, see :class:`~linegraph.backends.ukf.UKFSlam`). Dimensions in
    ``angles`` are angles: every difference is wrapped and their mean is the *circular* mean
    ``atan2(sum W sin d, sum W cos d)`` of the wrapped deviations ``d`` from ``Y0`` (rotation
    invariance of the circular mean lets us centre on ``Y0``, which keeps the sums free of
    the cancellation a large negative ``W0m`` would cause)::

        d_i  = Y_i - Y0   (wrapped),   m = sum_i W_i d_i   (circular for angles)
        mean = Y0 + m
        cov  = sum_{i>0} Wi (d_i - m)(d_i - m)^T + W0c m m^T

    (the last term is the centre point's ``(Y0 - mean)(Y0 - mean)^T`` with ``W0c``; each
    folded point adds its ``Wi m m^T`` too).
    Returns ``(mean, cov, Dplus, Dminus)`` with the wrapped deviations ``d`` for the
    cross-covariance.
    """
    Dp = Yplus - Y0
    Dm = Yminus - Y0
    for a in angles:
        Dp[:, a] = wrap_angle(Dp[:, a])
        Dm[:, a] = wrap_angle(Dm[:, a])
    # the folded-in points (images == Y0, deviation 0) carry the rest of the weight: the mean
    # of the deviations only sees the 2r explicit points (and W0m/others times zero)
    m = Wi * (Dp.sum(axis=0) + Dm.sum(axis=0))
    n_explicit = 2 * Dp.shape[0]
    for a in angles:
        sin_sum = Wi * (np.sin(Dp[:, a]).sum() + np.sin(Dm[:, a]).sum())
        # weight of every point whose deviation is 0 (cos 0 = 1): all weights but the explicit ones
        cos_sum = Wi * (np.cos(Dp[:, a]).sum() + np.cos(Dm[:, a]).sum()) + (1.0 - n_explicit * Wi)
        m[a] = np.arctan2(sin_sum, cos_sum)
    Ep = Dp - m
    Em = Dm - m
    for a in angles:
        Ep[:, a] = wrap_angle(Ep[:, a])
        Em[:, a] = wrap_angle(Em[:, a])
    # centre (weight W0c) and folded points (total weight 1 - W0m - 2r Wi) all deviate by -m
    folded = 1.0 - W0m - n_explicit * Wi
    cov = Wi * (Ep.T @ Ep + Em.T @ Em) + (W0c + folded) * np.outer(m, m)
    mean = Y0 + m
    for a in angles:
        mean[a] = wrap_angle(mean[a])
    return mean, cov, Dp, Dm


# -- the shared backend skeleton --------------------------------------------------------------

class LineFilterSlam(Backend):
    """Bookkeeping common to EKF- and UKF-SLAM; subclasses give the three filter steps.

    A step, as the stream delivers it:

    1. :meth:`predict` -- motion model on the pose block (subclass);
    2. :meth:`heading` -- compass as a scalar linear update on ``psi`` (shared: a linear
       model, for which the unscented transform is exact too);
    3. :meth:`update` (keyframe) -- associate every line (NN + individual compatibility,
       :func:`~linegraph.backends.association.associate`, gated on the filter's marginals in
       world pose coordinates); update with each associated line in turn (subclass); grow
       the extents of the matched landmarks with the observed extents placed with the
       updated pose; add the unmatched lines as new landmarks (subclass); record the pose.

    Every step is checked, so a filter stops with a one-line :class:`DataError` naming the
    backend, the keyframe (index and time) and the likely cause instead of drifting quietly
    (docs/METHOD.md §3, "Numerical safety"):

    * every line and compass update: ``S`` positive definite (:func:`kalman_update`) and the
      NIS ``nu^T S^-1 nu <= filter.max_nis`` (:func:`check_innovation`), checked *before*
      the update is applied;
    * every predict: the heading standard deviation the odometry added since the last keyframe
      ``<= HEADING_SD_MAX`` (1 rad, :func:`~linegraph.backends.base.check_heading_growth`);
    * every keyframe: ``x`` finite, ``P``'s diagonal, pose block and landmark marginals sound
      (:func:`checked_state`, ``O(N)``); the end of the run (:meth:`finish`): all of ``P``
      positive definite; the UKF's square roots of the blocks it reads, at every step. A
      failure within round-off is repaired by an eigenvalue floor (:func:`floor_eigenvalues`),
      anything else is an error (an update meeting a ``P`` broken along its ``H`` fails on
      ``S`` first);
    * floating-point overflow or invalid operations inside a step raise rather than warn.
    """

    name = "filter"

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose=(0.0, 0.0, 0.0)):
        super().__init__(config, initial_pose)
        self.observation_model = config.filter.observation_model
        self.x = self.initial_pose.copy()
        self.P = initial_covariance(config)
        self.landmarks: list[Landmark] = []
        self._fronts: list[float] = []  # W angle of each landmark's front normal (association.sided)
        self._times: list[float] = []
        self._poses: list[np.ndarray] = []
        # the naive "single" model is inconsistent by construction (its innovation is wrong by
        # pi in configurations 2-4, which is what it is kept to show), so it skips the NIS check
        self._max_nis = config.filter.max_nis if self.observation_model == "full" else np.inf
        self._heading_growth = 0.0   # heading variance the odometry added since the last keyframe
        self.n_absorbed = 0  # unmatched lines dropped on a mapped face (association.absorb)

    # -- layout ---------------------------------------------------------------------------
    @property
    def n_landmarks(self) -> int:
        return (len(self.x) - 3) // 2

    @staticmethod
    def slots(i: int) -> np.ndarray:
        return np.array([3 + 2 * i, 4 + 2 * i])

    def landmark_cov(self, i: int) -> np.ndarray:
        s = 3 + 2 * i
        return self.P[s:s + 2, s:s + 2].copy()

    def _normalise(self) -> None:
        """Wrap every angle and put every landmark back in canonical form (``rho >= 0``)."""
        self.x[2] = wrap_angle(self.x[2])
        if self.n_landmarks:
            self.x[4::2] = wrap_angle(self.x[4::2])
            neg = np.flatnonzero(self.x[3::2] < 0)
            if neg.size:
                rows = 3 + 2 * neg
                self.x[rows] *= -1.0
                self.x[rows + 1] = wrap_angle(self.x[rows + 1] + np.pi)
                # flip = diag(-1, 1) on the landmark: negate its rho row and column
                self.P[rows, :] *= -1.0
                self.P[:, rows] *= -1.0

    def _robust_observation(self, obs: LineObservation, j: int) -> LineObservation:
        """The observation with ``R / w``: one iteration of a robust (M-estimator) Kalman
        update, ``w`` the kernel's weight at the current Mahalanobis distance (the same
        Huber / Cauchy kernels as the factor graphs' line factors)."""
        s = self.slots(j)
        pose = self.x[:3]
        d2, _ = mahalanobis(pose, self.P[:3, :3], self.x[s], self.P[np.ix_(s, s)], obs, pose_coords="world",
                            cross=self.P[:3, s])
        w = robust_weight(d2, self.config.robust)
        return obs if w >= 1.0 else replace(obs, R=obs.R / w)

    def _sync_landmarks(self) -> None:
        for i, lm in enumerate(self.landmarks):
            lm.line = self.x[3 + 2 * i:5 + 2 * i].copy()

    # -- stream ---------------------------------------------------------------------------
    def predict(self, control: Control) -> None:
        """The subclass's motion step, refused when the odometry since the last keyframe would
        lose the heading (:func:`~linegraph.backends.base.check_heading_growth`).

        ``psi' = psi + omega T`` is linear, so each control adds exactly ``T^2 Q_omegaomega`` to
        the heading variance in both filters; the sum since the keyframe is checked before the
        step, as the factor graphs check their preintegrated interval (and because the UKF's
        wrapped sigma points alias a lost heading back into ``(-pi, pi]`` and would hide it).
        Run at the odometry rate: the error message is only built on failure."""
        if control.dt == 0:
            return
        try:
            with np.errstate(over="raise", invalid="raise"):
                growth = self._heading_growth + control.dt ** 2 * float(np.asarray(control.Q)[2, 2])
                check_heading_growth(growth)
                self._predict(control)
                self._heading_growth = growth
        except STEP_ERRORS as exc:
            where = f"the control at t={control.t:g} (dt={control.dt:g} s) {self._after()}"
            raise step_error(self.name, where, exc) from exc

    def heading(self, heading: Heading) -> None:
        """``z = psi + noise``: ``H = e_psi``, innovation ``wrap(psi_z - psi)``."""
        if not self.config.use_heading:
            return
        with reported_as(self.name, f"the heading at t={heading.t:g} {self._after()}"):
            nu = np.array([wrap_angle(heading.psi - self.x[2])])
            x, P, d2 = kalman_update(self.x, self.P, np.array([2]), np.array([[1.0]]), nu,
                                     np.array([[heading.sigma ** 2]]))
            check_innovation(d2, self._max_nis, "the compass innovation")
            self.x, self.P = x, P
            self._normalise()

    def update(self, scan: LineScan) -> None:
        """Associate and use the lines (class docstring), then check the state
        (:func:`checked_state`)."""
        with reported_as(self.name, f"keyframe {len(self._times)} (t={scan.t:g})"):
            if scan.lines:
                self._use_lines(scan)
            self.P = checked_state(self.x, self.P)
        self._times.append(float(scan.t))
        self._poses.append(self.x[:3].copy())
        self._heading_growth = 0.0

    def _use_lines(self, scan: LineScan) -> None:
        self._sync_landmarks()
        pose = self.x[:3].copy()
        matches = associate(pose, self.P[:3, :3], self.landmarks, scan.lines, self.config.association,
                            landmark_cov=lambda lm: self.landmark_cov(lm.id), pose_coords="world",
                            fronts=np.asarray(self._fronts))
        matched = [(obs, j) for obs, j in zip(scan.lines, matches) if j is not None]
        new = [obs for obs, j in zip(scan.lines, matches) if j is None]
        if self.config.association.absorb is not None and new and self.landmarks:
            new = self._off_mapped_faces(pose, new)
        for obs, j in matched:
            if self.config.robust is not None:
                obs = self._robust_observation(obs, j)
            self._update_line(obs, j)
            self._normalise()
            self._notify_line(len(self._times), j, obs, False)
        self._sync_landmarks()
        pose = self.x[:3]
        for obs, j in matched:
            lm = self.landmarks[j]
            lm.endpoints = merge_extent(lm, observation_endpoints_world(pose, obs))
            lm.n_obs += 1
        for obs in new:
            j = self.n_landmarks
            self._augment(obs)
            self._normalise()
            line = self.x[3 + 2 * j:5 + 2 * j].copy()
            self.landmarks.append(Landmark(j, line, self.landmark_cov(j),
                                           observation_endpoints_world(self.x[:3], obs)))
            self._fronts.append(front_normal(self.x[:3], line))
            self._notify_line(len(self._times), j, obs, True)

    def _off_mapped_faces(self, pose, observations) -> list:
        """The observations that lie on no mapped face (``association.absorb``); the others are
        dropped and counted in ``n_absorbed``."""
        extents = np.stack([lm.endpoints for lm in self.landmarks])
        fronts = np.asarray(self._fronts)
        absorb = self.config.association.absorb
        kept = [obs for obs in observations if observation_face(pose, obs, extents, fronts, absorb) is None]
        self.n_absorbed += len(observations) - len(kept)
        return kept

    def _after(self) -> str:
        """Where the stream stands, for an error message: the latest keyframe."""
        if not self._times:
            return "before the first keyframe"
        return f"after keyframe {len(self._times) - 1} (t={self._times[-1]:g})"

    def pose_belief(self) -> PoseBelief:
        return PoseBelief(self.x[:3].copy(), symmetrise(self.P[:3, :3]))

    def finish(self) -> Estimate:
        """The final estimate, after checking all of ``P`` once (:func:`checked_state`, full)."""
        where = f"the end of the run {self._after()}"
        with reported_as(self.name, where):
            self.P = checked_state(self.x, self.P, full=True)
        return self.estimate()

    def estimate(self) -> Estimate:
        self._sync_landmarks()
        lms = [Landmark(lm.id, lm.line.copy(), self.landmark_cov(lm.id), lm.endpoints.copy(), lm.n_obs, self._fronts[lm.id])
               for lm in self.landmarks if lm.n_obs >= self.config.min_observations]
        return Estimate(np.asarray(self._times, dtype=float), stack_poses(self._poses),
                        symmetrise(self.P[:3, :3]), lms)

    def pose_landmark_covariance(self, landmark_ids) -> np.ndarray:
        """The rows and columns of the filter state's covariance ``P`` for the pose and the
        landmarks ``landmark_ids`` (the state is already in W), symmetrised like the estimate's
        pose block."""
        min_obs = self.config.min_observations
        ids = checked_landmark_ids(self.name, landmark_ids,
                                   lambda j: 0 <= j < len(self.landmarks) and self.landmarks[j].n_obs >= min_obs)
        rows = np.concatenate([np.arange(3)] + [self.slots(j) for j in ids])
        return symmetrise(self.P[np.ix_(rows, rows)])

    # -- what each filter provides ----------------------------------------------------------
    def _predict(self, control: Control) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _update_line(self, obs: LineObservation, j: int) -> None:  # pragma: no cover
        raise NotImplementedError

    def _augment(self, obs: LineObservation) -> None:  # pragma: no cover
        raise NotImplementedError
