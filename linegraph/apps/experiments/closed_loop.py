"""PTU-aware closed loop: policy -> PTU -> sonar -> backend -> policy (docs/METHOD.md §5, "The loop").

One run of an *active* scenario (:mod:`.active_scenario`) with one sensor configuration and one
backend is the one run loop (:func:`linegraph.apps.pipeline.run`) over an :class:`~.active_world.ActiveWorld`
(the true motion, the odometry, the PTU's motion, the sonar sampled at the pan the PTU has
reached) with an :class:`~.attention_hook.AttentionHook` (after each keyframe: the policy reads
the estimate predicted to the next sonar time and commands the PTU)::

    t = 0:    the policy reads the initial estimate, commands the PTU
    each control step: truth moves, the PTU steps towards its command, odometry accumulates
    each sonar time t_j: the sonar samples the reached pan; backend.update(lines);
              the policy reads backend.estimate() and commands the PTU for the next interval

**Sonar model.** The line sensor of :mod:`linegraph.sources.sim.line_sensor` (visible wall parts within
FoV and range, with occlusion, noisy lines in the vehicle frame) or, with ``"sonar":
"multibeam"``, a simulated MB2250 image through the frontend. Its FoV and range are the
scenario's (MB2250 at 77 deg, 4 m in the tank).

**Odometry noise model (tank).** The tank's ``0.005 m/s`` and ``0.02 deg/s`` are per-draw
*biases* (a DVL scale/offset and a gyro drift) plus white noise of the same size: white noise
alone at 10 Hz integrates to millimetres in a few minutes, while the thesis's dead-reckoning
error is ~0.3 m, which a 0.02 deg/s heading drift over ~6 minutes produces. The backend is told
``Q = diag(reported_sigma^2)`` per sample, inflated so that ``sqrt(T/dt) dt reported ~ T bias``
over a sonar interval (a white-noise model cannot represent a bias; inflating is the standard
remedy). Scenarios without an ``active.odometry`` block use the base scenario's white noise.

A run returns a :class:`LoopResult`: the online pose after every sonar update against the
truth at that time, the pans commanded and reached, and the lines of every frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from linegraph.attention.director import make_pointing_policy
from linegraph.attention.policies import Forward, Policy, Sweep
from linegraph.attention.ptu import PanTiltUnit
from linegraph.estimation.backends import AssociationConfig, BackendConfig, make_backend
from linegraph.errors import ConfigError
from linegraph.apps.experiments.active_scenario import ActiveScenario, load_active
from linegraph.apps.experiments.active_world import ActiveWorld
from linegraph.apps.experiments.association_audit import AssociationAudit
from linegraph.apps.experiments.attention_hook import AttentionHook
from linegraph.apps.pipeline import run

#: Configurations of the experiments: dead reckoning, the thesis's five, and the new one.
CONFIGS = ("DR", "P1", "P2", "P3", "A1", "A2", "IG")
#: Every configuration name :func:`make_config_policy` knows (``FWD``: passive forward-looking;
#: ``OMNI``: a reference, not a policy -- the same sonar with a 360-deg field of view, so it sees
#: every wall in range each frame: the floor no pointing policy can go below).
ALL_CONFIGS = CONFIGS + ("FWD", "OMNI")


@dataclass
class LoopResult:
    """One closed-loop run. Arrays are per sonar frame (J,) unless stated."""

    config: str
    backend: str
    seed: int
    times: np.ndarray
    est_poses: np.ndarray  # (J, 3) online estimate right after each update
    true_poses: np.ndarray  # (J, 3)
    pans_reached: np.ndarray  # what the sonar sampled
    pans_commanded: np.ndarray  # command issued at the end of each frame, for the next one
    n_lines: np.ndarray
    wall_ids: list = field(default_factory=list)  # true wall index of each line, per frame
    n_walls: int = 0
    #: :meth:`~.association_audit.AssociationAudit.summary` of the run (empty for DR)
    associations: dict = field(default_factory=dict)
    #: (keyframe, wall, landmark origin wall) of each wrong association
    wrong_associations: list = field(default_factory=list)

    @property
    def xy_errors(self) -> np.ndarray:
        return np.hypot(*(self.est_poses[:, :2] - self.true_poses[:, :2]).T)

    @property
    def frames_with_lines(self) -> float:
        """Fraction of sonar frames that gave at least one line."""
        return float(np.mean(self.n_lines > 0)) if len(self.n_lines) else 0.0

    def summary(self) -> dict:
        e = self.xy_errors
        return {"config": self.config, "backend": self.backend, "seed": int(self.seed),
                "mean": float(e.mean()), "std": float(e.std()), "max": float(e.max()),
                "final": float(e[-1]), "rmse": float(np.sqrt(np.mean(e ** 2))),
                "frames_with_lines": self.frames_with_lines, "frames": int(len(e)),
                "sightings": self.sightings().tolist(), "associations": dict(self.associations)}

    def sightings(self) -> np.ndarray:
        """How many frames saw each wall (landmark sightings, docs/METHOD.md §6)."""
        ids = np.concatenate([np.unique(np.asarray(w, dtype=int)) for w in self.wall_ids] + [np.zeros(0, int)])
        return np.bincount(ids[ids >= 0], minlength=self.n_walls)  # -1: a line of no wall (clutter)



def make_config_policy(config: str, asc: ActiveScenario, **overrides) -> Optional[Policy]:
    """The policy object of a configuration name (``None`` for ``DR``): the library's
    :func:`~linegraph.attention.director.make_pointing_policy` with the scenario's sonar, PTU
    and attention parameters."""
    if config == "DR":
        return None
    if config == "OMNI":
        return Forward()
    if config not in ALL_CONFIGS:
        raise ConfigError(f"unknown configuration {config!r}; choose from {', '.join(ALL_CONFIGS)}")
    params = asc.attention_params()
    params.update(overrides)
    if config not in ("A1", "A2", "IG"):
        params = {"fov": params["fov"], "max_range": params["max_range"]}
    sensor = asc.base.sensor
    return make_pointing_policy(config, period=asc.base.sensor_period, pan_rate=asc.ptu.pan_rate,
                                resolution=asc.ptu.resolution, R=sensor.R, min_length=sensor.min_length, **params)


def loop_backend_config(asc: ActiveScenario, backend_config: Optional[BackendConfig] = None) -> BackendConfig:
    """``backend_config`` (default :class:`BackendConfig`) with the scenario's prior and association gate."""
    base = backend_config or BackendConfig()
    return replace(base, initial_sigma=asc.initial_sigma, association=AssociationConfig(**asc.association))


