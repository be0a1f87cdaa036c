"""GM-PHD vs KF line mapping on known poses in the five-wall arena (docs/METHOD.md §3 and §6).

The arena (``linegraph/sources/data/scenarios/phd_five_walls.json``) has five walls, the east one an arc
of the circle centred at (3, 0) with radius sqrt(74), kept in the file as 8 short chords.
Its ``experiment`` block fixes the run:

* **Trajectory** (:func:`excursion_poses`): from the origin draw a heading
  ``psi_0 ~ U(-pi, pi)``; take ``steps_out`` steps, each turning by ``N(0, turn_sigma)`` and
  moving ``U(step_length)`` metres along the new heading (a step that would come closer
  than ``wall_clearance`` to a wall is redrawn); then retrace the same positions back to the
  origin facing home (heading of the outbound step + pi). Repeat ``excursions`` times. One
  sonar frame at every pose; the poses are given to both mappers exactly.
* **Measurements** (:func:`simulate_frames`): the line sensor of :mod:`linegraph.sources.sim.line_sensor`
  (range, field of view, occlusion, minimum visible length) with ``R = diag(sigma_rho^2,
  sigma_theta^2)``: ``low`` = [0.15 m, 2 deg], no clutter; ``high`` = [0.5 m, 5 deg] plus
  ``Poisson(clutter_rate)`` clutter lines a frame, each a ``length`` m segment whose normal
  foot lies in the field of view at ``rho ~ U(rho_min, max_range)``.
* **Mappers**: :class:`~linegraph.estimation.mapping.kf.KFMapper` (default gate) and
  :class:`~linegraph.estimation.mapping.phd.GMPHDMapper` with the parameters of docs/METHOD.md §3, its clutter model
  ``clutter_rate`` lines a frame (at least 0.1, so the birth term never divides by ~0),
  ``rho_max`` the sensor range.
* **The PHD's detection probability** ``p_D(m)`` (``pd_model``). The missed-detection term
  keeps ``(1 - p_D) w`` of a component, 1 % at ``p_D = 0.99``: a line *predicted* in view
  but not seen is gone in one frame. ``"footprint"`` (the mapper's default) predicts a line
  in view when its *infinite* line crosses the sensor's sector -- in this arena the
  extension of a wall (above all of a 1.3 m arc chord) crosses the sector far more often
  than the wall itself, so walls die and are reborn. ``"occlusion"`` (default here,
  :func:`linegraph.estimation.mapping.occlusion.occlusion_detection`) uses the PHD's own extracted map as occluders: a point of
  line ``j`` counts as visible when the ray from the sensor to it crosses no other
  extracted line; ``p_D = p_detection`` when at least ``min_length`` of line ``j`` is
  visible inside the sector. In a convex room the extracted lines bound every wall to
  its true extent, so this is the footprint of the *estimated* map (no ground truth).
* **The PHD's survival** (``survival``). ``p_S = 0.97`` a frame applied to every component
  (``"everywhere"``, the mapper's default) forgets a wall
  out of view for 23 frames (``0.97^23 < 0.5``): with a 90 deg sensor on random headings most
  walls are behind the vehicle most of the time. ``"fov"`` (default here,
  :class:`~linegraph.estimation.mapping.phd.PHDConfig` ``survival``) applies ``p_S`` only to the components the sensor could
  see (``p_D > 0``) and leaves the rest of the intensity unchanged, as RFS-SLAM does for
  features outside the field of view (Mullane, Vo, Adams & Vo 2011): a static wall does not
  vanish while nobody looks.

**Metrics** (:func:`evaluate_map`), all with ``d_h`` at 10 deg = 1 m
(:func:`linegraph.geometry.line_distance`). The true lines are the map's segments (each arc
chord is one line). After each frame:

* ``landmark_rmse`` -- over the true lines seen so far, ``d_i = min_l d_h(l, t_i)`` over the
  mapped lines ``l``, capped at ``cutoff`` (1 m: a line not in the map counts as 1 m, one
  miss does not swamp the rest), ``sqrt(mean d_i^2)``. Truth-to-map, so it rewards
  accuracy and completeness; spurious lines are counted separately.
* ``found`` -- walls (of 5) with some mapped line within ``found_gate`` (0.3) of one of its
  lines; the arc counts once, when any chord is matched.
* ``spurious`` -- mapped lines farther than ``found_gate`` from every true line.

The mapped lines are ``KFMapper.lines()`` (every landmark, the mapper's default) and the
GM-PHD's extracted components (weight > 0.5).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Sequence

import numpy as np

from linegraph.errors import ConfigError
from linegraph.geometry import Segment, line_distance, wrap_angle
from linegraph.sources.sim.world import LineMap, load_map
from linegraph.stream import LineObservation
from linegraph.jsonio import write_json
from linegraph.outdir import check_output_folder

if TYPE_CHECKING:
    from linegraph.estimation.mapping.phd import PHDConfig

ARENA = "phd-five-walls"
PD_MODELS = ("occlusion", "footprint")
SURVIVAL_MODELS = ("fov", "everywhere")
H_MAPPING = np.deg2rad(10.0)       # d_h: 10 deg counts as one metre (docs/METHOD.md §0)


# -- configuration ----------------------------------------------------------------------------

@dataclass(frozen=True)
class NoiseLevel:
    sigma_rho: float
    sigma_theta: float          # rad
    clutter_rate: float         # clutter lines per frame (Poisson mean)


@dataclass(frozen=True)
class ExperimentConfig:
    """The five-wall experiment; :func:`load_experiment` reads it from the arena file."""

    noise: str = "low"
    seed: int = 1
    excursions: int = 10
    steps_out: int = 10
    step_length: tuple[float, float] = (0.2, 0.5)
    turn_sigma: float = np.deg2rad(20.0)
    wall_clearance: float = 1.5
    max_range: float = 10.0
    fov: float = np.deg2rad(90.0)
    min_length: float = 0.5
    levels: dict = field(default_factory=dict)      # name -> NoiseLevel
    clutter_length: float = 1.0
    clutter_rho_min: float = 0.5
    found_gate: float = 0.3
    cutoff: float = 1.0
    pd_model: str = "occlusion"
    survival: str = "fov"

    @property
    def level(self) -> NoiseLevel:
        try:
            return self.levels[self.noise]
        except KeyError:
            raise ConfigError(f"unknown noise level {self.noise!r}; the arena defines {sorted(self.levels)}") from None


@dataclass(frozen=True)
class PhdVsKfConfig:
    """What ``linegraph experiment phd-vs-kf`` runs; the rest of the run is the arena file's
    ``experiment`` block (:func:`load_experiment`)."""

    #: the arena: a map with "experiment" and "walls" blocks (name or JSON path)
    arena: str = ARENA
    #: a noise level of the arena: low [0.15 m, 2 deg], no clutter; high [0.5 m, 5 deg] with clutter lines
    noise: str = ExperimentConfig.noise
    #: seed of the trajectory, measurement and clutter draws (one generator each)
    seed: int = ExperimentConfig.seed
    #: out-and-back trips; None: the arena's
    excursions: Optional[int] = None
    #: GM-PHD detection probability: "occlusion" by its own map, or the bare sensor "footprint"
    pd_model: str = ExperimentConfig.pd_model
    #: GM-PHD p_S: "fov" only inside the sensor footprint, or "everywhere" on every component
    survival: str = ExperimentConfig.survival

    def __post_init__(self) -> None:
        if self.pd_model not in PD_MODELS:
            raise ConfigError(f"pd_model must be one of {PD_MODELS}, not {self.pd_model!r}")
        if self.survival not in SURVIVAL_MODELS:
            raise ConfigError(f"survival must be one of {SURVIVAL_MODELS}, not {self.survival!r}")
        if self.excursions is not None and self.excursions < 1:
            raise ConfigError(f"excursions must be >= 1, got {self.excursions}")


def load_experiment(noise: str = "low", seed: int = 1, arena: str | Path = ARENA, **overrides) -> tuple[ExperimentConfig, LineMap]:
    """The experiment settings of the arena file (its ``experiment`` block) and the map."""
    m = load_map(arena)
    e = m.extra.get("experiment")
    if not e or "walls" not in m.extra:
        raise ConfigError(f"map {m.name!r} has no 'experiment' and 'walls' blocks")
    s = e.get("sensor", {})
    levels = {name: NoiseLevel(float(v["sigma_rho"]), np.deg2rad(float(v["sigma_theta_deg"])), float(v.get("clutter_rate", 0.0)))
              for name, v in e["noise"].items()}
    cfg = ExperimentConfig(
        noise=noise, seed=int(seed), excursions=int(e.get("excursions", 10)), steps_out=int(e.get("steps_out", 10)),
        step_length=tuple(float(v) for v in e.get("step_length", (0.2, 0.5))),
        turn_sigma=np.deg2rad(float(e.get("turn_sigma_deg", 20.0))), wall_clearance=float(e.get("wall_clearance", 1.5)),
        max_range=float(s.get("max_range", 10.0)), fov=np.deg2rad(float(s.get("fov_deg", 90.0))),
        min_length=float(s.get("min_length", 0.5)), levels=levels,
        clutter_length=float(e.get("clutter", {}).get("length", 1.0)),
        clutter_rho_min=float(e.get("clutter", {}).get("rho_min", 0.5)),
    )
    from dataclasses import replace

    cfg = replace(cfg, **overrides)
    cfg.level  # validate the noise name now, not halfway through a run
    if cfg.pd_model not in PD_MODELS:
        raise ConfigError(f"pd_model must be one of {PD_MODELS}, not {cfg.pd_model!r}")
    if cfg.survival not in SURVIVAL_MODELS:
        raise ConfigError(f"survival must be one of {SURVIVAL_MODELS}, not {cfg.survival!r}")
    if cfg.excursions < 1 or cfg.steps_out < 1:
        raise ConfigError("excursions and steps_out must be >= 1")
    return cfg, m


def wall_groups(m: LineMap) -> list[list[int]]:
    """Segment indices of each wall (the arc is several chords)."""
    return [list(map(int, w["segments"])) for w in m.extra["walls"]]


# -- trajectory and measurements --------------------------------------------------------------

def _clearance(p: np.ndarray, segs: np.ndarray) -> float:
    """Distance from point ``p`` to the nearest wall segment."""
    a, b = segs[:, 0], segs[:, 1]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def excursion_poses(cfg: ExperimentConfig, segs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``(K, 3)`` poses of all excursions (module docstring): ``1 + 2 steps_out`` a trip."""
    poses = []
    for _ in range(cfg.excursions):
        psi = rng.uniform(-np.pi, np.pi)
        p = np.zeros(2)
        out_pos, out_psi = [p.copy()], [psi]
        for _ in range(cfg.steps_out):
            for attempt in range(100):
                # after a few refusals turn anywhere: the vehicle may be facing a wall
                h = psi + rng.normal(0.0, cfg.turn_sigma) if attempt < 10 else rng.uniform(-np.pi, np.pi)
                q = p + rng.uniform(*cfg.step_length) * np.array([np.cos(h), np.sin(h)])
                if _clearance(q, segs) >= cfg.wall_clearance:
                    break
            else:                                   # boxed in (cannot happen in this arena): stay
                h, q = psi, p
            p, psi = q, wrap_angle(h)
            out_pos.append(p.copy())
            out_psi.append(psi)
        poses += [(x, y, a) for (x, y), a in zip(out_pos, out_psi)]
        # back: the same positions in reverse, facing the way home
        for k in range(cfg.steps_out, 0, -1):
            x, y = out_pos[k - 1]
            poses.append((x, y, wrap_angle(out_psi[k] + np.pi)))
    return np.array(poses, dtype=float)


