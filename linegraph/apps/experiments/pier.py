"""Pier experiment (docs/METHOD.md §6, "Attention, simulated", type D; the thesis's Fort William table).

``linegraph experiment pier --runs N --out DIR`` flies the pier scenario (``attention_D``:
pillars joined by cross beams, ~300 m of intertwined loops) ``N`` times with a *passive*
forward-looking head (``FWD``, pan 0) and an *attentive* one (``IG`` by default, ``--attentive``
chooses ``A1``, ``A2`` or ``IG``) under each backend (``--backends ukf,isam2`` by default), plus dead
reckoning, in the PTU-aware closed loop of :mod:`linegraph.apps.experiments.closed_loop`. Draw ``s``
has the same noise under every configuration and backend. It writes

* ``DIR/results.json``: ``{"passive": {"DR": stats, "ekf": stats, ...}, "attentive": {...},
  "meta": {...}}`` with ``stats`` as in :func:`~linegraph.apps.experiments.closed_loop.aggregate`
  (``mean``, ``std``, ``max`` XY error in m, ``frames_with_lines``);
* ``DIR/table.md``: the table beside the thesis's Fort William numbers, and the paired table:
  every configuration of ``--compare`` (default ``A1,A2,IG``) against the passive one, draw
  by draw (``results.json``: ``configs``, ``paired``);
* ``DIR/config.json``: the settings (:class:`PierConfig`); ``--config`` of it repeats
  ``results.json`` (the sweeps included).

Options:

* ``--sweep-grid 0.1,0.6,1.2,2.4,3.6``: the attentive configuration at each grid spacing
  (``grid_spacing`` of the salience map, r_max = the scenario's attention range);
* ``--sweep-alpha 0.1``: every ``(alpha_a, alpha_o, alpha_d)`` on the simplex in that step;
* ``--flow PNG``: the attention flow diagram -- at each point of a grid over the map, the best
  look direction of the salience map (A1, true map, heading +X) drawn as an arrow.

Sweeps use ``--sweep-backend`` and ``--sweep-runs`` draws on ``--sweep-scenario`` (the
``sweep`` section of :class:`PierConfig`). The sweeps are settings (they add to
``results.json``); ``--flow`` is an output (a figure of the scenario, no draws), so it stays
a plain flag.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BACKEND_NAMES
from linegraph.errors import ConfigError
from linegraph.apps.experiments._parallel import run_tasks
from linegraph.apps.experiments.closed_loop import ALL_CONFIGS, aggregate, loop_task
from linegraph.apps.experiments.message_loop import message_task
from linegraph.jsonio import write_json
from linegraph.outdir import atomic_write_text, check_output_folder

#: The thesis's Fort William pier table (docs/METHOD.md §6): sensor -> backend -> (mean, std, max).
THESIS_PIER = {
    "passive": {"DR": (9.82, 8.19, 26.14), "ekf": (6.49, 4.11, 14.89), "ukf": (3.90, 2.67, 8.86)},
    "attentive": {"DR": (9.82, 8.19, 26.14), "ekf": (5.37, 3.30, 12.49), "ukf": (1.06, 0.77, 2.18)},
}


#: attentive configurations the pier table compares against the passive one
ATTENTIVE = ("A1", "A2", "IG")
#: how a run reaches the backend: the direct loop (closed_loop), or a simulated vehicle that
#: speaks only messages to the online API and obeys its PTU commands (message_loop)
PATHS = ("direct", "messages")


@dataclass(frozen=True)
class PierSweepConfig:
    """The optional sweeps of the attentive configuration (same draws for every parameter set)."""

    #: grid spacings (m) of the salience map to try; empty: no grid sweep
    grid: tuple[float, ...] = ()
    #: step of the (alpha_a, alpha_o, alpha_d) simplex to try (it must divide 1); None: no alpha sweep
    alpha_step: Optional[float] = None
    #: scenario of the sweeps; None: the table's scenario
    scenario: Optional[str] = None
    #: estimator of the sweeps (the thesis's attentive gains are UKF's)
    backend: str = "ukf"
    #: draws per parameter set (seeds 0 .. runs - 1); a sweep tries many sets, so few draws each
    runs: int = 2

    def __post_init__(self) -> None:
        if self.backend not in BACKEND_NAMES:
            raise ConfigError(f"unknown backend {self.backend!r}; choose from {', '.join(BACKEND_NAMES)}")
        if self.runs < 1:
            raise ConfigError(f"runs must be >= 1, got {self.runs}")
        if self.alpha_step is not None:
            if not self.alpha_step > 0:
                raise ConfigError(f"the simplex step must be > 0, got {self.alpha_step}")
            simplex(self.alpha_step)  # a step that does not divide 1 fails now, not after the table


@dataclass(frozen=True)
class PierConfig:
    """What ``linegraph experiment pier`` runs; the defaults fly the thesis's Fort William comparison."""

    #: active scenario (name or JSON path): the pier D
    scenario: str = "attention_D"
    #: noise draws per configuration and backend; every one flies the same draws
    runs: int = 5
    #: estimators compared (dead reckoning is always added): the smoother and the better
    #: filter (the passive EKF diverges on the pier, docs/ATTENTION.md); ekf on request
    backends: tuple[str, ...] = ("ukf", "isam2")
    #: the attentive configuration of the thesis-style table (A1, A2 or IG): IG, the one that
    #: is at most FWD's error on the piers with one setting (docs/ATTENTION.md)
    attentive: str = "IG"
    #: attentive configurations of the paired table against the passive one (same draws)
    compare: tuple[str, ...] = ("A1", "A2", "IG")
    #: the passive configuration: FWD, the forward-looking head of the thesis's pier run
    passive: str = "FWD"
    #: the first draw: draws are the seeds seed0 .. seed0 + runs - 1
    seed0: int = 0
    #: run the passive / attentive table (false: only the sweeps and the --flow figure)
    table: bool = True
    #: "direct" (the closed loop hands the backend lines) or "messages" (the same draws through
    #: OnlineSlam's messages and PTU commands: whether the online path is the experiment's)
    path: str = "direct"
    sweep: PierSweepConfig = field(default_factory=PierSweepConfig)

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ConfigError(f"runs must be >= 1, got {self.runs}")
        if not self.backends:
            raise ConfigError("backends must name at least one backend")
        bad = [b for b in self.backends if b not in BACKEND_NAMES]
        if bad:
            raise ConfigError(f"unknown backend(s) {bad}; choose from {', '.join(BACKEND_NAMES)}")
        if self.attentive not in ATTENTIVE:
            raise ConfigError(f"attentive must be one of {', '.join(ATTENTIVE)}, got {self.attentive!r}")
        bad = [c for c in self.compare if c not in ATTENTIVE]
        if bad:
            raise ConfigError(f"compare: unknown attentive configuration(s) {bad}; choose from {', '.join(ATTENTIVE)}")
        if self.path not in PATHS:
            raise ConfigError(f"path must be one of {', '.join(PATHS)}, got {self.path!r}")
        if self.passive not in ALL_CONFIGS:
            raise ConfigError(f"unknown passive configuration {self.passive!r}; choose from {', '.join(ALL_CONFIGS)}")