def _loop_backend(asc: ActiveScenario, config: str, backend: str, backend_config: Optional[BackendConfig]):
    """The run's backend: dead reckoning for ``DR``; the scenario's prior and association gate."""
    cfg = loop_backend_config(asc, backend_config)
    return make_backend("dr" if config == "DR" else backend, cfg, tuple(asc.base.start))


def run_closed_loop(asc: ActiveScenario, config: str, backend: str = "ukf", seed: int = 0,
                    policy: Optional[Policy] = None, lookahead: bool = True,
                    backend_config: Optional[BackendConfig] = None, odometry_period: Optional[float] = None,
                    **policy_overrides) -> LoopResult:
    """Fly ``asc`` once with sensor configuration ``config`` and ``backend``; see the module docstring.

    ``config`` ``"DR"`` runs the dead-reckoning backend with the sonar unused. ``policy``
    overrides the configuration's default policy object (for sweeps of its parameters);
    ``lookahead``: see :class:`~.attention_hook.AttentionHook`. ``backend_config`` (default
    :class:`BackendConfig`) gets the scenario's prior and association gate.
    ``odometry_period`` (default: the scenario's ``active.odometry_period``, else ``dt``): the
    backend gets one control per period (:class:`~.active_world.ActiveWorld`); the truth is
    still integrated every ``dt``.
    """
    if config == "OMNI":
        asc = replace(asc, base=replace(asc.base, sensor=replace(asc.base.sensor, fov=2 * np.pi)))
    if policy is None:
        policy = make_config_policy(config, asc, **policy_overrides)
    if policy is not None:
        policy.reset()
    be = _loop_backend(asc, config, backend, backend_config)
    continuous = isinstance(policy, Sweep)  # P3 runs on its own clock, not the sonar's
    world = ActiveWorld(asc, seed, PanTiltUnit(asc.ptu, pan=0.0), sensing=policy is not None,
                        pan_schedule=policy.pan_at if continuous else None, odometry_period=odometry_period)
    hook = AttentionHook(policy, world, lookahead, continuous)
    audit = AssociationAudit(asc.base.map.segments, world.wall_of)
    be.add_observer(audit)
    result = run(be, world.events(), hooks=[hook])
    return LoopResult(config, be.name, int(seed), np.asarray(world.times), result.online_poses,
                      np.asarray(world.true_poses).reshape(-1, 3), np.asarray(world.pans_reached),
                      np.asarray(hook.pans_commanded), np.asarray(world.n_lines, dtype=int), world.wall_ids,
                      len(asc.base.map.segments), audit.summary(), audit.events)


