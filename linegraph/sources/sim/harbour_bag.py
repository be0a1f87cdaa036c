"""Simulated ROS bags of a vehicle surveying a harbour: the sensors a new user's vehicle has.

The ``harbour`` scenario's walls and trajectory (``linegraph/sources/data/scenarios/harbour.json``)
are flown ``laps`` times; the bag holds, with header stamps from ``t0``:

* ``/sonar/scan`` -- a forward-looking multibeam (``LaserScan``, ``beams`` beams over
  ``fov_deg``, first returns ray-cast to ``range_max``, Gaussian range noise, dropouts as
  ``inf``), or an MSIS (one single-beam ``LaserScan`` per ping, the head stepping
  ``step_deg``, each bin's echo a Gaussian about the wall's range plus background noise);
  or the same two as images, as real drivers publish them (``sonar = "fls_image"``: uint8
  ``ProjectedSonarImage`` frames of ``image_bins`` bins at ``image_rate``; ``"msis_image"``:
  one beam a message), drawn by :mod:`linegraph.sources.sim.sonar_images` with speckle, side lobes, a
  seabed band, near-field ringing, a falling gain and fish;
* ``/dvl/twist`` -- body velocity with a scale error ``dvl_scale`` and white noise, its message
  claiming ``dvl_sigma``;
* ``/imu/data`` -- the yaw rate with a small bias and noise, and a compass whose bias wanders
  ``compass_drift_deg`` (a sinusoid of period ``compass_period`` s) while its message claims
  ``compass_claimed_deg``;
* ``/gt/pose`` -- the true pose (``PoseStamped``), for evaluation.

``outages`` silence a topic over stretches of the survey (a truth that starts late, a sonar
that stops before the end), as logs of real vehicles have them.

The sonar sits at ``mount`` in the vehicle frame (the vehicle config's ``[sonar]``). One
seed gives the same bag.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from linegraph.sources.bags.write import (Topic, imus, laser_scans, poses, projected_sonar_images, sonar_pings, twists,
                                  write_bag)
from linegraph.errors import ConfigError
from linegraph.factors.odometry import motion_model
from linegraph.frontend.simulate import cast_rays
from linegraph.geometry import compose, interpolate_poses, wrap_angle
from linegraph.sources.sim.scenario import load_scenario, true_controls
from linegraph.sources.sim.sonar_images import FlsImageConfig, MsisImageConfig, fls_geometry, iter_fls_images, msis_beams

#: the simulated sonars
SONARS = ("multibeam", "msis", "fls_image", "msis_image")

#: the message dtype each image scale is written as
_DTYPES = {"uint8": "uint8", "uint16": "uint16", "float32": "float32", "db": "float32"}

#: the topics of a simulated bag, as a vehicle config's [topics] names them
TOPICS = {"sonar": "/sonar/scan", "velocity": "/dvl/twist", "imu": "/imu/data", "ground_truth": "/gt/pose"}


@dataclass(frozen=True)
class HarbourBagConfig:
    """The simulated survey and its sensors (module docstring); defaults: the harbour of docs/OWN_DATA.md §6."""

    scenario: str = "harbour"
    laps: int = 1
    #: "multibeam" / "msis" (LaserScan), or image sonars as real drivers publish them:
    #: "fls_image" (ProjectedSonarImage frames) and "msis_image" (one beam a message)
    sonar: str = "multibeam"
    seed: int = 0
    t0: float = 1_700_000_000.0
    mount: tuple[float, float, float] = (0.4, 0.0, 0.0)
    beams: int = 256
    fov_deg: float = 130.0
    range_max: float = 30.0
    range_noise: float = 0.05
    frame_rate: float = 5.0
    dropout: float = 0.05
    ping_rate: float = 20.0
    step_deg: float = 1.8
    bin_size: float = 0.1
    dvl_rate: float = 5.0
    dvl_scale: float = 1.03
    dvl_noise: float = 0.01
    dvl_sigma: float = 0.01
    imu_rate: float = 20.0
    gyro_bias: float = 2e-4
    gyro_noise: float = 2e-3
    compass_drift_deg: float = 4.0
    compass_period: float = 600.0
    compass_noise_deg: float = 0.3
    compass_claimed_deg: float = 1.0
    truth_rate: float = 10.0
    #: image sonars: range bins of an FLS frame (500 to 30 m: 6-cm bins, about the range
    #: resolution of a 30-m FLS; the bag grows with them, 60 MB a lap at 256 beams)
    image_bins: int = 500
    #: image sonars: frames per second of the FLS (the vehicle config's keyframes take one a second)
    image_rate: float = 1.0
    #: stretches with no messages on a topic, as real logs have them: ``(role, from_s, to_s)``
    #: in seconds from the first sample (``to_s`` may be inf), e.g. a truth that comes up
    #: 0.05 s late ``("ground_truth", 0, 0.05)`` or a sonar that dies ``("sonar", 400, inf)``
    outages: tuple[tuple[str, float, float], ...] = ()
    #: image sonars: the scale the driver writes (``sonar_images.SCALES``: uint8, uint16,
    #: float32 linear, db as float32)
    image_scale: str = "uint8"
    #: image sonars: the value full scale is written as (None: the scale's own; a 12-bit head
    #: in uint16 writes 4095, a driver's gain another)
    image_full_scale: float | None = None
    #: image sonars: bins nearer than this (m) are not published (drivers that start the image
    #: at their blanking range); 0 publishes all
    image_range_min: float = 0.0
    #: image sonars: speckle looks (``ImageArtefacts.speckle_looks``: 1 fully developed, 0 none)
    speckle_looks: float = 1.0
    #: image sonars: the noise floor (``ImageArtefacts.background``; None: the renderer's)
    image_background: float | None = None
    #: image sonars: factor on the rates and levels of the artefacts -- fish, seabed band,
    #: ringing, the returns' dropout and ghost patches (0: a clean image, 2: twice as many)
    artefact_scale: float = 1.0
    #: MSIS: the head's sweep (deg); 360 turns continuously, less sweeps back and forth about
    #: the bow (a sector scan, the head reversing at each end)
    msis_sweep_deg: float = 360.0

    def __post_init__(self) -> None:
        if self.sonar not in SONARS:
            raise ConfigError(f"sonar must be one of {', '.join(SONARS)}, got {self.sonar!r}")
        if self.image_scale not in _DTYPES:
            raise ConfigError(f"image_scale must be one of {', '.join(_DTYPES)}, got {self.image_scale!r}")
        if not 0.0 <= self.image_range_min < self.range_max:
            raise ConfigError(f"image_range_min = {self.image_range_min} must be in [0, range_max = {self.range_max})")
        if not 0.0 < self.msis_sweep_deg <= 360.0 or self.artefact_scale < 0:
            raise ConfigError(f"msis_sweep_deg = {self.msis_sweep_deg} needs (0, 360], artefact_scale = "
                              f"{self.artefact_scale} >= 0")
        for role, lo, hi in self.outages:
            if role not in TOPICS or not 0 <= lo < hi:
                raise ConfigError(f"outages: ({role!r}, {lo}, {hi}) needs a role of {', '.join(TOPICS)} "
                                  "and 0 <= from_s < to_s")


TURN_RATE = 0.2  # rad/s, the in-place turn between laps (a hovering vehicle's gentle yaw)


def _realign(sc, lap: np.ndarray) -> np.ndarray:
    """Controls of an in-place turn from the heading ``lap`` ends at back to the start's.

    The scenario's lap returns to its start position, not its heading (it ends 162 deg off),
    so flying the same body-frame controls again would turn the whole next lap about the
    start and through the quay walls. The turn takes the shorter way, at ``TURN_RATE``, its
    last step adjusted so the heading matches to round-off."""
    p = np.array(sc.start, dtype=float)
    for u in lap:
        p = motion_model(p, u, sc.dt)[0]
    turn = float(wrap_angle(sc.start[2] - p[2]))
    n = max(int(np.ceil(abs(turn) / (TURN_RATE * sc.dt))), 1)
    return np.tile([0.0, 0.0, turn / (n * sc.dt)], (n, 1))


class _Track:
    """The true trajectory at the scenario's control steps, interpolated to any time (s from
    start): ``laps`` laps, each after the first preceded by the turn back to the start heading."""

    def __init__(self, sc, laps: int):
        lap = true_controls(sc)
        U = np.vstack([lap] + [np.vstack([_realign(sc, lap), lap])] * (laps - 1))
        P = [np.array(sc.start, dtype=float)]
        for u in U:
            P.append(motion_model(P[-1], u, sc.dt)[0])
        self.t = np.arange(len(P)) * sc.dt
        self.P = np.array(P)
        self.P[:, 2] = np.unwrap(self.P[:, 2])  # continuous heading, for interpolation
        self.U = np.vstack([U, U[-1:]])
        self.duration = float(self.t[-1])

    def pose(self, t: np.ndarray) -> np.ndarray:
        return interpolate_poses(t, self.t, self.P, ends="hold", angle="linear")

    def control(self, t: np.ndarray) -> np.ndarray:
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.U) - 1)
        return self.U[k]


def _times(rate: float, duration: float) -> np.ndarray:
    return np.arange(0.0, duration, 1.0 / rate)


def _pings(cfg: HarbourBagConfig, track: _Track) -> tuple[np.ndarray, np.ndarray]:
    """The MSIS ping times (s from the start) and head bearings (rad, stepping ``step_deg``;
    a sweep under 360 deg reverses at its ends, a triangle wave about the bow)."""
    t = _times(cfg.ping_rate, track.duration)
    swept = np.arange(len(t)) * np.deg2rad(cfg.step_deg)
    if cfg.msis_sweep_deg >= 360.0:
        return t, wrap_angle(swept)
    width = np.deg2rad(cfg.msis_sweep_deg)
    phase = np.mod(swept, 2 * width)
    return t, np.where(phase < width, phase, 2 * width - phase) - width / 2


def _multibeam(cfg: HarbourBagConfig, track: _Track, walls: np.ndarray, rng):
    t = _times(cfg.frame_rate, track.duration)
    half = np.deg2rad(cfg.fov_deg) / 2
    beams = np.linspace(-half, half, cfg.beams)
    ranges = np.empty((len(t), cfg.beams))
    for i, p in enumerate(track.pose(t)):
        s = compose(p, cfg.mount)
        r, _, _ = cast_rays(walls, s[:2], s[2] + beams, 0.0, cfg.range_max)
        r = r + rng.normal(0.0, cfg.range_noise, r.shape)
        r[(rng.random(r.shape) < cfg.dropout) | ~(r <= cfg.range_max)] = np.inf
        ranges[i] = r
    return laser_scans(cfg.t0 + t, ranges, angle_min=-half, angle_increment=beams[1] - beams[0],
                       range_min=0.5, range_max=cfg.range_max)


def _msis(cfg: HarbourBagConfig, track: _Track, walls: np.ndarray, rng):
    t, bearing = _pings(cfg, track)
    bins = np.arange(cfg.bin_size, cfg.range_max, cfg.bin_size)
    echo = rng.uniform(0.0, 0.2, (len(t), len(bins)))
    for i, p in enumerate(track.pose(t)):
        s = compose(p, cfg.mount)
        r, _, _ = cast_rays(walls, s[:2], np.array([s[2] + bearing[i]]), 0.0, cfg.range_max)
        if np.isfinite(r[0]):
            hit = r[0] + rng.normal(0.0, cfg.range_noise)
            echo[i] += np.exp(-0.5 * ((bins - hit) / 0.15) ** 2)
    return sonar_pings(cfg.t0 + t, bearing, bins, echo, range_min=cfg.bin_size, range_max=cfg.range_max)


def _fls_image(cfg: HarbourBagConfig, track: _Track, walls: np.ndarray, rng):
    """FLS frames as ``ProjectedSonarImage`` (uint8), drawn by :mod:`linegraph.sources.sim.sonar_images`."""
    t = _times(cfg.image_rate, track.duration)
    fcfg = FlsImageConfig(beams=cfg.beams, fov_deg=cfg.fov_deg, bins=cfg.image_bins, range_max=cfg.range_max)
    fcfg = _image_variant(fcfg, cfg)
    ranges, bearings = fls_geometry(fcfg)
    near = int(np.searchsorted(ranges, cfg.image_range_min))
    frames = [f[near:] for f in iter_fls_images(t, track.pose(t), cfg.mount, walls, fcfg, rng)]
    return projected_sonar_images(cfg.t0 + t, frames, ranges[near:], bearings, dtype=_DTYPES[cfg.image_scale])


def _msis_image(cfg: HarbourBagConfig, track: _Track, walls: np.ndarray, rng):
    """MSIS pings, one beam a ``ProjectedSonarImage``, the head stepping ``step_deg``."""
    t, bearing = _pings(cfg, track)
    mcfg = MsisImageConfig(bin_size=cfg.bin_size, range_max=cfg.range_max, head_step_deg=cfg.step_deg)
    pings, ranges = msis_beams(t, track.pose(t), bearing, cfg.mount, walls, _image_variant(mcfg, cfg), rng)
    near = int(np.searchsorted(ranges, cfg.image_range_min))
    return projected_sonar_images(cfg.t0 + t, [p[near:, None] for p in pings], ranges[near:], [[b] for b in bearing],
                                  dtype=_DTYPES[cfg.image_scale])


def _image_variant(icfg, cfg: HarbourBagConfig):
    """The renderer's config ``icfg`` with the bag's scale, speckle, floor and artefact level
    (the defaults leave it as it is: the same images)."""
    art = icfg.artefacts
    a = cfg.artefact_scale
    if a != 1.0:
        art = replace(art, fish_rate=art.fish_rate * a, seabed_level=art.seabed_level * a,
                      ringing_level=art.ringing_level * a)
        icfg = replace(icfg, returns=replace(icfg.returns, dropout_rate=icfg.returns.dropout_rate * a,
                                             ghost_rate=icfg.returns.ghost_rate * a))
    art = replace(art, speckle_looks=cfg.speckle_looks,
                  background=art.background if cfg.image_background is None else cfg.image_background)
    return replace(icfg, artefacts=art, scale=cfg.image_scale, full_scale=cfg.image_full_scale)


def _navigation(cfg: HarbourBagConfig, track: _Track, rng) -> dict:
    tv = _times(cfg.dvl_rate, track.duration)[1:]
    u = track.control(tv)
    v = np.column_stack([u[:, 0] * cfg.dvl_scale, u[:, 1] * cfg.dvl_scale, np.zeros(len(tv))])
    v[:, :2] += rng.normal(0.0, cfg.dvl_noise, (len(tv), 2))
    # angular rate: the DVL does not measure it; a large variance
    dvl_cov = np.diag([cfg.dvl_sigma ** 2, cfg.dvl_sigma ** 2, 1.0])
    ti = _times(cfg.imu_rate, track.duration)
    phase = rng.uniform(0, 2 * np.pi)
    bias = np.deg2rad(cfg.compass_drift_deg) * np.sin(2 * np.pi * ti / cfg.compass_period + phase)
    yaw = wrap_angle(track.pose(ti)[:, 2] + bias + rng.normal(0.0, np.deg2rad(cfg.compass_noise_deg), len(ti)))
    rate = track.control(ti)[:, 2] + cfg.gyro_bias + rng.normal(0.0, cfg.gyro_noise, len(ti))
    tt = _times(cfg.truth_rate, track.duration)
    gt = track.pose(tt)
    return {TOPICS["velocity"]: twists(cfg.t0 + tv, v, cov=dvl_cov),
            TOPICS["imu"]: imus(cfg.t0 + ti, yaw=yaw, yaw_var=np.deg2rad(cfg.compass_claimed_deg) ** 2,
                                yaw_rate=rate, yaw_rate_var=cfg.gyro_noise ** 2),
            TOPICS["ground_truth"]: poses(cfg.t0 + tt, gt[:, 0], gt[:, 1], wrap_angle(gt[:, 2]))}


def write_harbour_bag(path, fmt: str = "ros1", cfg: HarbourBagConfig = HarbourBagConfig()) -> Path:
    """Write the simulated survey ``cfg`` as a bag (``fmt``: ros1, sqlite3, mcap) at ``path``."""
    sc = load_scenario(cfg.scenario)
    track = _Track(sc, cfg.laps)
    walls = sc.map.segments
    rng_sonar = np.random.default_rng([cfg.seed, 1])
    rng_nav = np.random.default_rng([cfg.seed, 2])
    make = {"multibeam": _multibeam, "msis": _msis, "fls_image": _fls_image, "msis_image": _msis_image}[cfg.sonar]
    sonar = make(cfg, track, walls, rng_sonar)
    topics = {TOPICS["sonar"]: sonar, **_navigation(cfg, track, rng_nav)}
    for role, lo, hi in cfg.outages:
        topics[TOPICS[role]] = _silence(topics[TOPICS[role]], cfg.t0 + lo, cfg.t0 + hi)
    return write_bag(path, fmt, topics)


def _silence(topic: Topic, lo: float, hi: float) -> Topic:
    """``topic`` without its messages stamped in ``[lo, hi)``."""
    keep = ~((topic.stamps >= lo) & (topic.stamps < hi))
    if not keep.any():
        raise ConfigError(f"outages: {topic.msgtype} would have no message left")
    return replace(topic, stamps=topic.stamps[keep], records=tuple(r for r, k in zip(topic.records, keep) if k))


def minimal_config_toml(mount: tuple[float, float, float] = HarbourBagConfig.mount) -> str:
    """The vehicle config a user writes for such a bag: topics and the sonar's mounting, nothing else."""
    return (f'[topics]\nsonar = "{TOPICS["sonar"]}"\nvelocity = "{TOPICS["velocity"]}"\n'
            f'imu = "{TOPICS["imu"]}"\nground_truth = "{TOPICS["ground_truth"]}"\n'
            f"[sonar]\nx = {mount[0]}\ny = {mount[1]}\nyaw_deg = {np.rad2deg(mount[2])}\n")
