"""Estimators behind one interface (:class:`Backend`), made by name with :func:`make_backend`.

``dr`` (dead reckoning), ``isam2`` and ``batch`` (factor graphs), ``ekf`` and ``ukf`` (filters);
settings in :class:`BackendConfig` (shared fields plus a ``graph`` and a ``filter`` section).
"""

from linegraph.estimation.backends.base import Backend, BackendObserver, PoseBelief
from linegraph.estimation.backends.config import AssociationConfig, BackendConfig, FilterConfig, GraphConfig
from linegraph.estimation.backends.registry import BACKEND_NAMES, backend_class, make_backend

__all__ = ["AssociationConfig", "BACKEND_NAMES", "Backend", "BackendConfig", "BackendObserver", "FilterConfig",
           "GraphConfig", "PoseBelief", "backend_class", "make_backend"]
