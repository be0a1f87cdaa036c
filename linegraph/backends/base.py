"""The one interface every backend implements (dead reckoning, iSAM2, batch, EKF, UKF).

A backend consumes the stream of :mod:`linegraph.stream` in time order:

1. :meth:`Backend.predict` for each odometry sample (body velocities over ``dt``),
2. :meth:`Backend.heading` for each compass sample,
3. :meth:`Backend.update` for each sonar frame: a keyframe, with its lines (maybe none),

and after any call exposes :meth:`Backend.pose_belief` (the latest keyframe pose and its
covariance, cheap) and :meth:`Backend.estimate` (poses at every keyframe and the map).
:meth:`Backend.finish` ends the run (batch solves there) and returns the final estimate.
Callers that want to see inside a run register a :class:`BackendObserver`; nothing outside a
backend touches its private state.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np

from linegraph.backends.config import BackendConfig
from linegraph.errors import DataError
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
    keyframe ``k`` starts constraining landmark ``landmark_id`` (``new``: it created it).
    """

    def on_line(self, k: int, landmark_id: int, observation: LineObservation, new: bool) -> None:
        """An observation became a constraint on a landmark."""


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

    def add_observer(self, observer: BackendObserver) -> None:
        """Register ``observer`` for the rest of the run."""
        self._observers.append(observer)

    def _notify_line(self, k: int, landmark_id: int, observation: LineObservation, new: bool) -> None:
        for obs in self._observers:
            obs.on_line(k, landmark_id, observation, new)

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


def initial_covariance(config: BackendConfig) -> np.ndarray:
    """``diag(initial_sigma^2)``: the prior covariance of the first pose."""
    return np.diag(np.square(np.asarray(config.initial_sigma, dtype=float)))