#: the sonar of each path, as results.json's meta states it
SONAR_MODELS = {"direct": "line sensor (linegraph.sources.sim.line_sensor) sampled at the PTU's reached pan",
                "messages": "ray-cast multibeam LaserScan at the PTU's reached pan, lines by the online "
                            "frontend (linegraph.apps.experiments.message_loop)"}


def run_pier(cfg: PierConfig = PierConfig(), jobs: int = 1, scheduler: Optional[str] = None, client: Any = None,
             progress: bool = False) -> dict:
    """Passive vs attentive under each backend (and DR): ``{"passive": {...}, "attentive": {...}, "meta": {...}}``.

    ``jobs`` / ``scheduler`` / ``client`` say where the runs go
    (:func:`~linegraph.apps.experiments._parallel.run_tasks`); any of them gives the same table.
    """
    scenario, passive, attentive, backends = cfg.scenario, cfg.passive, cfg.attentive, cfg.backends
    seeds = list(range(cfg.seed0, cfg.seed0 + cfg.runs))
    t0 = time.perf_counter()
    tasks = [(scenario, "DR", "dr", s, None) for s in seeds]
    configs = list(dict.fromkeys((passive, attentive) + tuple(cfg.compare)))
    tasks += [(scenario, c, be, s, None) for c in configs for be in backends for s in seeds]
    task = message_task if cfg.path == "messages" else loop_task
    out = run_tasks(task, tasks, jobs=jobs, scheduler=scheduler, client=client, progress=progress,
                    desc="pier runs")
    by: dict[tuple, list] = {}
    for (_, c, be, _, _), r in zip(tasks, out):
        by.setdefault((c, be), []).append(r)
    dr = aggregate(by[("DR", "dr")])
    res: dict[str, Any] = {"passive": {"DR": dr}, "attentive": {"DR": dr}}
    for key, c in (("passive", passive), ("attentive", attentive)):
        for be in backends:
            res[key][be] = aggregate(by[(c, be)])
    res["configs"] = {c: {be: aggregate(by[(c, be)]) for be in backends} for c in configs}
    res["paired"] = {c: {be: paired(by[(c, be)], by[(passive, be)]) for be in backends}
                     for c in configs if c != passive}
    res["meta"] = {"experiment": "pier", "scenario": scenario, "runs": cfg.runs, "seeds": seeds,
                   "backends": list(backends), "passive": passive, "attentive": attentive, "compare": configs,
                   "path": cfg.path, "sonar_model": SONAR_MODELS[cfg.path],
                   "wall_time_s": round(time.perf_counter() - t0, 2)}
    return res


