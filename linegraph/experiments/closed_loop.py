"""PTU-aware closed loop: policy -> PTU -> sonar -> backend -> policy (SPEC section 5, "The loop").

One run of an *active* scenario with one sensor configuration and one backend::

    t = 0:    policy reads the initial estimate, commands the PTU
    each control step k (period dt):
              truth  x_k = f(x_{k-1}, u_k)                 (exact arc, SPEC section 1)
              PTU    steps dt towards its command           (rate limit, 2-deg steps)
              backend.predict(u_k + noise_k)
              P3 only: the sweep is re-commanded on its own clock (unsynchronised)
    each sonar time t_j (period T):
              the sonar samples the pan the PTU has *reached*   (observe_lines(pan=ptu.pan))
              backend.update(lines)
              policy reads backend.estimate(), predicted to t_{j+1} with the planned controls,
              and commands the PTU, which moves during the next interval

**Sonar model.** The line sensor of :mod:`linegraph.sim.line_sensor` (visible wall parts within
FoV and range, with occlusion, noisy lines in the vehicle frame): the thesis's attention
experiments work in line space (line noise 2 cm, 1 deg), so the image frontend is not in the
loop. Its FoV and range are the scenario's (MB2250 at 77 deg, 4 m in the tank).

**Same noise for every configuration.** All randomness comes from generators seeded by the
draw number only, never by the policy:

* odometry ``u_meas = u + b + w_k``: a per-draw bias ``b ~ N(0, diag(bias_sigma^2))`` and white
  noise ``w_k ~ N(0, diag(white_sigma^2))``, drawn up front from ``default_rng([seed, 0])``;
* the lines of sonar frame ``j`` from ``default_rng([seed, 1, j])``: frame ``j``'s noise stream
  does not depend on how many lines earlier frames saw (which the policy does change).

**Odometry noise model (tank).** The tank's ``0.005 m/s`` and ``0.02 deg/s`` are per-draw
*biases* (a DVL scale/offset and a gyro drift) plus white noise of the same size: white noise
alone at 10 Hz integrates to millimetres in a few minutes, while the thesis's dead-reckoning
error is ~0.3 m, which a 0.02 deg/s heading drift over ~6 minutes produces. The backend is told
``Q = diag(reported_sigma^2)`` per sample, inflated so that ``sqrt(T/dt) dt reported ~ T bias``
over a sonar interval (a white-noise model cannot represent a bias; inflating is the standard
remedy). Scenarios without an ``active.odometry`` block use the base scenario's white noise.

The scenario file is a :mod:`linegraph.sim.scenario` file plus an ``"active"`` block::

    "active": {
      "odometry": {"bias_sigma": [m/s, m/s, deg/s], "white_sigma": [...], "reported_sigma": [...]},
      "ptu": {"pan_rate_deg": 30, "resolution_deg": 2},
      "attention": {"max_range": 4.0, "grid_spacing": 0.5, ...},   # salience_maps keywords
      "initial_sigma": [m, m, rad],
      "odometry_period": s,                                        # backend odometry rate
      "association": {"max_gap": m, "alpha": p},                   # data-association gate
      "waypoints": [...]                                           # documentation only
    }

A run returns a :class:`LoopResult`: the online pose after every sonar update against the
truth at that time, the pans commanded and reached, and the lines of every frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from linegraph.attention.policies import Policy, Sweep, make_policy
from linegraph.attention.ptu import PanTiltUnit, PTUConfig
from linegraph.errors import ConfigError
from linegraph.geometry import wrap_angle

#: Configurations of the experiments: dead reckoning, the thesis's five, and the new one.
CONFIGS = ("DR", "P1", "P2", "P3", "A1", "A2", "IG")
#: Every configuration name :func:`make_config_policy` knows (``FWD``: passive forward-looking;
#: ``OMNI``: a reference, not a policy -- the same sonar with a 360-deg field of view, so it sees
#: every wall in range each frame: the floor no pointing policy can go below).
ALL_CONFIGS = CONFIGS + ("FWD", "OMNI")
#: Sonar models of the loop: the line-space sensor, or the full image chain (frontend issue).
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
    """A simulated scenario (:class:`~linegraph.sim.scenario.Scenario`) with what the loop adds."""

    base: Any  # linegraph.sim.scenario.Scenario (imported lazily: no import-time work)
    odometry: OdometryNoise
    ptu: PTUConfig = PTUConfig()
    attention: dict = field(default_factory=dict)
    initial_sigma: tuple[float, float, float] = (1e-3, 1e-3, 1e-3)
    odometry_period: Optional[float] = None
    #: keywords of :class:`~linegraph.backends.association.AssociationConfig` (e.g. ``max_gap``)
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
    from linegraph.sim.scenario import scenario_from_map
    from linegraph.sim.world import load_map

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
                "sightings": self.sightings().tolist()}

    def sightings(self) -> np.ndarray:
        """How many frames saw each wall (landmark sightings, SPEC section 6)."""
        ids = np.concatenate([np.unique(np.asarray(w, dtype=int)) for w in self.wall_ids] + [np.zeros(0, int)])
        return np.bincount(ids[ids >= 0], minlength=self.n_walls)  # -1: a line of no wall (clutter)


def make_config_policy(config: str, asc: ActiveScenario, **overrides) -> Optional[Policy]:
    """The policy object of a configuration name (``None`` for ``DR``)."""
    if config == "DR":
        return None
    if config in ("FWD", "OMNI"):
        return Forward()
    params = asc.attention_params()
    params.update(overrides)
    if config in ("A1", "A2"):
        return make_policy(config, **params)
    if config == "IG":
        from linegraph.attention.information import InformationPolicy

        sensor = asc.base.sensor
        extra = {k: v for k, v in params.items() if k not in ("fov", "max_range")}
        return InformationPolicy(fov=params["fov"], max_range=params["max_range"], R=sensor.R,
                                 min_length=sensor.min_length, period=asc.base.sensor_period,
                                 pan_rate=asc.ptu.pan_rate, resolution=asc.ptu.resolution, **extra)
    if config in ("P1", "P2", "P3"):
        return make_policy(config)
    raise ConfigError(f"unknown configuration {config!r}; choose from {', '.join(ALL_CONFIGS)}")


def odometry_draws(asc: ActiveScenario, seed: int, n: int) -> np.ndarray:
    """``(n, 3)`` additive odometry errors of draw ``seed``: bias plus white noise (policy-free)."""
    rng = np.random.default_rng([int(seed), 0])
    bias = rng.normal(0.0, 1.0, 3) * np.asarray(asc.odometry.bias_sigma)
    white = rng.normal(0.0, 1.0, (n, 3)) * np.asarray(asc.odometry.white_sigma)
    return bias[None, :] + white


def multibeam_model(asc: ActiveScenario):
    """The imaging sonar of a ``"multibeam"`` loop: the MB2250 (beam profile, 0.18-deg beams,
    1-cm bins) cut to the scenario's field of view and range (the tank's 77 deg and 4 m)."""
    from dataclasses import replace

    from linegraph.frontend.sensors import MB2250

    s = asc.base.sensor
    fov_deg = float(np.rad2deg(s.fov))
    return replace(MB2250, name=f"MB2250 {fov_deg:.0f} deg {s.max_range:g} m", fov_h_deg=fov_deg,
                   max_range=float(s.max_range), n_beams=int(round(fov_deg / MB2250.beam_spacing_deg)) + 1)


def sonar_sampler(asc: ActiveScenario):
    """``f(pose, pan, rng) -> (observations, wall ids)``: one sonar frame at vehicle ``pose`` (W)
    with the head at ``pan``.

    ``"lines"``: :func:`~linegraph.sim.line_sensor.observe_lines` (visible wall parts as lines
    with noise ``R``). ``"multibeam"``: a simulated MB2250 image (incidence-dependent returns:
    walls steeper than ~64 deg give nothing; background noise, speckle, dropouts, ghosts) through
    the frontend (first-peak points, split and merge on category c, constant covariance), so
    where the head looks decides how many lines come back and how good they are. The wall id
    of an extracted line is the wall most of the beams within its extent hit (``-1``: none).
    """
    from linegraph.geometry import compose
    from linegraph.sim.line_sensor import observe_lines

    sc = asc.base
    walls = sc.map.segments
    if asc.sonar == "lines":
        return lambda pose, pan, rng: observe_lines(pose, walls, sc.sensor, rng, pan=pan)
    from linegraph.frontend.simulate import simulate_image
    from linegraph.sim.multibeam import image_to_observations

    model = multibeam_model(asc)

    def sample(pose, pan, rng):
        mount = (sc.sensor.mount[0], sc.sensor.mount[1], sc.sensor.mount[2] + pan)
        image = simulate_image(walls, compose(pose, mount), model, rng)
        obs = image_to_observations(image, mount, min_length=sc.sensor.min_length)
        return obs, [_wall_of(o, mount, image) for o in obs]

    return sample


def _wall_of(obs, mount, image) -> int:
    """The map wall behind an extracted line (evaluation only): the most common hit segment of
    the beams whose bearing lies within the line's extent."""
    from linegraph.geometry import inverse_transform_points

    ends = inverse_transform_points(mount, obs.segment.endpoints())
    # bearings relative to the extent's middle direction, so an extent across the head's
    # +-pi (a 360-deg sonar looking back) is not read as its complement
    mid = np.arctan2(*ends.sum(axis=0)[::-1])
    half = np.max(np.abs(wrap_angle(np.arctan2(ends[:, 1], ends[:, 0]) - mid)))
    sel = (np.abs(wrap_angle(image.bearings - mid)) <= half) & (image.hit_segment >= 0)
    hits = image.hit_segment[sel]
    return int(np.bincount(hits).argmax()) if hits.size else -1


