"""Active scenarios: a simulated scenario plus what the closed attention loop adds (odometry
bias, pan-tilt unit, attention settings, the sonar model); see :mod:`linegraph.apps.experiments.closed_loop`.

The scenario file is a :mod:`linegraph.sources.sim.scenario` file plus an ``"active"`` block::

    "active": {
      "odometry": {"bias_sigma": [m/s, m/s, deg/s], "white_sigma": [...], "reported_sigma": [...]},
      "ptu": {"pan_rate_deg": 30, "resolution_deg": 2},
      "attention": {"max_range": 4.0, "grid_spacing": 0.5, ...},   # salience_maps keywords
      "initial_sigma": [m, m, rad],
      "odometry_period": s,                                        # backend odometry rate
      "association": {"max_gap": m, "alpha": p},                   # data-association gate
      "sonar": "lines" | "multibeam",
      "waypoints": [...]                                           # documentation only
    }
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from linegraph.attention.ptu import PTUConfig
from linegraph.errors import ConfigError
from linegraph.sources.sim.scenario import Scenario, scenario_from_map
from linegraph.sources.sim.world import load_map

#: Sonar models of the loop: the line-space sensor, or the full image chain.
SONARS = ("lines", "multibeam")


@dataclass(frozen=True)
class OdometryNoise:
    """Per-axis standard deviations ``(v_x m/s, v_y m/s, omega rad/s)``; see the module docstring."""

    bias_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    white_sigma: tuple[float, float, float] = (0.05, 0.05, np.deg2rad(1.0))
    reported_sigma: tuple[float, float, float] = (0.05, 0.05, np.deg2rad(1.0))

    @property
    def Q(self) -> np.ndarray:
        return np.diag(np.square(self.reported_sigma))


@dataclass(frozen=True)
class ActiveScenario:
    """A simulated scenario (:class:`~linegraph.sources.sim.scenario.Scenario`) with what the loop adds."""

    base: Scenario
    odometry: OdometryNoise
    ptu: PTUConfig = PTUConfig()
    attention: dict = field(default_factory=dict)
    initial_sigma: tuple[float, float, float] = (1e-3, 1e-3, 1e-3)
    odometry_period: Optional[float] = None
    #: keywords of :class:`~linegraph.estimation.backends.association.AssociationConfig` (e.g. ``max_gap``)
    association: dict = field(default_factory=dict)
    #: the sonar in the loop: ``"lines"`` (line sensor) or ``"multibeam"`` (image chain)
    sonar: str = "lines"

    def __post_init__(self) -> None:
        if self.sonar not in SONARS:
            raise ConfigError(f"sonar must be one of {', '.join(SONARS)}, got {self.sonar!r}")

    @property
    def name(self) -> str:
        return self.base.map.name

    def attention_params(self) -> dict:
        """Keywords for the attentive policies: the sonar's FoV, the attention range, extras."""
        p = {"fov": float(self.base.sensor.fov), "max_range": float(self.base.sensor.max_range)}
        p.update(self.attention)
        return p


def _deg3(v, default) -> tuple[float, float, float]:
    if v is None:
        return default
    v = [float(a) for a in v]
    if len(v) != 3 or not np.all(np.isfinite(v)) or min(v) < 0:
        raise ConfigError(f"odometry sigmas must be three finite values >= 0 (m/s, m/s, deg/s), got {v}")
    return (v[0], v[1], np.deg2rad(v[2]))


def load_active(name_or_path: str | Path) -> ActiveScenario:
    """An active scenario by name (``tank_I``, ``attention_A``, ...) or JSON path."""
    m = load_map(name_or_path)
    sc = scenario_from_map(m)
    a = m.extra.get("active", {})
    o = a.get("odometry", {})
    white = _deg3(o.get("white_sigma"), tuple(sc.sigma_u))
    odo = OdometryNoise(_deg3(o.get("bias_sigma"), (0.0, 0.0, 0.0)), white, _deg3(o.get("reported_sigma"), white))
    p = a.get("ptu", {})
    ptu = PTUConfig(pan_rate=np.deg2rad(float(p.get("pan_rate_deg", 30.0))),
                    resolution=np.deg2rad(float(p.get("resolution_deg", 2.0))))
    init = a.get("initial_sigma", [1e-3, 1e-3, 1e-3])
    op = a.get("odometry_period")
    return ActiveScenario(sc, odo, ptu, dict(a.get("attention", {})), tuple(float(v) for v in init),
                          None if op is None else float(op), dict(a.get("association", {})),
                          str(a.get("sonar", "lines")))


def odometry_draws(asc: ActiveScenario, seed: int, n: int) -> np.ndarray:
    """``(n, 3)`` additive odometry errors of draw ``seed``: bias plus white noise (policy-free)."""
    rng = np.random.default_rng([int(seed), 0])
    bias = rng.normal(0.0, 1.0, 3) * np.asarray(asc.odometry.bias_sigma)
    white = rng.normal(0.0, 1.0, (n, 3)) * np.asarray(asc.odometry.white_sigma)
    return bias[None, :] + white