def format_pier_table(res: dict) -> str:
    """Markdown: one row per sensor, mean / std / max per backend, and the thesis's row below ours
    (pier D only: the thesis's numbers are of its Fort William pier, which attention_D models)."""
    bes = ["DR"] + list(res["meta"]["backends"])
    thesis = Path(str(res["meta"]["scenario"])).stem == "attention_D"
    head = "| sensor | " + " | ".join(f"{b} mean | {b} std | {b} max" for b in bes) + " | frames with lines |"
    lines = [head, "|" + "---|" * (2 + 3 * len(bes))]
    for key in ("passive", "attentive"):
        cells = []
        for b in bes:
            r = res[key][b]
            cells.append(f"{r['mean']:.2f} | {r['std']:.2f} | {r['max']:.2f}")
        fwl = np.mean([res[key][b]["frames_with_lines"] for b in bes if b != "DR"])
        name = f"{key} ({res['meta'][key]})"
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {fwl:.2f} |")
        if thesis:
            th = THESIS_PIER[key]
            tcells = [" | ".join("%.2f" % v for v in th[b]) if b in th else " |  | " for b in bes]
            lines.append(f"| thesis {key} | " + " | ".join(tcells) + " |  |")
    m = res["meta"]
    note = " The thesis's row has DR, EKF and UKF only." if thesis else ""
    return f"Pier ({m['scenario']}), {m['runs']} draws{_path_note(m)}, XY error (m).{note}\n\n" + "\n".join(lines) + "\n"


def _path_note(meta: dict) -> str:
    """`` through messages`` for a table of the message path (the direct one's title is as before)."""
    return " through messages" if meta.get("path") == "messages" else ""


def paired(runs: list[dict], reference: list[dict]) -> dict:
    """Draw-by-draw comparison of two configurations flown on the same draws (in seed order):
    ``diff`` the mean of ``d_s = mean_s(config) - mean_s(reference)`` (m), ``se2`` twice its
    standard error, ``lower`` the fraction of draws with ``d_s < 0``, ``ratio`` the ratio of means."""
    a = np.array([r["mean"] for r in runs])
    b = np.array([r["mean"] for r in reference])
    d = a - b
    se2 = 2.0 * d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
    return {"diff": float(d.mean()), "se2": float(se2), "lower": float(np.mean(d < 0)),
            "ratio": float(a.mean() / max(b.mean(), 1e-12))}


def format_paired_table(res: dict) -> str:
    """Markdown: each configuration's mean XY error per backend and, for the attentive ones,
    the paired difference to the passive one (same draws)."""
    m = res["meta"]
    bes = m["backends"]
    head = "| config | " + " | ".join(f"{b} mean (m) | {b} - {m['passive']} (m, +-2 SE) | {b} lower" for b in bes) + " |"
    lines = [head, "|" + "---|" * (1 + 3 * len(bes))]
    for c in m["compare"]:
        cells = []
        for b in bes:
            r = res["configs"][c][b]
            if c == m["passive"]:
                cells.append(f"{r['mean']:.2f} |  | ")
            else:
                p = res["paired"][c][b]
                cells.append(f"{r['mean']:.2f} | {p['diff']:+.2f} +- {p['se2']:.2f} (x{p['ratio']:.2f}) | {100 * p['lower']:.0f} %")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return (f"Pier ({m['scenario']}), {m['runs']} draws{_path_note(m)}, paired against {m['passive']} (XY error, m)\n\n"
            + "\n".join(lines) + "\n")


