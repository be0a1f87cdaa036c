"""``linegraph marina``: the St. Pere Pescador log through one backend, evaluated against DGPS.

Stream: Control (10 Hz, MTi clock) + one calibrated compass Heading at every keyframe time
from :mod:`~linegraph.marina.navigation`, one LineScan per 360-deg turn (its last ping) from
:mod:`~linegraph.marina.scans`. Outputs in ``out``
(mirroring :mod:`linegraph.pipeline`): ``trajectory.tum`` (keyframe poses, log time s, x east
/ y north m after the first-300-s rigid fit), ``ground_truth.tum`` (DGPS at the same times),
``metrics.json``, ``map.json`` (landmarks in the same aligned frame), ``config.json``,
``trajectory.png`` (trajectories over DGPS with the wall map) and ``error.png``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Optional

import numpy as np

from linegraph.backends.association import AssociationConfig
from linegraph.backends.base import BackendConfig, make_backend
from linegraph.marina.navigation import NavConfig
from linegraph.marina.scans import ScanConfig


@dataclass(frozen=True)
class MarinaConfig:
    """Everything that sets a marina run (reasons for each value: docs/MARINA.md)."""

    nav: NavConfig = field(default_factory=NavConfig)
    scan: ScanConfig = field(default_factory=ScanConfig)
    align_window: float = 300.0
    association: AssociationConfig = field(default_factory=lambda: AssociationConfig(alpha=0.99, max_gap=3.0))
    initial_sigma: tuple[float, float, float] = (0.01, 0.01, 0.01)
    min_observations: int = 2
    #: robust kernel on the line observations (None, "huber", "cauchy"; every line backend)
    robust: Optional[str] = "cauchy"
    #: how often (keyframes) the batch backend re-solves, so association sees fresh poses
    batch_every: int = 2
    #: factor graphs: sightings before a line becomes a landmark (delayed initialisation)
    confirm_observations: int = 1
    #: iSAM2 relinearisation: with 218 keyframes the graph is small, so relinearise every
    #: step (threshold 0.01, skip 1) and iSAM2 converges to the batch solution
    relinearize_threshold: float = 0.01
    relinearize_skip: int = 1
    #: factor graphs: joint DVL scale ``s ~ N(1, sigma^2)`` (ScaledOdometryFactor); None: off.
    #: Chosen by map entropy (``python -m linegraph.marina.select``; docs/MARINA.md)
    odometry_scale_sigma: Optional[float] = None


@dataclass
class MarinaStream:
    events: list
    t0: float
    psi0: float
    nav: Any
    track_t: np.ndarray
    track: np.ndarray
    clouds: dict
    n_scans: int
    #: time of every scan of the stream (the same key as ``clouds``; its keyframe's time)
    cloud_times: dict = field(default_factory=dict)


def build_stream(data, cfg: MarinaConfig = MarinaConfig(), scan_indices=None,
                 t_end: float = np.inf) -> MarinaStream:
    """Navigation + scan events, time-ordered, starting at the first usable scan's first ping."""
    from linegraph.datasets import point_times
    from linegraph.marina.navigation import dead_reckon, navigation_events, navigation_series
    from linegraph.marina.scans import scan_events

    nav = navigation_series(data.dvl, data.mti, cfg.nav)
    track = dead_reckon(nav, heading=cfg.nav.compensation_heading)
    tp = point_times(data.scans, data.pings)
    scans, clouds = scan_events(data.scans, tp, nav.t, track, cfg.scan, scan_indices)
    if len(clouds) != len(scans):  # scan_events makes one cloud per event, in order
        raise RuntimeError(f"{len(clouds)} clouds for {len(scans)} scans")
    times = {key: s.t for key, s in zip(clouds, scans)}
    scans = [s for s in scans if s.t <= t_end]
    if not scans:
        raise ValueError("no scan lies inside the navigation log")
    t0 = max(float(nav.t[0]), float(data.dgps.time[0]))
    t1 = min(scans[-1].t, float(data.dgps.time[-1]))
    n_all = len(scans)
    scans = [s for s in scans if t0 <= s.t <= t1]
    if len(scans) < 0.9 * n_all:
        # the run is evaluated against DGPS, so it covers only the DGPS span; say so loudly
        import warnings

        warnings.warn(f"only {len(scans)} of {n_all} scans lie inside the DGPS log "
                      f"({data.dgps.time[0]:.0f}-{data.dgps.time[-1]:.0f} s); the others are not estimated "
                      "(truncated DGPS file?)", stacklevel=2)
    nav_ev = navigation_events(nav, cfg.nav, t0, t1, heading_times=[s.t for s in scans])
    # stable sort: at equal times navigation first, so a keyframe sees its own odometry
    events = sorted(nav_ev + scans, key=lambda e: e.t)
    psi0 = float(np.interp(t0, nav.t, np.unwrap(nav.psi)))
    cloud_times = {key: t for key, t in times.items() if t0 <= t <= t1 and t <= t_end}
    return MarinaStream(events, t0, psi0, nav, nav.t, track, clouds, len(scans), cloud_times)