def clutter_lines(n: int, cfg: ExperimentConfig, R: np.ndarray, rng: np.random.Generator) -> list[LineObservation]:
    """``n`` false lines in the sensor frame: normal foot in the field of view, ``rho ~ U``."""
    out = []
    for _ in range(n):
        seg = Segment(rng.uniform(cfg.clutter_rho_min, cfg.max_range), rng.uniform(-0.5 * cfg.fov, 0.5 * cfg.fov),
                      cfg.clutter_length, rng.uniform(-0.5, 0.5) * cfg.clutter_length)
        out.append(LineObservation.from_segment(seg, R))
    return out


@dataclass
class Frames:
    """The simulated run: ``poses`` (K, 3), ``observations[k]`` (vehicle frame), ``sources[k]``
    the true segment index of each observation (-1 for clutter)."""

    poses: np.ndarray
    observations: list[list[LineObservation]]
    sources: list[list[int]]


def simulate_frames(cfg: ExperimentConfig, m: LineMap) -> Frames:
    """Trajectory, line measurements and clutter; independent generators per role, seeded
    by ``cfg.seed``, so the same seed gives the same trajectory at both noise levels."""
    from linegraph.sources.sim.line_sensor import LineSensorConfig, observe_lines

    lv = cfg.level
    sensor = LineSensorConfig(max_range=cfg.max_range, fov=cfg.fov, min_length=cfg.min_length,
                              sigma_rho=lv.sigma_rho, sigma_theta=lv.sigma_theta)
    rng_path = np.random.default_rng([cfg.seed, 10])
    rng_meas = np.random.default_rng([cfg.seed, 11])
    rng_clutter = np.random.default_rng([cfg.seed, 12])
    poses = excursion_poses(cfg, m.segments, rng_path)
    observations, sources = [], []
    for pose in poses:
        obs, ids = observe_lines(pose, m.segments, sensor, rng_meas)
        k = int(rng_clutter.poisson(lv.clutter_rate)) if lv.clutter_rate > 0 else 0
        obs = list(obs) + clutter_lines(k, cfg, sensor.R, rng_clutter)
        observations.append(obs)
        sources.append(list(ids) + [-1] * k)
    return Frames(poses, observations, sources)