def simplex(step: float = 0.1) -> list[tuple[float, float, float]]:
    """Every ``(alpha_a, alpha_o, alpha_d)`` with entries in ``[0, 1]`` on a ``step`` lattice summing to 1."""
    n = int(round(1.0 / step))
    if n < 1 or abs(n * step - 1.0) > 1e-9:
        raise ConfigError(f"the simplex step must divide 1, got {step}")
    return [(round(i / n, 6), round(j / n, 6), round((n - i - j) / n, 6)) for i in range(n + 1) for j in range(n + 1 - i)]


def sweep(scenario: str, config: str, backend: str, runs: int, param_sets: Sequence[dict], jobs: int = 1,
          scheduler: Optional[str] = None, client: Any = None, progress: bool = False,
          desc: Optional[str] = None) -> list[dict]:
    """Mean / std / max XY error of ``config`` for each parameter set (same draws for all)."""
    seeds = list(range(int(runs)))
    tasks = [(scenario, config, backend, s, dict(p)) for p in param_sets for s in seeds]
    out = run_tasks(loop_task, tasks, jobs=jobs, scheduler=scheduler, client=client, progress=progress, desc=desc)
    rows = []
    for i, p in enumerate(param_sets):
        a = aggregate(out[i * len(seeds):(i + 1) * len(seeds)])
        rows.append({"params": dict(p), **{k: a[k] for k in ("mean", "std", "max", "frames_with_lines")}})
    return rows


def flow_field(segments: np.ndarray, bounds: tuple[float, float, float, float], step: float = 1.0,
               policy: str = "A1", **params) -> dict[str, np.ndarray]:
    """Best look direction (map frame, rad) at each point of a grid over ``bounds``.

    At each point the vehicle is placed with heading 0 (+X) and the salience map of the true
    map ``segments`` is evaluated (:func:`~linegraph.attention.salience.salience_maps`); the
    winner's bearing is the look direction, its ``S_map`` value the strength (NaN when nothing
    lies within range).
    """
    from linegraph.attention.salience import salience_maps

    xmin, ymin, xmax, ymax = bounds
    xs = np.arange(xmin + 0.5 * step, xmax, step)
    ys = np.arange(ymin + 0.5 * step, ymax, step)
    X, Y = np.meshgrid(xs, ys)
    ang = np.full(X.shape, np.nan)
    val = np.full(X.shape, np.nan)
    for idx in np.ndindex(X.shape):
        m = salience_maps((X[idx], Y[idx], 0.0), segments, 0.0, policy, **params)
        if m.winner is not None:
            ang[idx] = m.winner_bearing
            val[idx] = m.s_map[m.winner]
    return {"x": X, "y": Y, "direction": ang, "strength": val}


def plot_flow(scenario: str, path: Path, step: float = 1.0, policy: str = "A1", ax=None, **params):
    """Draw the flow diagram of ``scenario`` (walls, arrows of the best look direction); save to ``path``."""
    from linegraph.plotting import pyplot

    plt = pyplot()

    from linegraph.apps.experiments.closed_loop import load_active

    asc = load_active(scenario)
    segs = asc.base.map.segments
    p = asc.attention_params()
    p.update(params)
    x0, y0, x1, y1 = asc.base.map.bounds()
    f = flow_field(segs, (x0, y0, x1, y1), step, policy, **p)
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(9, 9 * max(0.4, (y1 - y0) / max(x1 - x0, 1e-9))))
    for i, s in enumerate(segs):
        ax.plot(s[:, 0], s[:, 1], "k-", lw=1.5, label="walls (true map)" if i == 0 else None)
    ok = np.isfinite(f["direction"])
    q = ax.quiver(f["x"][ok], f["y"][ok], np.cos(f["direction"][ok]), np.sin(f["direction"][ok]), f["strength"][ok],
                  cmap="viridis", scale=1.0 / (0.7 * step), scale_units="xy", angles="xy", width=0.003,
                  label=f"best look direction ({policy}) of a vehicle here, heading +x")
    none = ~ok
    if none.any():
        ax.plot(f["x"][none], f["y"][none], ".", color="0.7", ms=3, label=f"no wall within {p['max_range']:.0f} m")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Attention flow ({policy}): best look direction, {scenario}, r_max {p['max_range']:.0f} m, "
                 f"grid {step:g} m")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=3, fontsize=8, frameon=False)
    if own:
        fig.colorbar(q, ax=ax, label="S_map of the winning look point (dimensionless, 0-1)", shrink=0.7)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
    return f