def run_closed_loop(asc: ActiveScenario, config: str, backend: str = "ukf", seed: int = 0,
                    policy: Optional[Policy] = None, lookahead: bool = True, backend_kwargs: Optional[dict] = None,
                    odometry_period: Optional[float] = None, **policy_overrides) -> LoopResult:
    """Fly ``asc`` once with sensor configuration ``config`` and ``backend``; see the module docstring.

    ``config`` ``"DR"`` runs the dead-reckoning backend with the sonar unused. ``policy``
    overrides the configuration's default policy object (for sweeps of its parameters);
    ``lookahead`` predicts the estimate to the next sonar time with the vehicle's *planned*
    controls (the noise-free set-points of the trajectory, which the autopilot knows) before
    the policy reads it: the pan is sampled there, not now, and in-place turns of 30 deg per
    interval would otherwise point the head off by that much.

    ``odometry_period`` (default: the scenario's ``active.odometry_period``, else ``dt``):
    the backend gets one control per period, the mean of the ``n`` measured samples in it
    with covariance ``Q / n`` (the samples' noise is independent). The truth is still
    integrated every ``dt``; the mean is exact within a leg of constant controls and off by
    at most one period's mixing at a leg change. It saves the filters' per-sample cost.
    """
    from linegraph.backends import BackendConfig, make_backend
    from linegraph.factors.odometry import motion_model
    from linegraph.sim.scenario import true_controls
    from linegraph.stream import Control, LineScan

    if config == "OMNI":
        from dataclasses import replace

        asc = replace(asc, base=replace(asc.base, sensor=replace(asc.base.sensor, fov=2 * np.pi)))
    sc = asc.base
    if policy is None:
        policy = make_config_policy(config, asc, **policy_overrides)
    if policy is not None:
        policy.reset()
    bname = "dr" if config == "DR" else backend
    from linegraph.backends.association import AssociationConfig

    cfg = BackendConfig(initial_pose=tuple(sc.start), initial_sigma=asc.initial_sigma,
                        association=AssociationConfig(**asc.association))
    be = make_backend(bname, cfg, **(backend_kwargs or {}))
    U = true_controls(sc)
    noise = odometry_draws(asc, seed, len(U))
    Q = asc.odometry.Q
    walls = sc.map.segments
    dt, T = sc.dt, sc.sensor_period
    steps_per_scan = max(1, int(round(T / dt)))
    op = asc.odometry_period if odometry_period is None else odometry_period
    per_odo = max(1, int(round((op or dt) / dt)))
    if steps_per_scan % per_odo:
        raise ConfigError(f"odometry period {op} s must divide the sonar period {T} s")
    u_acc = np.zeros(3)
    sample_sonar = sonar_sampler(asc)
    ptu = PanTiltUnit(asc.ptu, pan=0.0)
    continuous = isinstance(policy, Sweep)  # P3 runs on its own clock, not the sonar's
    pose = np.array(sc.start, dtype=float)

    def decide(t: float, k_now: int) -> float:
        est = be.estimate()
        p, P = est.pose.copy() if len(est.poses) else pose_start.copy(), est.pose_cov
        F_all = np.eye(3)
        # The vehicle's planned controls (the autopilot's set-points, noise-free) over the next
        # sonar interval: the sonar samples at the end of it, so that is the pose to plan for.
        plan = U[k_now:k_now + steps_per_scan]
        u_next = plan[-1] if len(plan) else U[-1]
        if lookahead:
            for u in plan:
                p, Fx, Fu = motion_model(p, u, dt)
                P = Fx @ P @ Fx.T + Fu @ Q @ Fu.T  # Q per dt sample (the backend gets Q/n per n samples)
                F_all = Fx @ F_all
        course = None
        if np.hypot(u_next[0], u_next[1]) > 1e-6:
            course = float(wrap_angle(p[2] + np.arctan2(u_next[1], u_next[0])))
        if getattr(policy, "needs_estimate", False):
            joint = None
            if est.joint_cov is not None and len(est.poses):
                # the same prediction on the joint covariance: the pose block is P, the
                # pose-landmark cross terms are carried by the motion Jacobians
                joint = est.joint_cov.copy()
                joint[:3, :3] = P
                joint[:3, 3:] = F_all @ joint[:3, 3:]
                joint[3:, :3] = joint[:3, 3:].T
            return policy.next_pan_from_estimate(t, p, course, P, est.landmarks, ptu.state, joint_cov=joint)
        return policy.next_pan(t, p, course, est.landmark_segments(), ptu.state)

    pose_start = pose.copy()
    times, est_p, true_p, reached, commanded, nl, ids_all = [], [], [], [], [], [], []
    if policy is not None:
        ptu.command(decide(0.0, 0) if not continuous else policy.pan_at(0.0))
    j = 0
    for k in range(1, len(U) + 1):
        t = k * dt
        pose = motion_model(pose, U[k - 1], dt)[0]
        if continuous:
            ptu.command(policy.pan_at(t))
        ptu.step(dt)
        u_meas = U[k - 1] + noise[k - 1]
        u_acc += u_meas
        if k % per_odo == 0:
            be.predict(Control(t, per_odo * dt, u_acc / per_odo, Q / per_odo))
            u_acc = np.zeros(3)
        if k % steps_per_scan:
            continue
        if policy is None:
            obs, ids, pan = [], [], 0.0
        else:
            pan = ptu.pan  # the reached pan is what the sonar samples
            obs, ids = sample_sonar(pose, pan, np.random.default_rng([int(seed), 1, j]))
        be.update(LineScan(t, tuple(obs)))
        cur = getattr(be, "current_pose", None)
        est_pose = np.asarray(cur(), dtype=float) if callable(cur) else be.estimate().pose.copy()
        cmd = pan
        if policy is not None and not continuous:
            cmd = decide(t, k)
            ptu.command(cmd)
        times.append(t)
        est_p.append(est_pose)
        true_p.append(pose.copy())
        reached.append(pan)
        commanded.append(cmd)
        nl.append(len(obs))
        ids_all.append(list(ids))
        j += 1
    res = LoopResult(config, bname, int(seed), np.asarray(times), np.asarray(est_p).reshape(-1, 3),
                     np.asarray(true_p).reshape(-1, 3), np.asarray(reached), np.asarray(commanded),
                     np.asarray(nl, dtype=int), ids_all, len(walls))
    return res


