"""The one small interface every backend implements (dead reckoning, iSAM2, batch, EKF, UKF).

A backend consumes the stream of :mod:`linegraph.stream` in time order:

1. :meth:`Backend.predict` for each odometry sample (body velocities over ``dt``),
2. :meth:`Backend.heading` for each compass sample,
3. :meth:`Backend.update` for each sonar frame: a keyframe, with its lines (maybe none),

and exposes :meth:`Backend.estimate` after any call (poses at keyframes, landmarks).
:meth:`Backend.finish` ends the run (batch solves there) and returns the final estimate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar, Optional, Sequence

import numpy as np

from linegraph.backends.association import AssociationConfig
from linegraph.stream import Control, Estimate, Heading, LineScan


@dataclass(frozen=True)
class BackendConfig:
    """Settings shared by all backends; each field has a default that works in simulation.

    ``initial_pose`` is the first pose in W (the map frame is the first pose, so zeros) with
    ``initial_sigma`` its per-axis standard deviation ``(x, y, psi)``.
    """

    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_sigma: tuple[float, float, float] = (1e-2, 1e-2, 1e-2)
    association: AssociationConfig = field(default_factory=AssociationConfig)
    #: "huber", "cauchy" or None: robust kernel on line observations (factor graphs: on the
    #: line factors; EKF/UKF: one reweighting of R per update)
    robust: Optional[str] = None
    #: use compass headings when the stream has them
    use_heading: bool = True
    #: minimum number of observations before a landmark is reported in the map
    min_observations: int = 1
    #: factor graphs: a line starts a landmark only once this many observations (in
    #: different keyframes or the same one) associate with it; until then it is tentative
    #: and constrains nothing, so one-off clutter never enters the graph. 1 = at once.
    confirm_observations: int = 1
    #: keyframes a tentative landmark survives without a new observation
    tentative_lifetime: int = 5
    #: factor graphs: estimate an odometry (DVL) scale factor ``s ~ N(1, sigma^2)`` jointly
    #: with the map when set; ``None`` trusts the odometry's scale
    odometry_scale_sigma: Optional[float] = None


class Backend(ABC):
    """Base class: subclasses implement the four stream methods."""

    name: ClassVar[str] = "base"

    def __init__(self, config: BackendConfig = BackendConfig()):
        self.config = config

    @abstractmethod
    def predict(self, control: Control) -> None:
        """Integrate one odometry sample."""

    def heading(self, heading: Heading) -> None:
        """Use one compass sample (default: ignored)."""

    @abstractmethod
    def update(self, scan: LineScan) -> None:
        """Create a keyframe at ``scan.t`` and use its lines."""

    @abstractmethod
    def estimate(self) -> Estimate:
        """The current estimate (cheap: no optimisation is run by this call)."""

    def finish(self) -> Estimate:
        """End of the stream; returns the final estimate."""
        return self.estimate()


def initial_covariance(config: BackendConfig) -> np.ndarray:
    return np.diag(np.square(np.asarray(config.initial_sigma, dtype=float)))


def make_backend(name: str, config: BackendConfig = BackendConfig(), **kwargs) -> Backend:
    """Backend by name: ``dr``, ``isam2``, ``batch``, ``ekf``, ``ukf``."""
    from importlib import import_module

    registry = {
        "dr": ("linegraph.backends.dead_reckoning", "DeadReckoning"),
        "isam2": ("linegraph.backends.graph", "ISAM2Backend"),
        "batch": ("linegraph.backends.graph", "BatchBackend"),
        "ekf": ("linegraph.backends.ekf", "EKFSlam"),
        "ukf": ("linegraph.backends.ukf", "UKFSlam"),
    }
    if name not in registry:
        from linegraph.errors import ConfigError

        raise ConfigError(f"unknown backend {name!r}; choose from {', '.join(registry)}")
    module, cls = registry[name]
    try:
        backend_cls = getattr(import_module(module), cls)
    except ModuleNotFoundError as exc:
        from linegraph.errors import ConfigError

        raise ConfigError(f"backend {name!r} is not available in this version") from exc
    return backend_cls(config, **kwargs)


BACKEND_NAMES: Sequence[str] = ("dr", "isam2", "batch", "ekf", "ukf")