def _parser():
    from linegraph.apps.commandline import add_flag, comma_list, command_parser, float_list

    p = command_parser("linegraph experiment pier", __doc__.split("\n\n")[0], PierConfig)
    add_flag(p, "--scenario", PierConfig, "scenario", "active scenario")
    add_flag(p, "--runs", PierConfig, "runs", "noise draws per configuration", type=int)
    add_flag(p, "--backends", PierConfig, "backends", "comma-separated backends", type=comma_list)
    add_flag(p, "--attentive", PierConfig, "attentive", "the attentive configuration", choices=ATTENTIVE)
    add_flag(p, "--compare", PierConfig, "compare", "attentive configurations of the paired table", type=comma_list)
    add_flag(p, "--path", PierConfig, "path", "direct closed loop, or through the online API's messages",
             choices=PATHS)
    add_flag(p, "--skip-table", PierConfig, "table", "only the sweeps / flow diagram", action="store_const",
             const=False)
    add_flag(p, "--sweep-grid", PierConfig, "sweep.grid", "grid spacings (m) to sweep, e.g. 0.1,0.6,1.2,2.4,3.6",
             type=float_list)
    add_flag(p, "--sweep-alpha", PierConfig, "sweep.alpha_step", "simplex step for the alpha sweep, e.g. 0.1",
             type=float)
    add_flag(p, "--sweep-scenario", PierConfig, "sweep.scenario", "scenario of the sweeps (none: --scenario)")
    add_flag(p, "--sweep-backend", PierConfig, "sweep.backend", "estimator of the sweeps", choices=BACKEND_NAMES)
    add_flag(p, "--sweep-runs", PierConfig, "sweep.runs", "draws per parameter set", type=int)
    p.add_argument("--out", type=Path, required=True, help="output directory (results.json, table.md, config.json)")
    p.add_argument("--jobs", type=int, default=1, help="local worker processes (-1: all cores)")
    p.add_argument("--scheduler", default=None, help="address of a running Dask scheduler")
    p.add_argument("--flow", type=Path, default=None, help="write the attention flow diagram to this PNG")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run_sweeps(cfg: PierConfig, jobs: int = 1, scheduler: Optional[str] = None, client: Any = None,
               progress: bool = False) -> dict:
    """The sweeps ``cfg.sweep`` asks for: ``{"sweep_grid": {...}, "sweep_alpha": {...}}`` (those run)."""
    sw = cfg.sweep
    sc = sw.scenario or cfg.scenario
    res: dict[str, Any] = {}
    kinds = [("sweep_grid", [{"grid_spacing": g} for g in sw.grid])]
    if sw.alpha_step:
        sets = [{"alpha_a": x, "alpha_o": y, "alpha_d": z} for x, y, z in simplex(sw.alpha_step)]
        kinds.append(("sweep_alpha", sets))
    for key, sets in kinds:
        if sets:
            rows = sweep(sc, cfg.attentive, sw.backend, sw.runs, sets, jobs, scheduler, client, progress,
                         desc=key.replace("_", " "))
            res[key] = {"scenario": sc, "backend": sw.backend, "runs": sw.runs, "rows": rows}
    return res


def _print_sweeps(res: dict) -> None:
    if "sweep_grid" in res:
        print("grid spacing sweep:")
        for r in res["sweep_grid"]["rows"]:
            print(f"  g_s {r['params']['grid_spacing']:.2f} m: mean {r['mean']:.3f} std {r['std']:.3f} max {r['max']:.3f}")
    if "sweep_alpha" in res:
        print("alpha sweep, best five (alpha_a, alpha_o, alpha_d):")
        for r in sorted(res["sweep_alpha"]["rows"], key=lambda r: r["mean"])[:5]:
            p = r["params"]
            print(f"  ({p['alpha_a']:.1f}, {p['alpha_o']:.1f}, {p['alpha_d']:.1f}): mean {r['mean']:.3f}")