def _graph_config(cfg: MarinaConfig):
    from linegraph.backends.graph import GraphConfig

    return GraphConfig(batch_every=cfg.batch_every, relinearize_threshold=cfg.relinearize_threshold,
                       relinearize_skip=cfg.relinearize_skip)


def _make_backend(name: str, bcfg: BackendConfig, graph=None):
    """:func:`make_backend`; the factor-graph backends also take a :class:`GraphConfig`."""
    if graph is not None and name in ("isam2", "batch"):
        return make_backend(name, bcfg, graph=graph)
    return make_backend(name, bcfg)


def backend_config(cfg: MarinaConfig, psi0: float) -> BackendConfig:
    """The :class:`BackendConfig` of a marina run starting at heading ``psi0``."""
    return BackendConfig(initial_pose=(0.0, 0.0, psi0), initial_sigma=cfg.initial_sigma,
                         association=cfg.association, min_observations=cfg.min_observations,
                         robust=cfg.robust, confirm_observations=cfg.confirm_observations,
                         odometry_scale_sigma=cfg.odometry_scale_sigma)


def run_marina(backend_name: str, data=None, cfg: MarinaConfig = MarinaConfig(), out: Optional[Path] = None,
               plot: bool = True, progress: bool = True, scan_indices=None, t_end: float = np.inf,
               on_backend=None) -> dict:
    """Run one backend on the marina log; return the metrics (and write ``out`` when given).

    ``metrics["map_entropy"]`` is the DGPS-free map consistency of the estimate
    (:func:`linegraph.marina.consistency.trajectory_map_entropy`, nats, 0.5-m cells;
    ``map_entropy_025m`` on 0.25-m cells). ``on_backend``
    (optional) is called with the backend object before the run, e.g. to instrument it.
    """
    from linegraph.marina.consistency import trajectory_map_entropy
    from linegraph.datasets import load_bundled
    from linegraph.marina.evaluate import dgps_track, evaluate
    from linegraph.runner import run

    data = load_bundled() if data is None else data
    stream = build_stream(data, cfg, scan_indices, t_end)
    bcfg = backend_config(cfg, stream.psi0)
    backend = _make_backend(backend_name, bcfg, _graph_config(cfg))
    if on_backend is not None:
        on_backend(backend)
    res = run(backend, stream.events, progress=progress, total=len(stream.events), desc=f"marina {backend_name}")
    est = res.estimate
    gt_t, gt = dgps_track(data.dgps)
    aligned, err, stats, (R, t) = evaluate(est.times, est.poses, gt_t, gt, cfg.align_window)
    duration = float(est.times[-1] - est.times[0])
    metrics: dict[str, Any] = {"backend": backend_name, "keyframes": int(len(est.times)),
                               "landmarks": len(est.landmarks), "duration_s": duration,
                               "runtime_s": res.runtime_s, "realtime_factor": duration / max(res.runtime_s, 1e-9),
                               "align_window_s": cfg.align_window,
                               "align_rotation_deg": float(np.rad2deg(np.arctan2(R[1, 0], R[0, 0]))),
                               "mti_offset_deg": float(np.rad2deg(stream.nav.mti_offset)),
                               "gyro_bias_rad_s": stream.nav.gyro_bias,
                               "compass_lag_s": stream.nav.compass_lag,
                               "compass_deviation_deg": [float(np.rad2deg(c)) for c in stream.nav.deviation],
                               "compass_residual_deg": float(np.rad2deg(stream.nav.compass_residual)),
                               "dvl_bottom_track": stream.nav.n_bottom, "dvl_water_track": stream.nav.n_water,
                               "dvl_dropped": stream.nav.n_dropped,
                               "map_entropy": trajectory_map_entropy(stream, est, cell=0.5),
                               "map_entropy_025m": trajectory_map_entropy(stream, est, cell=0.25)}
    if cfg.odometry_scale_sigma is not None and hasattr(backend, "scale"):
        metrics["odometry_scale"] = float(backend.scale)
    metrics.update(stats)
    dr_err = None
    if backend_name != "dr":
        dr = run(_make_backend("dr", bcfg), stream.events)
        dr_al, dr_err, dr_stats, _ = evaluate(dr.estimate.times, dr.estimate.poses, gt_t, gt, cfg.align_window,
                                              "dr_xy_error")
        metrics.update(dr_stats)
        dr_err = (dr.estimate.times, dr_err)
        metrics["ratio_to_dr_mean"] = stats["xy_error_mean"] / dr_stats["dr_xy_error_mean"]
    else:
        dr_al = None
    if out is not None:
        _write(Path(out), backend_name, cfg, est, aligned, err, (R, t), gt_t, gt, metrics, dr_al, dr_err, plot)
    return metrics