def legs_from_waypoints(start, waypoints, v: float, dt: float, turn_rate: float = np.deg2rad(15.0),
                        turn_radius: float = 0.0) -> list[dict]:
    """Control legs ``{"duration", "v", "omega"}`` that fly ``start`` through ``waypoints``.

    Used once to write the scenario files (which then keep the legs as data). Each waypoint is
    ``[x, y]`` (go there) or ``{"loop": r}`` (a full circle of radius ``r``, ``r > 0`` turning
    left). With ``turn_radius = 0`` the vehicle turns in place at ``turn_rate`` (an ROV in a
    tank), otherwise on an arc of that radius at speed ``v`` while the target's bearing exceeds
    half a step (a simple pure-pursuit, integrated exactly so no error accumulates). Every
    duration is a whole number of ``dt``.
    """
    from linegraph.factors.odometry import motion_model

    pose = np.array(start, dtype=float)
    steps: list[tuple[float, float]] = []

    def fly(vv: float, om: float, n: int) -> None:
        nonlocal pose
        for _ in range(n):
            pose = motion_model(pose, (vv, 0.0, om), dt)[0]
            steps.append((vv, om))

    for wp in waypoints:
        if isinstance(wp, dict):
            r = float(wp["loop"])
            n = int(round(2 * np.pi * abs(r) / v / dt))
            om = 2 * np.pi / (n * dt) * np.sign(r)
            fly(abs(om * r), om, n)
            continue
        target = np.asarray(wp, dtype=float)
        if turn_radius <= 0:
            d = float(wrap_angle(np.arctan2(*(target - pose[:2])[::-1]) - pose[2]))
            n = int(round(abs(d) / turn_rate / dt))
            if n:
                fly(0.0, d / (n * dt), n)
        else:
            om_max = v / turn_radius
            n_max = int(np.ceil(2 * np.pi / (om_max * dt)))
            for i in range(n_max + 1):
                d = float(wrap_angle(np.arctan2(*(target - pose[:2])[::-1]) - pose[2]))
                if abs(d) <= 0.5 * om_max * dt:
                    break
                if i == n_max:
                    # a target inside the turning circle is never faced: the arc would circle forever
                    raise ConfigError(f"waypoint {wp} is unreachable from {np.round(pose, 2).tolist()} "
                                      f"with turn radius {turn_radius} m")
                fly(v, np.sign(d) * om_max, 1)
        # straight: aim exactly (residual heading error below half a turn step), then go
        dist = float(np.hypot(*(target - pose[:2])))
        d = float(wrap_angle(np.arctan2(*(target - pose[:2])[::-1]) - pose[2]))
        n = int(round(dist / v / dt))
        if n:
            fly(dist / (n * dt), d / (n * dt), n)
    legs: list[dict] = []
    for vv, om in steps:
        if legs and abs(legs[-1]["v"] - vv) < 1e-12 and abs(legs[-1]["omega"] - om) < 1e-12:
            legs[-1]["n"] += 1
        else:
            legs.append({"v": vv, "omega": om, "n": 1})
    return [{"duration": round(l["n"] * dt, 6), "v": round(l["v"], 9), "omega": round(l["omega"], 9)} for l in legs]


class Forward(Policy):
    """``FWD``: the passive forward-looking sonar (pan held at 0; the pier's passive case)."""

    name = "FWD"

    def next_pan(self, t, pose, velocity_dir, segments, ptu_state) -> float:
        return 0.0


def loop_task(scenario: str, config: str, backend: str, seed: int, overrides: Optional[dict] = None,
              sonar: Optional[str] = None) -> dict:
    """One run as a picklable task for :func:`linegraph.experiments._parallel.run_tasks`.

    ``overrides`` go to the configuration's policy (e.g. ``grid_spacing``, ``alpha_a``);
    ``sonar`` replaces the scenario's sonar model (``"lines"`` or ``"multibeam"``);
    the result is :meth:`LoopResult.summary` plus the per-frame errors.
    """
    from dataclasses import replace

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
    into ten consecutive blocks) -- whether the error grows, or is set early and stays.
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
            "runs": len(summaries), "run_means": means.round(6).tolist()}
