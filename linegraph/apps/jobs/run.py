"""``linegraph run``: SLAM on a ROS 1 / ROS 2 bag of your own vehicle.

The bag is read with the vehicle config (:class:`~linegraph.sources.vehicle.VehicleConfig`: topics,
sonar mounting, everything else defaulted) and run through one backend, either as a replay
of the whole bag (:func:`linegraph.sources.vehicle.bag_recording`, then the pipeline's loop) or
message by message through the online API (:class:`linegraph.apps.online.OnlineSlam`, with the
per-message latency in the metrics). Outputs as every run folder
(:mod:`linegraph.evaluation.outputs`); with ground truth, errors after a rigid fit over the
first ``vehicle.align_window`` s, beside dead reckoning on the same events.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Optional

from linegraph.estimation.backends import BACKEND_NAMES, BackendConfig
from linegraph.sources.bags import bag_info
from linegraph.sources.bags.messages import COMPRESSED_IMAGE, IMAGE
from linegraph.config import to_dict
from linegraph.errors import ConfigError
from linegraph.apps.online import OnlineSlam, vehicle_backend_config
from linegraph.apps.pipeline import JobResult, RunResult, complete_job, run_job
from linegraph.evaluation.outputs import check_run_folder
from linegraph.sources.vehicle import VehicleConfig, bag_recording
from linegraph.sources.vehicle.config import SonarConfig
from linegraph.sources.vehicle.source import bag_errors, read_bag_samples, vehicle_recording


@dataclass(frozen=True)
class RunConfig(VehicleConfig):
    """What ``linegraph run`` runs: the vehicle (its fields at the top level, so the minimal
    vehicle.toml is ``[topics]`` and ``[sonar]``), the estimator and the backend's settings."""

    #: where the sonar sits must be stated in the file ([sonar] x, y, yaw_deg): here they
    #: default to None, "not stated", which run and --dry-run refuse (require_mounting)
    sonar: SonarConfig = field(default_factory=lambda: SonarConfig(x=None, y=None, yaw_deg=None))
    #: which estimator runs (dr, isam2, batch, ekf, ukf)
    backend_name: str = "isam2"
    #: defaults for a vehicle nobody tuned them for (linegraph.apps.online.vehicle_backend_config)
    backend: BackendConfig = field(default_factory=vehicle_backend_config)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.backend_name not in BACKEND_NAMES:
            raise ConfigError(f"unknown backend {self.backend_name!r}; choose from {', '.join(BACKEND_NAMES)}")

    @property
    def vehicle(self) -> VehicleConfig:
        """The vehicle part alone."""
        return VehicleConfig(**{f.name: getattr(self, f.name) for f in fields(VehicleConfig)})


def dry_run(cfg: RunConfig, bag) -> str:
    """What the bag holds and which topic fills each role of the config (``run --dry-run``)."""
    info = bag_info(bag, image=cfg.sonar.image)
    lines = [info.format(), "", "the vehicle config would use:"]
    roles = cfg.vehicle.topic_roles()
    for role in ("sonar", "velocity", "imu", "pan", "ground_truth"):
        topic = roles.get(role)
        if topic is None:
            lines.append(f"  {role:<13} -")
            continue
        t = info.topic(topic)  # a BagError listing the topics when the bag lacks it
        ok = role in t.roles
        lines.append(f"  {role:<13} {topic} ({t.msgtype}, {t.count} messages)"
                     + ("" if ok else f"  <- not a type {role} takes"))
        if role == "sonar" and t.image:
            lines.append(f"  {'':<13} {t.image}")
            if t.msgtype in (IMAGE, COMPRESSED_IMAGE):
                cfg.sonar.image.require(t.msgtype)  # the geometry an Image does not carry
    cfg.vehicle.require_topics()
    cfg.sonar.require_mounting()
    return "\n".join(lines)


def _online(cfg: RunConfig, bag: Path, progress: bool) -> tuple[OnlineSlam, RunResult]:
    """Replay ``bag`` message by message through :class:`OnlineSlam`: the finished OnlineSlam and its run."""
    from tqdm import tqdm  # a second of import only when a bag is replayed

    slam = OnlineSlam(cfg.vehicle, cfg.backend_name, cfg.backend)
    slam.warm_up()  # as a live node does before it subscribes: the latency is the keyframes'
    bar = tqdm(desc=f"{bag.name} {cfg.backend_name} online", unit="msg", mininterval=0.5, leave=False,
               disable=not progress)
    with bag_errors(bag):
        for role, sample in read_bag_samples(bag, cfg.vehicle):
            slam.add_sample(role, sample)
            bar.update(1)
        bar.close()
        result = slam.finish()
    return slam, result


def write_online_run(cfg: RunConfig, slam: OnlineSlam, result: RunResult, source: Path, out: Optional[str | Path],
                     plot: bool = True, storage: Optional[str] = None, metrics: Optional[dict] = None) -> JobResult:
    """Score and write the finished ``slam`` (``result = slam.finish()``, made with
    ``keep_history``) as ``linegraph run --online`` does: the one writer of an online run's
    folder, for a bag replayed here or a live node's stream (``storage`` names it then, e.g.
    ``"ROS 1 live"``, and ``source`` labels the run instead of a bag path); ``metrics`` are added."""
    rec = vehicle_recording(source, cfg.vehicle, slam.source, slam.events, slam.truth, storage=storage, online=True)
    return complete_job(rec, cfg.backend_name, cfg.backend, result, out, to_dict(cfg), plot,
                        {**slam.latency_stats(), **(slam.ptu.stats() if slam.ptu is not None else {}), **(metrics or {})})


def run_bag(cfg: RunConfig, bag, out: Optional[str | Path] = None, plot: bool = True, progress: bool = True,
            online: bool = False) -> JobResult:
    """Run ``cfg`` on the bag at ``bag``; write ``out`` when given (module docstring)."""
    cfg.require_topics()
    cfg.sonar.require_mounting()
    if out is not None:
        check_run_folder(out)
    if not online:
        rec = bag_recording(bag, cfg.vehicle)
        return run_job(rec, cfg.backend_name, cfg.backend, out, to_dict(cfg), plot, progress)
    slam, result = _online(cfg, Path(bag), progress)
    return write_online_run(cfg, slam, result, Path(bag), out, plot)