def _write(out: Path, name, cfg, est, aligned, err, Rt, gt_t, gt, metrics, dr_al, dr_err, plot) -> None:
    from linegraph.evaluation import interpolate_poses, write_tum
    from linegraph.jsonio import write_json

    out.mkdir(parents=True, exist_ok=True)
    R, t = Rt
    write_tum(out / "trajectory.tum", est.times, aligned)
    write_tum(out / "ground_truth.tum", est.times, interpolate_poses(est.times, gt_t, gt))
    write_json(out / "metrics.json", metrics)
    segs = [(s @ R.T + t) for s in est.landmark_segments()]
    lms = []
    for lm, s in zip(est.landmarks, segs):
        d = lm.to_dict()
        d["endpoints_aligned"] = np.round(s, 4).tolist()
        lms.append(d)
    (out / "map.json").write_text(json.dumps({"frame": "W (first pose); endpoints_aligned: east/north m after the "
                                              "first-300-s fit", "rotation": R.tolist(), "translation": t.tolist(),
                                              "landmarks": lms}, indent=1))
    write_json(out / "config.json", asdict(cfg))
    if plot:
        from linegraph.plotting import pyplot

        plt = pyplot()
        fig, ax = plt.subplots(figsize=(8, 8))
        for k, s in enumerate(segs):
            ax.plot(s[:, 0], s[:, 1], color="tab:red", lw=1, label="mapped walls" if k == 0 else None)
        ax.plot(gt[:, 0], gt[:, 1], "k-", lw=1, label="DGPS")
        if dr_al is not None:
            ax.plot(dr_al[:, 0], dr_al[:, 1], color="tab:orange", ls="--", lw=1, label="dead reckoning")
        ax.plot(aligned[:, 0], aligned[:, 1], color="tab:blue", lw=1.2, label=name)
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.legend(fontsize=8)
        ax.set_title(f"marina: {name}, mean XY error {metrics['xy_error_mean']:.2f} m")
        fig.tight_layout()
        fig.savefig(out / "trajectory.png", dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(8, 3.5))
        tt = est.times - est.times[0]
        ax.plot(tt, err, label=name)
        if dr_err is not None:
            ax.plot(dr_err[0] - est.times[0], dr_err[1], label="dr")
        ax.axvspan(0, cfg.align_window, color="0.9", label="alignment window")
        ax.set_xlabel("time since start [s]")
        ax.set_ylabel("XY error [m]")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "error.png", dpi=110)
        plt.close(fig)


def load_data(path=None):
    """The bundled copy (default), another bundle folder, or the original distribution: a
    folder holding ``st_pere_pescador/`` and ``st_pere_pescador_keyframe_pcd/`` as shipped."""
    from linegraph.datasets import load_bundled, load_original

    if path is None:
        return load_bundled()
    root = Path(path)
    nav, pcd = root / "st_pere_pescador", root / "st_pere_pescador_keyframe_pcd"
    if nav.is_dir() and pcd.is_dir():
        return load_original(nav, pcd)
    return load_bundled(root)


def main(args) -> int:
    """CLI entry: ``args.backend``, ``args.data`` (None: bundled), ``args.out``, ``args.no_plot``, ``args.quiet``."""
    data = load_data(args.data)
    m = run_marina(args.backend, data, out=Path(args.out), plot=not args.no_plot, progress=not args.quiet)
    keys = ["xy_error_mean", "xy_error_std", "xy_error_max", "xy_error_rmse", "dr_xy_error_mean",
            "ratio_to_dr_mean", "runtime_s", "realtime_factor", "keyframes", "landmarks", "map_entropy"]
    print(" ".join(f"{k}={m[k]:.3g}" for k in keys if k in m), file=sys.stdout)
    print(f"results written to {args.out}")
    return 0
