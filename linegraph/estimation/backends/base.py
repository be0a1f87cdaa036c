"""The one interface every backend implements (dead reckoning, iSAM2, batch, EKF, UKF).

A backend consumes the stream of :mod:`linegraph.stream` in time order:

1. :meth:`Backend.predict` for each odometry sample (body velocities over ``dt``),
2. :meth:`Backend.heading` for each compass sample,
3. :meth:`Backend.update` for each sonar frame: a keyframe, with its lines (maybe none),

and after any call exposes :meth:`Backend.pose_belief` (the latest keyframe pose and its
covariance, cheap) and :meth:`Backend.estimate` (poses at every keyframe and the map), and
:meth:`Backend.pose_landmark_covariance` (the joint covariance of that pose and chosen landmarks).
:meth:`Backend.finish` ends the run (batch solves there) and returns the final estimate.
Callers that want to see inside a run register a :class:`BackendObserver`; nothing outside a
backend touches its private state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import ClassVar, Optional, Sequence

import numpy as np

from linegraph.estimation.backends.config import BackendConfig
from linegraph.errors import DataError, one_line
from linegraph.stream import Control, Estimate, Heading, LineObservation, LineScan


@dataclass(frozen=True)
class PoseBelief:
    """The latest keyframe pose ``(x, y, psi)`` in W and its 3x3 covariance in world
    ``(x, y, psi)`` coordinates (whatever coordinates the backend keeps internally)."""

    pose: np.ndarray
    cov: np.ndarray


class BackendObserver:
    """Receives what a backend decides during a run; every method is a no-op by default.

    ``on_line(k, landmark_id, observation, new)`` is called whenever an observation made at
    keyframe ``k`` starts constraining landmark ``landmark_id`` (``new``: it created it);
    ``on_merge(kept, retired)`` when landmark ``retired`` is merged into ``kept``
    (:mod:`linegraph.estimation.backends.merging`): the estimate then reports ``kept`` only;
    ``on_absorb(k, landmark_id, observation, use)`` when an unmatched observation of keyframe
    ``k`` is found on the mapped face of ``landmark_id`` (``association.absorb``) and is put to
    ``use`` (``association.absorb_as``: "drop", "observation" -- ``on_line`` follows -- or "extent").
    """

    def on_line(self, k: int, landmark_id: int, observation: LineObservation, new: bool) -> None:
        """An observation became a constraint on a landmark."""

    def on_merge(self, kept: int, retired: int) -> None:
        """Two landmarks became one."""

    def on_absorb(self, k: int, landmark_id: int, observation: LineObservation, use: str) -> None:
        """An unmatched observation was found on a mapped face."""


class Backend(ABC):
    """Base class: subclasses implement the stream methods, :meth:`pose_belief` and :meth:`estimate`."""

    name: ClassVar[str] = "base"

    def __init__(self, config: BackendConfig = BackendConfig(), initial_pose: Sequence[float] = (0.0, 0.0, 0.0)):
        pose = np.asarray(initial_pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise DataError(f"initial_pose must be three finite values (x, y, psi), got {list(np.ravel(pose))}")
        self.config = config
        self.initial_pose = pose
        self._observers: list[BackendObserver] = []

    @classmethod
    def load_solver(cls) -> None:
        """Import what the backend solves with, ahead of the run (default: nothing to load). An
        online caller does it at start-up, so the first keyframe does not pay it (GTSAM's import
        is 0.7 s, seven frames of a 10-Hz sonar)."""

    def add_observer(self, observer: BackendObserver) -> None:
        """Register ``observer`` for the rest of the run."""
        self._observers.append(observer)

    def _notify_line(self, k: int, landmark_id: int, observation: LineObservation, new: bool) -> None:
        for obs in self._observers:
            obs.on_line(k, landmark_id, observation, new)

    def _notify_merge(self, kept: int, retired: int) -> None:
        for obs in self._observers:
            obs.on_merge(kept, retired)

    def _notify_absorb(self, k: int, landmark_id: int, observation: LineObservation, use: str) -> None:
        for obs in self._observers:
            obs.on_absorb(k, landmark_id, observation, use)

    @abstractmethod
    def predict(self, control: Control) -> None:
        """Integrate one odometry sample."""

    def heading(self, heading: Heading) -> None:
        """Use one compass sample (default: ignored)."""

    @abstractmethod
    def update(self, scan: LineScan) -> None:
        """Create a keyframe at ``scan.t`` and use its lines."""

    @abstractmethod
    def pose_belief(self) -> PoseBelief:
        """The latest keyframe pose and its covariance (cheap: no optimisation, no map)."""

    @abstractmethod
    def estimate(self) -> Estimate:
        """The current estimate (no optimisation is run by this call)."""

    def finish(self) -> Estimate:
        """End of the stream; returns the final estimate."""
        return self.estimate()

    @abstractmethod
    def pose_landmark_covariance(self, landmark_ids: Sequence[int]) -> Optional[np.ndarray]:
        """The joint covariance of the latest keyframe pose and the landmarks ``landmark_ids``, in W.

        ``landmark_ids`` are the ``id`` s (:class:`~linegraph.stream.Landmark`) of :meth:`estimate`'s
        landmarks, each at most once, in any order. The result is ``(3 + 2N)``-square over
        ``(x, y, psi, rho_1, theta_1, ..., rho_N, theta_N)``: the pose first, then each landmark's
        line in the order given, all in world coordinates -- so its ``[:3, :3]`` block is
        ``estimate().pose_cov`` and its ``[3+2i:5+2i, 3+2i:5+2i]`` block the ``cov`` of landmark
        ``landmark_ids[i]`` there, and the off-diagonal blocks are the pose-landmark and
        landmark-landmark correlations the marginals leave out. ``None`` when the backend has no
        joint covariance to give at this point of the run (batch between its solves); an id the
        estimate does not report is a :class:`DataError` naming it (:func:`checked_landmark_ids`).
        Reading it changes nothing in the run."""


def checked_landmark_ids(backend: str, landmark_ids: Sequence[int], known) -> list[int]:
    """``landmark_ids`` as a list of ints, each one for which ``known(j)`` holds and none twice;
    otherwise a :class:`DataError` naming ``backend`` and the id (the check of
    :meth:`Backend.pose_landmark_covariance`)."""
    ids: list[int] = []
    seen: set[int] = set()
    for j in landmark_ids:
        if isinstance(j, (bool, np.bool_)) or not isinstance(j, (int, np.integer)):
            raise DataError(f"{backend}: pose_landmark_covariance takes landmark ids (ints), got {j!r}")
        j = int(j)
        if not known(j):
            raise DataError(f"{backend}: pose_landmark_covariance: no landmark {j} in the estimate "
                            "(give the ids of estimate().landmarks)")
        if j in seen:
            raise DataError(f"{backend}: pose_landmark_covariance: landmark {j} given twice")
        seen.add(j)
        ids.append(j)
    return ids


def initial_covariance(config: BackendConfig) -> np.ndarray:
    """``diag(initial_sigma^2)``: the prior covariance of the first pose."""
    return np.diag(np.square(np.asarray(config.initial_sigma, dtype=float)))


#: the largest heading standard deviation (rad) the odometry between two keyframes may add
#: (sqrt of the integrated ``T^2 var(omega)``) before a line backend refuses it as a gap in the
#: odometry. Beyond it a Gaussian no longer describes the heading for the models that use it
#: (the UKF's sigma points sit sqrt(3) of it out, +-99 deg; the EKF's linearised rotation is off
#: by ~sigma^2/2 = 50 %; +-2 sigma spans 230 deg against a 30 deg association pre-gate).
#: Measured without the check, on the loop scenario with a gap in the odometry: adding 1.0 rad,
#: EKF, UKF, iSAM2 and batch agree within 0.3 m; adding 1.5 rad, the UKF ends 10 m from where
#: the other three agree; adding 2 rad, iSAM2 becomes singular. Valid runs add <= 0.025 rad a
#: keyframe (marina, loop). The prior and compass are not counted: a wide prior on psi that a
#: compass then fixes is a valid start.
HEADING_SD_MAX = 1.0


def check_heading_growth(var_added: float) -> None:
    """:class:`DataError` when the heading variance ``var_added`` that the odometry added since
    the last keyframe exceeds ``HEADING_SD_MAX^2``."""
    if not var_added <= HEADING_SD_MAX ** 2:
        raise DataError(f"the odometry since the last keyframe adds a heading standard deviation of "
                        f"{np.sqrt(abs(var_added)):.4g} rad (> {HEADING_SD_MAX:g} rad): the heading is lost for the "
                        "line models; a gap in the odometry (a control held for a very long dt)?")


#: what can go wrong inside a backend step and becomes a :class:`DataError` naming the step
STEP_ERRORS = (DataError, np.linalg.LinAlgError, FloatingPointError)


def step_error(backend: str, where: str, exc: BaseException) -> DataError:
    """One one-line :class:`DataError` ``"<backend>: <where>: <cause>"`` for ``exc`` (one of
    :data:`STEP_ERRORS`)."""
    if isinstance(exc, np.linalg.LinAlgError):
        cause = f"a matrix factorisation failed ({one_line(exc, 300)}); look for degenerate covariances in the input"
    elif isinstance(exc, FloatingPointError):
        cause = f"floating-point {one_line(exc, 300)}; look for absurd values or covariances in the input"
    else:
        cause = one_line(exc, 300)
    return DataError(f"{backend}: {where}: {cause}")


@contextmanager
def reported_as(backend: str, where: str) -> Iterator[None]:
    """Run one backend step with floating-point overflow and invalid operations raised, not
    warned (``np.errstate(over="raise", invalid="raise")``: from finite input no value can
    then turn non-finite quietly), and re-raise whatever of :data:`STEP_ERRORS` goes wrong as
    :func:`step_error` -- so that no step returns garbage quietly. (Hot paths that run at the
    odometry rate use the same two pieces inline, to build ``where`` only on failure.)"""
    try:
        with np.errstate(over="raise", invalid="raise"):
            yield
    except STEP_ERRORS as exc:
        raise step_error(backend, where, exc) from exc