# -- the PHD mapper ---------------------------------------------------------------------------

def phd_config(cfg: ExperimentConfig) -> "PHDConfig":
    """The GM-PHD parameters of the experiment (module docstring, "Mappers"): the clutter
    rate of the noise level (at least 0.1), the sensor's range and field of view, and
    ``cfg.pd_model`` / ``cfg.survival`` as the mapper's ``detection`` / ``survival``."""
    from linegraph.estimation.mapping.phd import PHDConfig

    return PHDConfig(clutter_rate=max(cfg.level.clutter_rate, 0.1), rho_max=cfg.max_range, max_range=cfg.max_range,
                     fov=cfg.fov, detection=cfg.pd_model, min_visible_length=cfg.min_length, survival=cfg.survival)


# -- evaluation -------------------------------------------------------------------------------

def evaluate_map(lines: np.ndarray, truth: np.ndarray, groups: Sequence[Sequence[int]], seen: np.ndarray,
                 gate: float = 0.3, cutoff: float = 1.0) -> dict[str, float]:
    """Truth-to-map landmark error, walls found and spurious lines (module docstring).

    Args:
        lines: (L, 2) mapped lines in W; ``truth`` (T, 2) the true lines (one per segment).
        groups: segment indices of each wall; ``seen`` (T,) bool, true lines seen so far.
    """
    lines = np.asarray(lines, dtype=float).reshape(-1, 2)
    T = len(truth)
    if len(lines):
        D = line_distance(np.repeat(truth, len(lines), axis=0), np.tile(lines, (T, 1)), h=H_MAPPING).reshape(T, len(lines))
        d_truth = D.min(axis=1)
        spurious = int(np.sum(D.min(axis=0) > gate))
    else:
        d_truth = np.full(T, np.inf)
        spurious = 0
    capped = np.minimum(d_truth, cutoff)
    rmse = float(np.sqrt(np.mean(capped[seen] ** 2))) if seen.any() else float("nan")
    found = sum(bool(np.any(d_truth[list(g)] < gate)) for g in groups)
    return {"rmse": rmse, "found": int(found), "spurious": spurious, "mapped": int(len(lines))}


