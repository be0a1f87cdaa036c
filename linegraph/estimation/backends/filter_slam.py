"""The filter-SLAM skeleton the EKF and UKF share: state layout, the stream's steps, the checks.

State (docs/METHOD.md §3)::

    x = [x, y, psi, rho_0, theta_0, rho_1, theta_1, ...]        (all in W)
    P = (3 + 2n) x (3 + 2n)

Landmark ``i`` lives in slots ``3 + 2i`` (rho) and ``4 + 2i`` (theta). Landmark lines are
kept canonical (``rho >= 0``) after every change: a flip ``(rho, theta) -> (-rho, theta + pi)``
is the linear map ``diag(-1, 1)`` on the two slots, so ``P``'s rho row and column change sign.

The line observation used by both filters is the four-configuration residual of
:mod:`linegraph.line_model`, ``e = h(pose, m) - z`` (``h`` the form of the
prediction that faces the measured normal, angle part wrapped); the innovation is ``-e``.

The landmarks' extents, fronts and counts live in a
:class:`~linegraph.estimation.backends.landmarks.LandmarkMap` beside the state (their lines copied from
``x`` before each use); the Kalman pieces are :mod:`linegraph.estimation.backends.kalman`, the
unscented transform :mod:`linegraph.estimation.backends.unscented`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from linegraph.estimation.backends.association import associate, mahalanobis, observation_endpoints_world
from linegraph.estimation.backends.base import (STEP_ERRORS, Backend, PoseBelief, check_heading_growth, checked_landmark_ids,
                                     initial_covariance, reported_as, step_error)
from linegraph.estimation.backends.config import BackendConfig
from linegraph.estimation.backends.kalman import check_innovation, checked_state, kalman_update, symmetrise
from linegraph.estimation.backends.landmarks import LandmarkMap, reported_landmark
from linegraph.geometry import wrap_angle
from linegraph.robust import robust_weight
from linegraph.stream import Control, Estimate, Heading, Landmark, LineObservation, LineScan, stack_poses


class LineFilterSlam(Backend):
    """Bookkeeping common to EKF- and UKF-SLAM; subclasses give the three filter steps.

    A step, as the stream delivers it:

    1. :meth:`predict` -- motion model on the pose block (subclass);
    2. :meth:`heading` -- compass as a scalar linear update on ``psi`` (shared: a linear
       model, for which the unscented transform is exact too);
    3. :meth:`update` (keyframe) -- associate every line (NN + individual compatibility,
       :func:`~linegraph.estimation.backends.association.associate`, gated on the filter's marginals in
       world pose coordinates); drop the unmatched lines on a mapped face, or with
       ``absorb_as = "observation"`` use each as an observation of that face, or with
       ``"extent"`` grow that face's extent only (``association.absorb``, tested on the pose
       and the extents before the updates);
       update with each associated line in turn (subclass); grow the extents of the matched
       landmarks with the observed extents placed with the updated pose; add the unmatched
       lines as new landmarks at once (subclass; no delayed initialisation); record the pose.

    Every step is checked, so a filter stops with a one-line :class:`~linegraph.errors.DataError` naming the
    backend, the keyframe (index and time) and the likely cause instead of drifting quietly
    (docs/METHOD.md §3, "Numerical safety"):

    * every line and compass update: ``S`` positive definite
      (:func:`~linegraph.estimation.backends.kalman.kalman_update`) and the NIS
      ``nu^T S^-1 nu <= filter.max_nis`` (:func:`~linegraph.estimation.backends.kalman.check_innovation`), checked *before*
      the update is applied;
    * every predict: the heading standard deviation the odometry added since the last keyframe
      ``<= HEADING_SD_MAX`` (1 rad, :func:`~linegraph.estimation.backends.base.check_heading_growth`);
    * every keyframe: ``x`` finite, ``P``'s diagonal, pose block and landmark marginals sound
      (:func:`~linegraph.estimation.backends.kalman.checked_state`, ``O(N)``); the end of the run
      (:meth:`finish`): all of ``P`` positive definite; the UKF's square roots of the blocks it
      reads, at every step. A failure within round-off is repaired by an eigenvalue floor
      (:func:`~linegraph.estimation.backends.kalman.floor_eigenvalues`),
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
        self.map = LandmarkMap()  # every landmark's extent, front and count (its line: x, copied before use)
        self._times: list[float] = []
        self._poses: list[np.ndarray] = []
        # the naive "single" model is inconsistent by construction (its innovation is wrong by
        # pi in configurations 2-4, which is what it is kept to show), so it skips the NIS check
        self._max_nis = config.filter.max_nis if self.observation_model == "full" else np.inf
        self._heading_growth = 0.0   # heading variance the odometry added since the last keyframe

    # -- layout ---------------------------------------------------------------------------
    @property
    def landmarks(self) -> list[Landmark]:
        """Every landmark in the state, landmark ``i`` in slots :meth:`slots` ``(i)`` (ids are indices)."""
        return self.map.landmarks

    @property
    def n_absorbed(self) -> int:
        """Unmatched lines found on a mapped face (``association.absorb``; dropped, observations
        of that face, or grown into its extent, ``absorb_as``)."""
        return self.map.n_absorbed

    @property
    def n_landmarks(self) -> int:
        """Landmarks in the state, ``n = (dim x - 3) / 2``."""
        return (len(self.x) - 3) // 2

    @staticmethod
    def slots(i: int) -> np.ndarray:
        """The state indices ``[3 + 2i, 4 + 2i]`` of landmark ``i``'s ``(rho, theta)``."""
        return np.array([3 + 2 * i, 4 + 2 * i])

    def landmark_cov(self, i: int) -> np.ndarray:
        """Landmark ``i``'s marginal, the 2x2 block of ``P`` at :meth:`slots` ``(i)`` (a copy)."""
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
        """The landmark lines of the store set from the state (each its own copy)."""
        self.map.set_lines(self.x[3:3 + 2 * len(self.map)].reshape(-1, 2))

    # -- stream ---------------------------------------------------------------------------
    def predict(self, control: Control) -> None:
        """The subclass's motion step, refused when the odometry since the last keyframe would
        lose the heading (:func:`~linegraph.estimation.backends.base.check_heading_growth`).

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
        (:func:`~linegraph.estimation.backends.kalman.checked_state`)."""
        with reported_as(self.name, f"keyframe {len(self._times)} (t={scan.t:g})"):
            if scan.lines:
                self._use_lines(scan)
            self.P = checked_state(self.x, self.P)
        self._times.append(float(scan.t))
        self._poses.append(self.x[:3].copy())
        self._heading_growth = 0.0

    def _use_lines(self, scan: LineScan) -> None:
        """Step 3 of the class docstring on ``scan``'s lines: associate, absorb, update, grow
        the extents, augment."""
        self._sync_landmarks()
        pose = self.x[:3].copy()
        matches = associate(pose, self.P[:3, :3], self.landmarks, scan.lines, self.config.association,
                            landmark_cov=lambda lm: self.landmark_cov(lm.id), pose_coords="world",
                            lines=self.map.lines, extents=self.map.extents, fronts=self.map.fronts)
        matched = [(obs, j) for obs, j in zip(scan.lines, matches) if j is not None]
        new = [obs for obs, j in zip(scan.lines, matches) if j is None]
        new, on_faces = self._absorbed(pose, new)
        if self.config.association.absorb_as == "observation":
            matched += on_faces  # one more observation of the face each lies on
        for obs, j in matched:
            if self.config.robust is not None:
                obs = self._robust_observation(obs, j)
            self._update_line(obs, j)
            self._normalise()
            self._notify_line(len(self._times), j, obs, False)
        self._sync_landmarks()
        pose = self.x[:3]
        for obs, j in matched:
            self.map.observe(j, observation_endpoints_world(pose, obs))
        if self.config.association.absorb_as == "extent":
            for obs, j in on_faces:
                self.map.extend(j, observation_endpoints_world(pose, obs))
        for obs in new:
            j = self.n_landmarks
            self._augment(obs)
            self._normalise()
            self.map.add(self.x[:3], self.x[3 + 2 * j:5 + 2 * j].copy(), self.landmark_cov(j),
                         observation_endpoints_world(self.x[:3], obs))
            self._notify_line(len(self._times), j, obs, True)

    def _absorbed(self, pose, unmatched: list) -> tuple[list, list]:
        """``(new, on_faces)``: the unmatched lines on no mapped face, and the others with the
        landmark whose face each lies on (``association.absorb``; none when it is off)."""
        absorb = self.config.association.absorb
        if absorb is None or not unmatched or not self.landmarks:
            return unmatched, []
        new, on_faces = self.map.split_on_faces(pose, unmatched, absorb)
        for obs, j in on_faces:
            self._notify_absorb(len(self._times), j, obs, self.config.association.absorb_as)
        return new, on_faces

    def _after(self) -> str:
        """Where the stream stands, for an error message: the latest keyframe."""
        if not self._times:
            return "before the first keyframe"
        return f"after keyframe {len(self._times) - 1} (t={self._times[-1]:g})"

    def pose_belief(self) -> PoseBelief:
        return PoseBelief(self.x[:3].copy(), symmetrise(self.P[:3, :3]))

    def finish(self) -> Estimate:
        """The final estimate, after checking all of ``P`` once
        (:func:`~linegraph.estimation.backends.kalman.checked_state`, full)."""
        where = f"the end of the run {self._after()}"
        with reported_as(self.name, where):
            self.P = checked_state(self.x, self.P, full=True)
        return self.estimate()

    def estimate(self) -> Estimate:
        """The poses at every keyframe, the pose block of ``P`` and the landmarks observed at
        least ``min_observations`` times with their marginals."""
        self._sync_landmarks()
        lms = [reported_landmark(self.map, lm, lm.line.copy(), self.landmark_cov(lm.id), lm.endpoints.copy())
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
