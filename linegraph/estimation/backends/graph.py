"""Factor-graph SLAM with line landmarks: iSAM2 (incremental) and batch Levenberg-Marquardt.

One keyframe per sonar frame. At each keyframe:

1. predict the new pose: previous estimate composed with the preintegrated odometry, its
   covariance ``Ad(delta^-1) P_prev Ad(delta^-1)^T + C_odo`` (``Pose2`` local coordinates);
2. associate each line with the nearest compatible landmark (gate on the marginals);
3. add the between factor, the compass factor and the line factors -- iSAM2 one
   :func:`KeyframeLinesFactor` per keyframe (one Python call per linearisation instead of one
   per line), batch one :func:`LineFactor` per line (its Levenberg-Marquardt compares the
   robust kernel's loss, which only per-line factors give);
   a line that matched nothing starts a landmark initialised with ``g(z)``;
4. solve: iSAM2 updates once; batch re-solves the whole graph every ``batch_every``
   keyframes (so association sees a fresh estimate) and once more at :meth:`~linegraph.estimation.backends.base.Backend.finish`.

Keys: pose ``k`` is ``X(k)``, landmark ``j`` is ``L(j)``. A landmark's value is its line
relative to an anchor, the position of the pose that started it
(:func:`linegraph.line_model.from_anchor`: in W coordinates a wall kilometres from the origin
makes a near-singular system); everything outside the graph sees W lines and covariances.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Optional

import numpy as np

import linegraph.estimation.backends.merging as merging
from linegraph.estimation.backends.association import associate, observation_endpoints_world
from linegraph.estimation.backends.base import (Backend, PoseBelief, check_heading_growth, checked_landmark_ids,
                                     initial_covariance, reported_as, step_error)
from linegraph.estimation.backends.config import BackendConfig, GraphConfig
from linegraph.estimation.backends.landmarks import LandmarkMap, reported_landmark
from linegraph.factors.gtsam_factors import (
    HeadingFactor, KeyframeLinesFactor, LineEqualityFactor, LineFactor, ScaledOdometryFactor, line_noise_model,
    odometry_factor,
)
from linegraph.errors import DataError, one_line
from linegraph.factors.odometry import OdometryPreintegrator
from linegraph.geometry import compose, rot2
from linegraph.line_model import anchored_covariance, from_anchor, to_anchor, to_world
from linegraph.stream import Control, Estimate, Heading, Landmark, LineScan


def _gtsam():
    import gtsam

    return gtsam


def X(k: int) -> int:
    return _gtsam().symbol("x", k)


def L(j: int) -> int:
    return _gtsam().symbol("l", j)


def S() -> int:
    """Key of the odometry scale factor (a 1-vector)."""
    return _gtsam().symbol("s", 0)


#: a landmark key L(j) is the character 'l' in the top byte and j below (gtsam.Symbol)
_LANDMARK_CHR = ord("l")
_LANDMARK_0 = _LANDMARK_CHR << 56


def isam2_params(graph: GraphConfig, robust: bool = False):
    """``gtsam.ISAM2Params`` with ``graph``'s relinearisation thresholds and skip (the iSAM2
    backend's, and the scaling benchmark's GTSAM-only chain): ``relinearize_threshold`` for
    the angles and the scale, ``relinearize_threshold_length`` for a pose's x, y and a line's rho
    -- unless a ``robust`` kernel reweights the lines: its weights follow the rho residuals, so
    the lengths no longer enter linearly and keep the angles' threshold."""
    gtsam = _gtsam()
    params = gtsam.ISAM2Params()
    thresholds = gtsam.ISAM2ThresholdMap()  # by key character; GTSAM needs one for every kind of key
    angle = graph.relinearize_threshold
    length = angle if robust else graph.relinearize_threshold_length
    thresholds.insert(("x", np.array([length, length, angle])))  # Pose2 local coordinates (x, y, psi)
    thresholds.insert(("l", np.array([length, angle])))  # an anchored line (rho, theta)
    thresholds.insert(("s", np.full(1, graph.relinearize_threshold)))
    params.setRelinearizeThreshold(thresholds)
    params.relinearizeSkip = graph.relinearize_skip
    return params