@dataclass
class ExperimentResult:
    metrics: dict[str, Any]
    frames: Frames
    series: dict[str, list]


def run_phd_vs_kf(cfg: ExperimentConfig, m: LineMap, progress: bool = False) -> ExperimentResult:
    """Both mappers over the same frames; metrics after every frame (module docstring)."""
    from linegraph.estimation.mapping.kf import KFMapper, KFMapperConfig
    from linegraph.estimation.mapping.phd import GMPHDMapper

    frames = simulate_frames(cfg, m)
    truth = np.array([[s.rho, s.theta] for s in m.as_segments()])
    groups = wall_groups(m)
    seg_wall = np.empty(len(truth), dtype=int)
    for w, g in enumerate(groups):
        seg_wall[g] = w
    kf = KFMapper(KFMapperConfig())
    phd = GMPHDMapper(phd_config(cfg))
    seen = np.zeros(len(truth), dtype=bool)
    series: dict[str, list] = {k: [] for k in ("kf_landmark_rmse", "phd_landmark_rmse", "kf_landmarks_found",
                                                "phd_landmarks_found", "kf_spurious", "phd_spurious", "kf_mapped",
                                                "phd_mapped", "phd_expected_count", "visible_walls", "clutter_lines")}
    t_kf = t_phd = 0.0
    it = zip(frames.poses, frames.observations, frames.sources)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, total=len(frames.poses), desc=f"phd-vs-kf {cfg.noise}", leave=False)
    for pose, obs, src in it:
        t0 = time.perf_counter()
        kf.step(pose, obs)
        t1 = time.perf_counter()
        phd.step(pose, obs)
        t2 = time.perf_counter()
        t_kf += t1 - t0
        t_phd += t2 - t1
        ids = [i for i in src if i >= 0]
        seen[ids] = True
        ek = evaluate_map(kf.lines(), truth, groups, seen, cfg.found_gate, cfg.cutoff)
        ep = evaluate_map(phd.lines(), truth, groups, seen, cfg.found_gate, cfg.cutoff)
        for name, e in (("kf", ek), ("phd", ep)):
            series[f"{name}_landmark_rmse"].append(e["rmse"])
            series[f"{name}_landmarks_found"].append(e["found"])
            series[f"{name}_spurious"].append(e["spurious"])
            series[f"{name}_mapped"].append(e["mapped"])
        series["phd_expected_count"].append(phd.expected_count)
        series["visible_walls"].append(sorted({int(seg_wall[i]) for i in ids}))
        series["clutter_lines"].append(len(src) - len(ids))
    n = len(frames.poses)
    metrics = summary_metrics(cfg, m, series, phd.config, {"kf": 1e3 * t_kf / n, "phd": 1e3 * t_phd / n})
    metrics["kf_lines_final"] = kf.lines().tolist()
    metrics["phd_lines_final"] = phd.lines().tolist()
    return ExperimentResult(metrics, frames, series)