def main(argv: Optional[Sequence[str]] = None) -> int:
    """``linegraph experiment pier``: the table and the sweeps of ``--config`` / the flags, written to ``--out``."""
    from linegraph.apps.commandline import command_config, write_config

    a = _parser().parse_args(argv)
    cfg = command_config(PierConfig, a)
    check_output_folder(a.out)  # before the work, not after it
    a.out.mkdir(parents=True, exist_ok=True)
    write_config(cfg, a.out)
    res: dict[str, Any] = {}
    if cfg.table:
        res = run_pier(cfg, a.jobs, a.scheduler, progress=not a.quiet)
        table = format_pier_table(res) + "\n" + format_paired_table(res)
        atomic_write_text(a.out / "table.md", table)
        print(table, end="")
    sweeps = run_sweeps(cfg, a.jobs, a.scheduler, progress=not a.quiet)
    _print_sweeps(sweeps)
    res.update(sweeps)
    if a.flow:
        plot_flow(cfg.scenario, a.flow)
        print(f"wrote {a.flow}")
    if res:
        write_json(a.out / "results.json", res, indent=1)
        print(f"wrote {a.out / 'results.json'}")
    return 0


def plot_salience_figure(scenario: str, pose=(1.0, 1.0, 0.3), prev_pan: float = np.deg2rad(-150.0),
                         path: Optional[Path] = None, **params):
    """The thesis's salience figure: incidence, overlap, distance weights, ``S_comb``, IoLR and the
    final ``S_map`` (A2) over the grid around ``pose`` in the true map of ``scenario``.

    Panels are in the vehicle frame (x forward, y left); the winner is marked. Returns the figure
    (saved to ``path`` when given).
    """
    from linegraph.plotting import pyplot

    plt = pyplot()

    from linegraph.apps.experiments.closed_loop import load_active
    from linegraph.attention.salience import salience_maps
    from linegraph.geometry import inverse_transform_points

    asc = load_active(scenario)
    p = asc.attention_params()
    p.update(params)
    m = salience_maps(pose, asc.base.map.segments, prev_pan, "A2", **p)
    g = m.grid
    panels = [("incidence G_a", m.incidence), ("overlap G_o", m.overlap), ("distance G_d", m.distance),
              ("S_comb", m.s_comb), ("IoLR (prev pan %.0f deg)" % np.rad2deg(prev_pan), m.s_iolr), ("S_map (A2)", m.s_map)]
    fig, axes = plt.subplots(2, 3, figsize=(13, 8.5))
    walls = [inverse_transform_points(pose, s) for s in asc.base.map.segments]
    for ax, (title, v) in zip(axes.ravel(), panels):
        sc = ax.scatter(g.x, g.y, c=v, s=max(4.0, 60.0 * g.spacing), cmap="viridis", marker="s")
        for i, w in enumerate(walls):
            ax.plot(w[:, 0], w[:, 1], "r-", lw=2, label="walls (true map)" if i == 0 else None)
        if m.winner is not None:
            ax.plot(g.x[m.winner], g.y[m.winner], "w*", ms=14, mec="k", label="winner (S_map maximum)")
        ax.plot(0, 0, "k^", ms=9, label="vehicle (faces +x)")
        ax.set_xlim(-g.max_range, g.max_range)
        ax.set_ylim(-g.max_range, g.max_range)
        ax.set_aspect("equal")
        ax.set_title(title)
        ax.set_xlabel("x forward (m)")
        ax.set_ylabel("y left (m)")
        fig.colorbar(sc, ax=ax, shrink=0.75, label="weight (dimensionless, 0-1)")
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, frameon=False,
               title=f"squares: look points of the grid ({g.spacing:g} m), coloured by each panel's weight")
    fig.suptitle(f"Salience around pose {tuple(round(float(v), 2) for v in pose)} (m, m, rad) in {scenario}, "
                 "vehicle frame")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=100, bbox_inches="tight")
        plt.close(fig)
    return fig