def local_to_world_cov(psi: float, C: np.ndarray) -> np.ndarray:
    """Pose covariance from ``Pose2`` local (body) coordinates to world ``(x, y, psi)``."""
    A = np.eye(3)
    A[:2, :2] = rot2(psi)
    return A @ C @ A.T


class _FactorGraphBackend(Backend):
    """What iSAM2 and batch share: the graph construction and association."""

    #: one factor per keyframe for its lines (see the module docstring)
    group_lines = False

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose=(0.0, 0.0, 0.0)):
        super().__init__(config, initial_pose)
        gtsam = _gtsam()
        self.graph_config = config.graph
        self.pre = OdometryPreintegrator()
        self.k = 0
        self.times: list[Optional[float]] = [None]
        self.map = LandmarkMap()  # every landmark's line, extent, front, anchor and count
        self._touched: list[int] = []  # landmarks observed since the last merge pass
        self.merges: list[tuple[int, int, float]] = []  # (kept, retired, D^2) of every merge
        self._pending_heading: Optional[tuple[Heading, float, float]] = None
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        x0 = gtsam.Pose2(*self.initial_pose)
        self._new_factors.add(gtsam.PriorFactorPose2(X(0), x0, gtsam.noiseModel.Gaussian.Covariance(initial_covariance(config))))
        self._new_values.insert(X(0), x0)
        self._last_pose = self.initial_pose.copy()
        self._last_cov = initial_covariance(config)
        self.n_line_factors = 0
        self._lines_to_add: list[tuple[int, int, object]] = []
        self.scale = 1.0
        if config.graph.odometry_scale_sigma is not None:
            self._new_values.insert(S(), np.array([1.0]))
            self._new_factors.add(gtsam.PriorFactorVector(
                S(), np.array([1.0]), gtsam.noiseModel.Isotropic.Sigma(1, config.graph.odometry_scale_sigma)))

    @classmethod
    def load_solver(cls) -> None:
        _gtsam()

    @property
    def landmarks(self) -> list[Landmark]:
        """Every landmark started, retired ones included (ids are indices)."""
        return self.map.landmarks

    @property
    def n_absorbed(self) -> int:
        """Unmatched lines found on a mapped face (``association.absorb``; dropped, observations
        of that face, or grown into its extent, ``absorb_as``)."""
        return self.map.n_absorbed

    # -- stream ---------------------------------------------------------------------------
    def predict(self, control: Control) -> None:
        if self.times[0] is None:
            self.times[0] = control.t - control.dt
        self.pre.add(control.u, control.dt, control.Q)

    def heading(self, heading: Heading) -> None:
        if self.times[0] is None:
            self.times[0] = heading.t
        if self.config.use_heading:
            # remember where the preintegrated yaw stood, to carry the heading to the keyframe
            self._pending_heading = (heading, float(self.pre.delta[2]), float(self.pre.cov[2, 2]))

    def update(self, scan: LineScan) -> None:
        gtsam = _gtsam()
        if self.times[0] is None:
            self.times[0] = scan.t
        heading = self._heading_at_keyframe()
        if self.pre.duration > 0 or self.pre.samples > 0:
            try:
                check_heading_growth(float(self.pre.cov[2, 2]))
            except DataError as exc:
                raise step_error(self.name, f"keyframe {self.k + 1} (t={scan.t:g})", exc) from exc
            pose, cov = self._predict_new_pose()
            self.k += 1
            self.times.append(scan.t)
            self._new_values.insert(X(self.k), gtsam.Pose2(*pose))
            if self.graph_config.odometry_scale_sigma is None:
                self._new_factors.add(odometry_factor(X(self.k - 1), X(self.k), self.pre))
            else:
                self._new_factors.add(ScaledOdometryFactor(X(self.k - 1), X(self.k), S(), self.pre))
            self.pre.reset()
        else:
            pose, cov = self._current_pose_and_cov()
            self.times[self.k] = scan.t
        if heading is not None:
            self._new_factors.add(HeadingFactor(X(self.k), *heading))
            self._pending_heading = None
        self.map.expire_tentative(self.k, self.graph_config.tentative_lifetime)
        with self._step(f"keyframe {self.k} (t={scan.t:g})"):
            self._add_lines(scan, pose, cov)  # reads marginals, so it can meet the singularity too
            self._flush_lines()
            self._solve_step()
            self._check_estimate()
            self._merge_landmarks()

    def pose_belief(self) -> PoseBelief:
        """The latest keyframe's pose, its marginal rotated from ``Pose2`` local to world coordinates."""
        pose, cov = self._current_pose_and_cov()
        return PoseBelief(pose, local_to_world_cov(float(pose[2]), cov))

    # -- pieces ---------------------------------------------------------------------------
    def _heading_at_keyframe(self) -> Optional[tuple[float, float]]:
        """The latest compass heading carried to the keyframe time by the integrated yaw:
        ``psi_k = psi_h + (dpsi_k - dpsi_h)``, variance ``sigma_h^2 + var(dpsi_k) - var(dpsi_h)``
        (yaw increments are independent, so their variances subtract)."""
        if self._pending_heading is None:
            return None
        h, dpsi_h, var_h = self._pending_heading
        psi = h.psi + float(self.pre.delta[2]) - dpsi_h
        var = h.sigma ** 2 + max(0.0, float(self.pre.cov[2, 2]) - var_h)
        return psi, float(np.sqrt(var))

    def _predict_new_pose(self):
        gtsam = _gtsam()
        prev, prev_cov = self._current_pose_and_cov()
        d = self.pre.delta.copy()
        d[:2] *= self.scale
        delta = gtsam.Pose2(*d)
        Ad = delta.inverse().AdjointMap()
        cov = Ad @ prev_cov @ Ad.T + self.pre.local_covariance()
        return compose(prev, d), cov

    def _add_lines(self, scan: LineScan, pose: np.ndarray, pose_cov: np.ndarray) -> None:
        """Associate the keyframe's lines (on the predicted ``pose``) and turn them into
        factors; each matched line grows its landmark's extent, placed with ``pose``, at once,
        so an absorb test later in the same keyframe sees it (while no landmark is retired:
        :meth:`~linegraph.estimation.backends.landmarks.LandmarkMap.arrays_of` hands out views then)."""
        if not scan.lines:
            return
        active = self.map.active()
        lines, extents, fronts = self.map.arrays_of(active)
        matches = associate(pose, pose_cov, active, scan.lines, self.config.association,
                            landmark_cov=self._landmark_cov, lines=lines, extents=extents, fronts=fronts,
                            landmark_line=lambda i: self._landmark_line(active[i].id))
        unmatched = []
        absorb, use = self.config.association.absorb, self.config.association.absorb_as
        for obs, i in zip(scan.lines, matches):
            if i is None and absorb is not None:
                i = self.map.absorbing_face(pose, obs, absorb, extents, fronts)
                if i is not None and not self._use_absorbed(obs, active[i].id, pose, use):
                    continue
            if i is None:
                unmatched.append(obs)
                continue
            j = active[i].id
            self.map.observe(j, observation_endpoints_world(pose, obs))
            self._add_line_factor(self.k, j, obs, new=False)
        if self.graph_config.confirm_observations <= 1:
            for obs in unmatched:
                self._start_landmark(pose, [(self.k, obs)], observation_endpoints_world(pose, obs))
        else:
            # delayed initialisation: unmatched lines gather in tentative landmarks
            self.map.gather_tentative(self.k, pose, pose_cov, local_to_world_cov(pose[2], pose_cov), unmatched,
                                      self.config.association, self.graph_config.confirm_observations,
                                      lambda pending, ends, line: self._start_landmark(pose, pending, ends, line=line))

    def _use_absorbed(self, obs, j: int, pose, use: str) -> bool:
        """Put a line found on landmark ``j``'s face to ``use`` (``association.absorb_as``);
        True when it is to become an observation of that face."""
        self._notify_absorb(self.k, j, obs, use)
        if use == "extent":
            self.map.extend(j, observation_endpoints_world(pose, obs))
        return use == "observation"

    def _add_line_factor(self, k: int, j: int, obs, new: bool) -> None:
        self._lines_to_add.append((k, j, obs))
        self.n_line_factors += 1
        self._touched.append(j)
        self._notify_line(k, j, obs, new)

    def _flush_lines(self) -> None:
        """The step's line observations as factors: grouped by keyframe, or one per line."""
        lines, self._lines_to_add = self._lines_to_add, []
        if not self.group_lines:
            for k, j, obs in lines:
                self._new_factors.add(LineFactor(X(k), L(j), obs.z, line_noise_model(obs.R, self.config.robust),
                                                 anchor=self.map.anchor(j)))
            return
        by_keyframe: dict[int, list] = {}
        for k, j, obs in lines:
            by_keyframe.setdefault(k, []).append((j, obs))
        for k, group in by_keyframe.items():
            self._new_factors.add(KeyframeLinesFactor(X(k), [L(j) for j, _ in group], [obs.z for _, obs in group],
                                                      [obs.R for _, obs in group], self.config.robust,
                                                      anchors=[self.map.anchor(j) for j, _ in group]))

    def _start_landmark(self, pose, observations, endpoints, line=None) -> None:
        """A confirmed landmark: value ``g(z)`` of its first observation, and its factors."""
        if line is None:
            line, _, _ = to_world(pose, observations[0][1].z)
        j = self.map.add(pose, line, np.eye(2), endpoints, n_obs=len(observations))
        self._new_values.insert(L(j), to_anchor(self.map.anchor(j), line))
        for i, (k, obs) in enumerate(observations):
            self._add_line_factor(k, j, obs, new=i == 0)

    def _merge_landmarks(self) -> None:
        """Merge the landmarks observed since the last pass with the ones they duplicate
        (:mod:`linegraph.estimation.backends.merging`); the equality factors join the next solve. iSAM2
        passes at every keyframe, batch after each of its solves (when it has joint marginals)."""
        thr = merging.threshold(self.graph_config.merge_alpha)
        if thr == -np.inf or not self._touched or not self._joint_ready():
            return
        a = self.config.association
        active = [j not in self.map.retired for j in range(len(self.landmarks))]
        touched, self._touched = sorted(set(self._touched)), []
        pairs = merging.merge_candidates(touched, self.landmarks, active, a.coarse_rho, a.coarse_theta, a.max_gap)
        wall = np.diag(np.square(self.graph_config.merge_wall_sigma))
        for keep, retire, flip, d2, joint in merging.select_merges(pairs, self.landmarks, self._joint_cov, thr, wall):
            sigma = merging.equality_sigma(joint, self.graph_config.merge_wall_sigma)
            self._new_factors.add(LineEqualityFactor(L(keep), L(retire), flip, sigma,
                                                     anchors=(self.map.anchor(keep), self.map.anchor(retire))))
            self.map.retire(keep, retire)
            self.merges.append((keep, retire, d2))
            self._notify_merge(keep, retire)

    def _joint_ready(self) -> bool:
        """Whether joint marginals of the landmarks can be read now."""
        return True

    def _joint_cov(self, a: int, b: int) -> np.ndarray:
        """The 4x4 W covariance of landmarks ``a`` and ``b``'s lines (for merging)."""
        raise NotImplementedError

    def _joint_to_world(self, a: int, b: int, va, vb, C: np.ndarray) -> np.ndarray:
        """``J C J^T``: a joint marginal of two anchored values moved to W (:func:`from_anchor`)."""
        J = np.eye(4)
        J[0, 1] = from_anchor(self.map.anchor(a), va)[1][0]
        J[2, 3] = from_anchor(self.map.anchor(b), vb)[1][0]
        return J @ C @ J.T

    def _checked_ids(self, landmark_ids) -> list[int]:
        """``landmark_ids`` checked against the landmarks the estimate reports (not merged away,
        observed often enough)."""
        min_obs = self.config.min_observations
        return checked_landmark_ids(self.name, landmark_ids,
                                    lambda j: 0 <= j < len(self.landmarks) and j not in self.map.retired
                                    and self.landmarks[j].n_obs >= min_obs)

    def _pose_landmark_to_world(self, C: np.ndarray, ids: list[int], value_of) -> np.ndarray:
        """A joint marginal ``C`` of ``X(k)`` and ``L(j)`` for ``j`` in ``ids`` moved to W:
        ``A C A^T`` with ``A = blockdiag(R(psi), 1, J_1, J_2, ...)`` -- the pose from ``Pose2``
        local coordinates, each anchored line (value ``value_of(j)``) by its
        :func:`from_anchor` Jacobian ``J_j``."""
        A = np.eye(len(C))
        A[:2, :2] = rot2(float(self._last_pose[2]))
        for i, j in enumerate(ids):
            A[3 + 2 * i, 4 + 2 * i] = from_anchor(self.map.anchor(j), value_of(j))[1][0]
        return A @ C @ A.T

    @contextmanager
    def _step(self, where: str):
        """One solver step with every failure as a one-line :class:`DataError` naming ``where``:
        what :func:`~linegraph.estimation.backends.base.reported_as` converts, and GTSAM's report of a
        numerically singular system -- a bare ``RuntimeError`` ("Indeterminant linear system")
        over several lines, which is also what a factor with a NaN or infinite error makes of the
        elimination -- with the likely cause instead."""
        try:
            with reported_as(self.name, where):
                yield
        except RuntimeError as exc:
            gtsam_says = one_line(exc, 200)
            bad = self._nonfinite_factor()
            if bad is not None:
                raise DataError(f"{self.name}: {where}: {bad} has a non-finite error, which made the system "
                                f"singular; look for absurd line values or covariances in the input "
                                f"({gtsam_says})") from exc
            raise DataError(f"{self.name}: the factor graph became singular at {where}; look for zero or "
                            f"near-singular covariances in the input, or a gap in the odometry ({gtsam_says})") from exc

    def _nonfinite_factor(self) -> Optional[str]:
        """After a failed solve only: the first factor of the ones being added whose error is
        not finite at the values the solver started from (described by its keys), or None."""
        gtsam = _gtsam()
        graph, values = self._factors_and_start()
        for i in range(graph.size()):
            factor = graph.at(i)
            if factor is None or not all(values.exists(key) for key in factor.keys()):
                continue
            try:
                finite = np.isfinite(factor.error(values))
            except Exception:  # noqa: BLE001 - a factor that cannot even be evaluated is the culprit too
                finite = False
            if not finite:
                return "the factor on " + ", ".join(gtsam.Symbol(key).string() for key in factor.keys())
        return None

    def _check_estimate(self) -> None:
        """:class:`DataError` when the solver returned a non-finite estimate: the latest pose, its
        marginal, a landmark line or the odometry scale (all read after every step anyway; the
        test costs ~20 us a step at 200 landmarks)."""
        bad = None
        if not np.all(np.isfinite(self._last_pose)):
            bad = f"pose x{self.k}"
        elif not np.all(np.isfinite(self._last_cov)):
            bad = f"the covariance of pose x{self.k}"
        elif not np.isfinite(self.scale):
            bad = "the odometry scale"
        elif not np.all(np.isfinite(self.map.lines)):
            # one vectorised test (a per-landmark loop costs 0.4 ms a step at 200 landmarks)
            bad = next(f"landmark l{lm.id}" for lm in self.landmarks if not np.all(np.isfinite(lm.line)))
        if bad is not None:
            raise DataError(f"the estimate became non-finite ({bad}): a factor with an infinite or NaN error "
                            "reached the graph; look for absurd line values or covariances in the input")

    def _landmark_line(self, j: int) -> np.ndarray:
        """Landmark ``j``'s line as the solver has it now (association's candidates)."""
        return self.landmarks[j].line

    def _world_line(self, j: int, value) -> np.ndarray:
        """Landmark ``j``'s W line from its value in the graph (relative to its anchor)."""
        return np.array(from_anchor(self.map.anchor(j), value)[0])

    def _world_cov(self, j: int, value, cov: np.ndarray) -> np.ndarray:
        """Landmark ``j``'s W covariance from its value's marginal in the graph."""
        return anchored_covariance(self.map.anchor(j), value, cov)

    # -- what each solver provides ---------------------------------------------------------
    def _current_pose_and_cov(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _factors_and_start(self):
        """The factors a failed solve was adding and the values it started from (diagnosis)."""
        raise NotImplementedError

    def _landmark_cov(self, lm: Landmark) -> np.ndarray:
        raise NotImplementedError

    def _solve_step(self) -> None:
        raise NotImplementedError

    def _estimate_from(self, values, pose_cov_local: np.ndarray) -> Estimate:
        poses = np.array([[p.x(), p.y(), p.theta()] for p in (values.atPose2(X(k)) for k in range(self.k + 1))])
        lms = []
        for lm in self.map.active():
            if lm.n_obs < self.config.min_observations:
                continue
            lms.append(reported_landmark(self.map, lm, self._world_line(lm.id, values.atVector(L(lm.id))), lm.cov))
        times = np.array([t if t is not None else 0.0 for t in self.times], dtype=float)
        scale = None if self.graph_config.odometry_scale_sigma is None else float(self.scale)
        return Estimate(times, poses, local_to_world_cov(poses[-1, 2], pose_cov_local), lms, odometry_scale=scale)


class ISAM2Backend(_FactorGraphBackend):
    """Incremental smoothing and mapping: one ``ISAM2.update`` per keyframe."""

    name = "isam2"
    group_lines = True

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose=(0.0, 0.0, 0.0)):
        super().__init__(config, initial_pose)
        self.isam = _gtsam().ISAM2(isam2_params(self.graph_config, robust=config.robust is not None))
        # A Python callback (every line factor) receives iSAM2's linearisation point as a
        # ``const Values&``, which pybind11 copies -- the whole estimate, every call, so each
        # step cost O(map) -- unless a Python object already wraps that very Values: holding
        # this reference makes every callback see it without a copy (a per-step callback costs
        # 0.03 ms at 1000 variables and 0.3 ms at 5000 instead of 0.15 and 2.5 ms). Read-only.
        self._theta = self.isam.getLinearizationPoint()
        #: the most variables one update relinearised and re-eliminated (a step's work, which
        #: its latency follows on any machine)
        self.max_relinearized = 0
        self.max_reeliminated = 0
        self._solve_step()

    def _solve_step(self) -> None:
        # kept until the next step: what to diagnose if reading the result fails (_step)
        self._added = (self._new_factors, self._new_values)
        result = self.isam.update(self._new_factors, self._new_values)
        self.max_relinearized = max(self.max_relinearized, result.getVariablesRelinearized())
        self.max_reeliminated = max(self.max_reeliminated, result.getVariablesReeliminated())
        gtsam = _gtsam()
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        pose = self.isam.calculateEstimatePose2(X(self.k))
        self._last_pose = np.array([pose.x(), pose.y(), pose.theta()])
        if self.graph_config.odometry_scale_sigma is not None:
            self.scale = float(self.isam.calculateEstimateVector(S())[0])
        self._last_cov = self.isam.marginalCovariance(X(self.k))
        # refresh the lines of the landmarks this update re-eliminated because they were
        # observed or relinearised (getMarkedKeys: the ones that move); the rest move only as
        # far as the back-substitution carries small changes (below the relinearisation
        # threshold), and association reads a candidate's line afresh anyway (_landmark_line),
        # so a step costs what changed, not the map
        for key in result.getMarkedKeys():
            if key >> 56 == _LANDMARK_CHR:
                j = key - _LANDMARK_0
                self.map.set_line(j, self._world_line(j, self.isam.calculateEstimateVector(L(j))))

    def _current_pose_and_cov(self):
        return self._last_pose.copy(), self._last_cov.copy()

    def _factors_and_start(self):
        # the factors of the failed update (or of the last one, when reading its result failed)
        # at their new values plus the estimates kept here: the failed update may have left
        # iSAM2 itself half-changed, so it is not asked
        gtsam = _gtsam()
        factors, new_values = (self._new_factors, self._new_values) if self._new_factors.size() else self._added
        values = gtsam.Values(new_values)
        if self.k > 0 and not values.exists(X(self.k - 1)):
            values.insert(X(self.k - 1), gtsam.Pose2(*self._last_pose))
        for lm in self.landmarks:
            if not values.exists(L(lm.id)):
                values.insert(L(lm.id), to_anchor(self.map.anchor(lm.id), lm.line))
        return factors, values

    def _landmark_cov(self, lm: Landmark) -> np.ndarray:
        key = L(lm.id)
        return self._world_cov(lm.id, self.isam.calculateEstimateVector(key), self.isam.marginalCovariance(key))

    def _landmark_line(self, j: int) -> np.ndarray:
        line = self._world_line(j, self.isam.calculateEstimateVector(L(j)))
        self.map.set_line(j, line)
        return line

    def _joint_cov(self, a: int, b: int) -> np.ndarray:
        gtsam = _gtsam()
        C = self.isam.jointMarginalCovariance(gtsam.KeyVector([L(a), L(b)])).fullMatrix()
        va, vb = self.isam.calculateEstimateVector(L(a)), self.isam.calculateEstimateVector(L(b))
        return self._joint_to_world(a, b, va, vb, C)

    def pose_landmark_covariance(self, landmark_ids) -> np.ndarray:
        """iSAM2's joint marginal of ``X(k)`` and ``L(j)`` for ``j`` in ``landmark_ids``, moved to
        W (:meth:`_pose_landmark_to_world`)."""
        ids = self._checked_ids(landmark_ids)
        C = self.isam.jointMarginalCovariance([X(self.k)] + [L(j) for j in ids]).fullMatrix()
        return self._pose_landmark_to_world(C, ids, lambda j: self.isam.calculateEstimateVector(L(j)))

    def estimate(self) -> Estimate:
        with self._step("the estimate"):
            est = self._estimate_from(self.isam.calculateEstimate(), self._last_cov)
            for lm in est.landmarks:
                lm.cov = self._landmark_cov(lm)
        return est