def summary_metrics(cfg: ExperimentConfig, m: LineMap, series: dict[str, list], phd_cfg: "PHDConfig",
                    ms_per_frame: dict[str, float]) -> dict[str, Any]:
    """The run's settings and each series' final value (``metrics.json`` without the lines)."""
    lv = cfg.level
    return {
        "experiment": "phd-vs-kf", "arena": m.name, "noise": cfg.noise, "seed": cfg.seed,
        "sigma_rho_m": lv.sigma_rho, "sigma_theta_deg": float(np.rad2deg(lv.sigma_theta)),
        "clutter_rate": lv.clutter_rate, "frames": len(series["kf_landmark_rmse"]), "walls": len(wall_groups(m)),
        "true_lines": len(m.segments),
        "d_h_deg_per_m": 10.0, "found_gate": cfg.found_gate, "cutoff": cfg.cutoff, "phd_pd_model": cfg.pd_model,
        "phd_survival": cfg.survival,
        "kf_landmark_rmse_final": series["kf_landmark_rmse"][-1],
        "phd_landmark_rmse_final": series["phd_landmark_rmse"][-1],
        "kf_landmarks_found": series["kf_landmarks_found"][-1],
        "phd_landmarks_found": series["phd_landmarks_found"][-1],
        "kf_spurious_final": series["kf_spurious"][-1], "phd_spurious_final": series["phd_spurious"][-1],
        "kf_mapped_final": series["kf_mapped"][-1], "phd_mapped_final": series["phd_mapped"][-1],
        "phd_expected_count_final": series["phd_expected_count"][-1],
        "kf_ms_per_frame": ms_per_frame["kf"], "phd_ms_per_frame": ms_per_frame["phd"],
        "phd_config": {"p_survival": phd_cfg.p_survival, "p_detection": phd_cfg.p_detection,
                       "clutter_rate": phd_cfg.clutter_rate, "rho_max": phd_cfg.rho_max,
                       "birth_weight": phd_cfg.birth_weight, "merge_threshold": phd_cfg.merge_threshold,
                       "prune_threshold": phd_cfg.prune_threshold, "max_components": phd_cfg.max_components,
                       "extract_threshold": phd_cfg.extract_threshold},
    }