def loop_task(scenario: str, config: str, backend: str, seed: int, overrides: Optional[dict] = None,
              sonar: Optional[str] = None) -> dict:
    """One run as a picklable task for :func:`linegraph.apps.experiments._parallel.run_tasks`.

    ``overrides`` go to the configuration's policy (e.g. ``grid_spacing``, ``alpha_a``);
    ``sonar`` replaces the scenario's sonar model (``"lines"`` or ``"multibeam"``);
    the result is :meth:`LoopResult.summary` plus the per-frame errors.
    """
    asc = load_active(scenario)
    if sonar is not None:
        asc = replace(asc, sonar=sonar)
    r = run_closed_loop(asc, config, backend, int(seed), **(overrides or {}))
    out = r.summary()
    out["errors"] = np.round(r.xy_errors, 6).tolist()
    return out


def aggregate(summaries: list[dict]) -> dict:
    """Statistics over draws of one configuration.

    ``mean``: mean over draws of each run's mean XY error (equal to the mean over all frames,
    every run having the same frames); ``std``: standard deviation over draws of the run means
    (the spread a reader of one run sees); ``max``: the largest error of any frame of any draw;
    ``frames_with_lines``: the mean fraction of sonar frames with at least one line;
    ``error_by_tenth``: the mean XY error over draws in each tenth of the run (frames split
    into ten consecutive blocks) -- whether the error grows, or is set early and stays;
    ``associations``: the mean per run of each association count (:mod:`.association_audit`).
    """
    if not summaries:
        raise ConfigError("no runs to aggregate")
    means = np.array([s["mean"] for s in summaries])
    errs = np.concatenate([np.asarray(s["errors"]) for s in summaries])
    sight = np.array([s["sightings"] for s in summaries], dtype=float)
    return {"mean": float(means.mean()), "std": float(means.std()), "max": float(errs.max()),
            "rmse": float(np.sqrt(np.mean(errs ** 2))), "std_frames": float(errs.std()),
            "mean_of_run_max": float(np.mean([s["max"] for s in summaries])),
            "frames_with_lines": float(np.mean([s["frames_with_lines"] for s in summaries])),
            "sightings_per_wall": sight.mean(axis=0).round(2).tolist() if sight.size else [],
            "error_by_tenth": np.mean([[float(np.mean(b)) if len(b) else float("nan")
                                        for b in np.array_split(np.asarray(s["errors"]), 10)] for s in summaries],
                                      axis=0).round(5).tolist(),
            "associations": _mean_counts([s.get("associations", {}) for s in summaries]),
            "runs": len(summaries), "run_means": means.round(6).tolist()}


def _mean_counts(counts: list[dict]) -> dict:
    """Mean over runs of each key of the per-run count dictionaries (keys of the first run)."""
    keys = counts[0].keys() if counts else ()
    return {k: round(float(np.mean([c.get(k, 0) for c in counts])), 2) for k in keys}
