"""Backends by name: :func:`make_backend` (``dr``, ``isam2``, ``batch``, ``ekf``, ``ukf``)."""

from __future__ import annotations

from typing import Optional, Sequence

from linegraph.estimation.backends.base import Backend
from linegraph.estimation.backends.config import BackendConfig
from linegraph.estimation.backends.dead_reckoning import DeadReckoning
from linegraph.estimation.backends.ekf import EKFSlam
from linegraph.estimation.backends.graph import BatchBackend, ISAM2Backend
from linegraph.estimation.backends.ukf import UKFSlam
from linegraph.errors import ConfigError

BACKENDS: dict[str, type[Backend]] = {"dr": DeadReckoning, "isam2": ISAM2Backend, "batch": BatchBackend,
                                      "ekf": EKFSlam, "ukf": UKFSlam}
BACKEND_NAMES: Sequence[str] = tuple(BACKENDS)
#: the family of each line-landmark backend, as BackendConfig's sections name them (dead
#: reckoning uses no lines, so it has none)
BACKEND_FAMILIES: dict[str, Optional[str]] = {"dr": None, "isam2": "graph", "batch": "graph",
                                              "ekf": "filter", "ukf": "filter"}


def backend_class(name: str) -> type[Backend]:
    """The backend class called ``name`` (a :class:`ConfigError` naming the choices otherwise)."""
    if name not in BACKENDS:
        raise ConfigError(f"unknown backend {name!r}; choose from {', '.join(BACKENDS)}")
    return BACKENDS[name]


def make_backend(name: str, config: BackendConfig = BackendConfig(),
                 initial_pose: Sequence[float] = (0.0, 0.0, 0.0)) -> Backend:
    """Backend ``name`` with ``config``, its first keyframe at ``initial_pose`` ``(x, y, psi)`` in W."""
    cls = backend_class(name)
    if not isinstance(config, BackendConfig):
        raise ConfigError(f"make_backend takes a BackendConfig, not {type(config).__name__}")
    return cls(config, initial_pose)