# -- plots ------------------------------------------------------------------------------------

def plot_landmark_error(path: str | Path, result: ExperimentResult) -> None:
    """Landmark RMSE per step (top) and walls found per step (bottom), both mappers."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    s, mtr = result.series, result.metrics
    k = np.arange(1, len(s["kf_landmark_rmse"]) + 1)
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a.plot(k, s["kf_landmark_rmse"], label="KF mapper")
    a.plot(k, s["phd_landmark_rmse"], label="GM-PHD")
    a.set_ylabel("landmark RMSE d_h [m] (10 deg = 1 m)")
    a.set_yscale("log")
    a.grid(alpha=0.3)
    a.legend()
    a.set_title(f"PHD vs KF, noise {mtr['noise']} ({mtr['sigma_rho_m']} m, {mtr['sigma_theta_deg']:.0f} deg, "
                f"clutter {mtr['clutter_rate']}/frame), seed {mtr['seed']}")
    b.step(k, s["kf_landmarks_found"], where="post", label="KF walls found")
    b.step(k, s["phd_landmarks_found"], where="post", label="GM-PHD walls found")
    b.plot(k, s["kf_spurious"], ls=":", label="KF spurious lines")
    b.plot(k, s["phd_spurious"], ls=":", label="GM-PHD spurious lines")
    b.set_xlabel("step (sonar frame)")
    b.set_ylabel("count")
    b.grid(alpha=0.3)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_visibility(path: str | Path, result: ExperimentResult, wall_names: Sequence[str]) -> None:
    """Which walls the sensor sees at each step (raster), with the PHD's expected count and
    the number of walls visible."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    s = result.series
    n = len(s["visible_walls"])
    vis = np.zeros((len(wall_names), n))
    for k, ws in enumerate(s["visible_walls"]):
        vis[ws, k] = 1.0
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    a.imshow(vis, aspect="auto", interpolation="nearest", cmap="Greys", extent=(0.5, n + 0.5, len(wall_names) - 0.5, -0.5))
    a.set_yticks(range(len(wall_names)))
    a.set_yticklabels(wall_names)
    a.set_title("landmark visibility over time (black: in view)")
    k = np.arange(1, n + 1)
    b.plot(k, [len(w) for w in s["visible_walls"]], label="walls in view")
    b.plot(k, s["phd_expected_count"], label="GM-PHD expected count")
    b.plot(k, s["clutter_lines"], ls=":", label="clutter lines")
    b.set_xlabel("step (sonar frame)")
    b.grid(alpha=0.3)
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_map(path: str | Path, result: ExperimentResult, m: LineMap) -> None:
    """Arena, trajectory and the final lines of both mappers (clipped to the arena's box)."""
    from linegraph.plotting import pyplot

    plt = pyplot()
    x0, y0, x1, y1 = m.bounds()
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, name in zip(axes, ("kf", "phd")):
        for s in m.segments:
            ax.plot(s[:, 0], s[:, 1], color="0.7", lw=4)
        p = result.frames.poses
        ax.plot(p[:, 0], p[:, 1], "k-", lw=0.5, alpha=0.5)
        for rho, th in result.metrics[f"{name}_lines_final"]:
            n = np.array([np.cos(th), np.sin(th)])
            t = np.array([-n[1], n[0]])
            pts = rho * n + np.linspace(-30, 30, 2)[:, None] * t
            ax.plot(pts[:, 0], pts[:, 1], color="tab:red", lw=0.8)
        ax.set_xlim(x0 - 1, x1 + 1)
        ax.set_ylim(y0 - 1, y1 + 1)
        ax.set_aspect("equal")
        ax.set_title(f"{'KF mapper' if name == 'kf' else 'GM-PHD'}: {len(result.metrics[f'{name}_lines_final'])} lines")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- entry points -----------------------------------------------------------------------------