class BatchBackend(_FactorGraphBackend):
    """Levenberg-Marquardt over the whole graph: re-solved every ``batch_every`` keyframes for
    association (and covariances from ``gtsam.Marginals`` then), and once more at the end."""

    name = "batch"

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose=(0.0, 0.0, 0.0)):
        gtsam = _gtsam()
        self.graph = gtsam.NonlinearFactorGraph()
        self.values = gtsam.Values()
        self._marginals = None
        self._since_solve = 0
        super().__init__(config, initial_pose)
        self._absorb()

    def _absorb(self) -> None:
        gtsam = _gtsam()
        self.graph.push_back(self._new_factors)
        self.values.insert(self._new_values)
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()

    def _solve(self) -> None:
        gtsam = _gtsam()
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(self.graph_config.lm_max_iterations)
        optimizer = gtsam.LevenbergMarquardtOptimizer(self.graph, self.values, params)
        self.values = optimizer.optimize()
        # LM compares errors to accept a step: with an inf / NaN error it stops and returns the
        # values it was given, so a finite estimate alone does not prove the graph is sound
        if not np.isfinite(optimizer.error()):
            raise DataError(f"the graph error is {optimizer.error()} after Levenberg-Marquardt: a factor with an "
                            "infinite or NaN error reached the graph; look for absurd line values or covariances "
                            "in the input")
        self._marginals = gtsam.Marginals(self.graph, self.values)
        for lm in self.landmarks:
            self.map.set_line(lm.id, self._world_line(lm.id, self.values.atVector(L(lm.id))))
        if self.graph_config.odometry_scale_sigma is not None:
            self.scale = float(self.values.atVector(S())[0])
        self._since_solve = 0

    def _solve_step(self) -> None:
        self._absorb()
        self._since_solve += 1
        if self._since_solve >= self.graph_config.batch_every:
            self._solve()
        p = self.values.atPose2(X(self.k))
        self._last_pose = np.array([p.x(), p.y(), p.theta()])
        if self._marginals is not None and self._since_solve == 0:
            self._last_cov = self._marginals.marginalCovariance(X(self.k))

    def _current_pose_and_cov(self):
        # between solves the covariance grows with odometry (see _predict_new_pose)
        return self._last_pose.copy(), self._last_cov.copy()

    def _factors_and_start(self):
        return self.graph, self.values

    def _predict_new_pose(self):
        pose, cov = super()._predict_new_pose()
        self._last_cov = cov
        return pose, cov

    def _joint_ready(self) -> bool:
        # joint marginals exist right after a solve, and only for the landmarks it saw
        return self._marginals is not None and self._since_solve == 0

    def _joint_cov(self, a: int, b: int) -> np.ndarray:
        gtsam = _gtsam()
        try:
            C = self._marginals.jointMarginalCovariance(gtsam.KeyVector([L(a), L(b)])).fullMatrix()
        except (RuntimeError, IndexError):
            return np.full((4, 4), np.inf)  # created after the last solve: no merge yet
        return self._joint_to_world(a, b, self.values.atVector(L(a)), self.values.atVector(L(b)), C)

    def pose_landmark_covariance(self, landmark_ids) -> Optional[np.ndarray]:
        """The joint marginal of ``X(k)`` and ``L(j)`` for ``j`` in ``landmark_ids`` from the
        ``gtsam.Marginals`` of the last solve, moved to W (:meth:`_pose_landmark_to_world`) --
        right after a solve (every ``batch_every`` keyframes, and :meth:`finish`) only. Between
        solves ``None``: the latest pose joined the graph after the last solve, so its covariance
        is the odometry's prediction (the estimate's), which has no joint with the landmarks."""
        ids = self._checked_ids(landmark_ids)
        if not self._joint_ready():
            return None
        gtsam = _gtsam()
        C = self._marginals.jointMarginalCovariance(gtsam.KeyVector([X(self.k)] + [L(j) for j in ids])).fullMatrix()
        return self._pose_landmark_to_world(C, ids, lambda j: self.values.atVector(L(j)))

    def _landmark_cov(self, lm: Landmark) -> np.ndarray:
        if self._marginals is not None:
            try:
                key = L(lm.id)
                return self._world_cov(lm.id, self.values.atVector(key), self._marginals.marginalCovariance(key))
            except (RuntimeError, IndexError):
                pass  # landmark created after the last solve
        return np.diag([0.5 ** 2, np.deg2rad(10) ** 2])

    def estimate(self) -> Estimate:
        """The last solve's values, each landmark's covariance its marginal there (the stand-in
        of :meth:`_landmark_cov` for one made since), as iSAM2's estimate gives them."""
        est = self._estimate_from(self.values, self._last_cov)
        for lm in est.landmarks:
            lm.cov = self._landmark_cov(lm)
        return est

    def finish(self) -> Estimate:
        self._absorb()
        with self._step("the final solve"):
            self._solve()
            p = self.values.atPose2(X(self.k))
            self._last_pose = np.array([p.x(), p.y(), p.theta()])
            self._last_cov = self._marginals.marginalCovariance(X(self.k))
            self._check_estimate()
        return self.estimate()
