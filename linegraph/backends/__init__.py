"""Estimators behind one interface: :func:`make_backend` by name (``dr``, ``isam2``, ``batch``, ``ekf``, ``ukf``)."""

from linegraph.backends.base import BACKEND_NAMES, Backend, BackendConfig, make_backend

__all__ = ["BACKEND_NAMES", "Backend", "BackendConfig", "make_backend"]