def run_experiment(noise: str = "low", seed: int = 1, out: Optional[str | Path] = None, plot: bool = True,
                   progress: bool = False, arena: str | Path = ARENA, **overrides) -> ExperimentResult:
    """Load the arena, run both mappers, write ``metrics.json`` (with the per-step series)
    and the PNGs to ``out``. ``overrides`` replace fields of the :class:`ExperimentConfig`."""
    cfg, m = load_experiment(noise, seed, arena, **overrides)
    res = run_phd_vs_kf(cfg, m, progress=progress)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "metrics.json", {**res.metrics, "series": res.series}, indent=1)
        if plot:
            names = [w["name"] for w in m.extra["walls"]]
            plot_landmark_error(out / "landmark_error.png", res)
            plot_visibility(out / "visibility.png", res, names)
            plot_map(out / "map.png", res, m)
    return res


def format_metrics(metrics: dict[str, Any]) -> str:
    """The headline numbers as a small table."""
    rows = [("final landmark RMSE d_h [m]", "landmark_rmse_final", "{:.4f}"), ("walls found (of 5)", "landmarks_found", "{}"),
            ("spurious lines", "spurious_final", "{}"), ("lines mapped", "mapped_final", "{}"),
            ("ms per frame", "ms_per_frame", "{:.2f}")]
    head = (f"phd-vs-kf noise={metrics['noise']} seed={metrics['seed']}: {metrics['frames']} frames, "
            f"sigma [{metrics['sigma_rho_m']} m, {metrics['sigma_theta_deg']:.0f} deg], clutter {metrics['clutter_rate']}/frame")
    lines = [head, f"{'':30} {'KF':>10} {'GM-PHD':>10}"]
    for label, key, fmt in rows:
        lines.append(f"{label:30} {fmt.format(metrics['kf_' + key]):>10} {fmt.format(metrics['phd_' + key]):>10}")
    lines.append(f"{'GM-PHD expected count':30} {'':>10} {metrics['phd_expected_count_final']:>10.2f}")
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``linegraph experiment phd-vs-kf``: both mappers on one draw, written to ``--out``."""
    from linegraph.apps.commandline import add_flag, command_config, command_parser, write_config

    p = command_parser("linegraph experiment phd-vs-kf", "GM-PHD vs KF line mapping on known poses in the "
                       "five-wall arena (docs/METHOD.md §6).", PhdVsKfConfig)
    add_flag(p, "--noise", PhdVsKfConfig, "noise",
             "low: [0.15 m, 2 deg], no clutter; high: [0.5 m, 5 deg] with clutter")
    add_flag(p, "--seed", PhdVsKfConfig, "seed", "random seed", type=int)
    add_flag(p, "--excursions", PhdVsKfConfig, "excursions", "override the number of out-and-back trips", type=int)
    add_flag(p, "--pd-model", PhdVsKfConfig, "pd_model", "GM-PHD detection probability", choices=PD_MODELS)
    add_flag(p, "--survival", PhdVsKfConfig, "survival", "GM-PHD p_S: inside the sensor footprint, or everywhere",
             choices=SURVIVAL_MODELS)
    p.add_argument("--out", required=True,
                   help="output folder (metrics.json, config.json, landmark_error.png, visibility.png, map.png)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    cfg = command_config(PhdVsKfConfig, args)
    check_output_folder(args.out)  # before the work, not after it
    overrides: dict[str, Any] = {"pd_model": cfg.pd_model, "survival": cfg.survival}
    if cfg.excursions is not None:
        overrides["excursions"] = cfg.excursions
    res = run_experiment(cfg.noise, cfg.seed, args.out, plot=not args.no_plot, progress=not args.quiet,
                         arena=cfg.arena, **overrides)
    write_config(cfg, args.out)
    print(format_metrics(res.metrics))
    print(f"wrote {Path(args.out) / 'metrics.json'}")
    return 0
