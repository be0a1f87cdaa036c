"""Simulated polar sonar images along a survey: a forward-looking multibeam (FLS) and the single
beam of a mechanically scanned sonar (MSIS), as the sensors give them (docs/METHOD.md §4.2).

Layout (the project's one convention for sonar images): an FLS frame is ``intensity`` of shape
``(bins, beams)`` -- one row per range bin -- with ``ranges`` ``(bins,)`` (m, bin centres) and
``bearings`` ``(beams,)`` (rad, REP-103 sonar frame: x forward, y to port, counter-clockwise
positive). An MSIS survey is ``(pings, bins)``, one row per ping at its head bearing.

The walls' returns are the MB2250 image model's (:func:`linegraph.frontend.simulate.simulate_image`
for the fan, :func:`~linegraph.frontend.simulate.render_returns` for the MSIS pings, with their
range/amplitude jitter, dropouts and ghosts). On them this module puts what real images show
besides (:class:`ImageArtefacts`), in the image's mean ``M(r, b)``, then the speckle::

    M = g(r) (R + S + B + F) + n0 + K(r),   I = M X,   X ~ Gamma(L, 1/L)  (L = 1: exponential)

``R`` the returns, ``S`` their side lobes (each return leaks into the neighbouring beams at its
range, -20 dB next to it falling to -30 dB), ``B`` the seabed band (the vertical beam pattern
at the depression ``asin(h / r)`` of a flat bottom ``h`` below a head tilted ``tilt`` down,
shadowed behind walls), ``F`` fish (Gaussian blobs in open water), ``g(r)`` an imperfect TVG
(a gain falling linearly in dB with range), ``n0`` the background and ``K(r)`` the near-field
ringing of the first bins. ``I`` (fraction of full scale) is then written in the sensor's scale
(:func:`to_scale`: uint8, uint16, float32 linear or float32 dB).

All randomness goes through the one ``numpy.random.Generator`` passed in: one seed, the same images.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Iterator

import numpy as np

from linegraph.errors import ConfigError, DataError
from linegraph.frontend.sensors import MB2250_PROFILE, MSIS_MINIKING, P900_PROFILE, BeamProfile, SonarModel
from linegraph.frontend.simulate import ImageNoise, cast_rays, render_returns, simulate_image
from linegraph.geometry import wrap_angle
from linegraph.limits import Range, check_choice, check_fields, non_negative, positive

#: the scales an image can be written in, and the full-scale value each maps 1.0 to by default
SCALES = {"uint8": 255.0, "uint16": 65535.0, "float32": 1.0, "db": 1.0}

#: the walls' returns: the MB2250 model's jitter, dropouts and ghosts, without its background
#: and salt-and-pepper (this module draws its own background and speckle over the whole
#: image), the patches as wide in angle as the MB2250's (4-24 and 10-80 of its 0.18-deg beams)
#: on a fan of 0.5-deg beams, or an MSIS's 1.8-deg pings (1-2 and 1-8 pings) -- the patch
#: rates are per frame, or per turn of the head
RETURNS = replace(ImageNoise(), background=0.0, speckle=0.0, dropout_beams=(2, 9), ghost_beams=(4, 28))
MSIS_RETURNS = replace(RETURNS, dropout_beams=(1, 2), ghost_beams=(1, 8))


@dataclass(frozen=True)
class ImageArtefacts:
    """What real sonar images show besides the walls' returns (module docstring); intensities in
    fractions of full scale, where a wall seen square on returns 0.65 (MB2250 profile)."""

    #: looks ``L`` of the multiplicative speckle ``Gamma(L, 1/L)`` over the whole image: 1 is fully
    #: developed speckle (Rayleigh amplitude, exponential intensity), what one bin of a coherent
    #: sonar shows; 0 turns it off
    speckle_looks: float = 1.0
    #: mean background (electronic noise, volume reverberation): the MB2250 model's 0.002, half a
    #: count of a uint8 image, as raw FLS images show open water
    background: float = 0.002
    #: side-lobe level (dB of the return's intensity) next to the beam and ``side_lobe_beams``
    #: away, linear in dB between: a windowed array's -20..-30 dB
    side_lobe_db: tuple[float, float] = (-20.0, -30.0)
    #: beams either side a return leaks into (0: none); 32 beams are 16 deg of a 256-beam fan,
    #: where the leak has fallen to the background
    side_lobe_beams: int = 32
    #: height of the sonar head above a flat seabed (m): a harbour survey's few metres
    altitude: float = 3.0
    #: depression of the boresight below horizontal (deg); FLS heads are tilted 5-15 deg down
    tilt_deg: float = 10.0
    #: seabed backscatter at the vertical beam's peak: 5x the background (7 dB above it, 18 dB
    #: below a wall seen square on) -- a mud bottom is a dull band next to a quay wall; at 0.02
    #: the band's speckle outshines a tenth of the walls' returns
    seabed_level: float = 0.01
    #: the band's level at the fan's edge relative to its centre (the horizontal beam pattern
    #: of the array falls off towards the edges)
    seabed_edge_gain: float = 0.5
    #: range of the near-field ringing (m): the transducer rings down over the first ~0.4 m
    ringing_range: float = 0.4
    #: ringing level at range 0 (full scale fraction): near-field bins are near saturation
    ringing_level: float = 0.6
    #: e-folding range of the ringing (m)
    ringing_decay: float = 0.1
    #: gain lost from the first to the last bin (dB): a TVG that compensates spreading but not
    #: all of the absorption (about 0.2 dB/m at 900 kHz over 30 m)
    tvg_falloff_db: float = 6.0
    #: mean number of fish (blobs in open water) per frame (FLS) or per ping (MSIS)
    fish_rate: float = 0.3
    #: peak level of a fish (uniform between): a fish is bright, near a wall's return
    fish_level: tuple[float, float] = (0.1, 0.4)
    #: radius (Gaussian sigma, m) of a fish or small school (uniform between)
    fish_radius: tuple[float, float] = (0.05, 0.25)

    def __post_init__(self) -> None:
        check_fields(self, "image_artefacts", {
            "speckle_looks": non_negative(1e3), "background": non_negative(1.0), "side_lobe_db": Range(-200.0, 0.0, "dB"),
            "side_lobe_beams": non_negative(4096), "altitude": non_negative(1e3, "m"),
            "tilt_deg": Range(-90.0, 90.0, "deg"), "seabed_level": non_negative(10.0), "seabed_edge_gain": Range(0.0, 1.0),
            "ringing_range": non_negative(1e3, "m"), "ringing_level": non_negative(10.0), "ringing_decay": positive(1e3, "m"),
            "tvg_falloff_db": Range(-100.0, 100.0, "dB"), "fish_rate": non_negative(1e3), "fish_level": non_negative(10.0),
            "fish_radius": positive(100.0, "m")})
        for name in ("fish_level", "fish_radius"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ConfigError(f"image_artefacts.{name} = {(lo, hi)} needs low <= high")


def _check_scale(section: str, scale: str, full_scale) -> None:
    check_choice(section, "scale", scale, tuple(SCALES))
    if full_scale is not None and not (math.isfinite(full_scale) and full_scale > 0):
        raise ConfigError(f"{section}.full_scale = {full_scale!r} must be a positive finite number (or None)")


@dataclass(frozen=True)
class FlsImageConfig:
    """A forward-looking multibeam's images: geometry, returns, artefacts and output scale."""

    #: beams over the fan: the harbour bag's multibeam (an Oculus M750d-class fan)
    beams: int = 256
    #: horizontal field of view (deg), symmetric about the boresight
    fov_deg: float = 130.0
    #: range bins from 0 to ``range_max`` (3 cm bins: the MB2250 profile's 2-cm echo spans a bin)
    bins: int = 1000
    #: maximum range (m): the harbour bag's multibeam
    range_max: float = 30.0
    #: nearest range a wall is seen at (m): the MB2250's
    range_min: float = 0.3
    #: vertical beam width (deg, full width at half maximum): 20 deg of a typical FLS
    vertical_beam_deg: float = 20.0
    #: the walls' echo profile: the project's MB2250 image model ...
    profile: BeamProfile = MB2250_PROFILE
    #: ... widened by the pulse (m, added to its sigma): the MB2250's 2-cm echo spans four of
    #: its 1-cm bins but falls within one 3-cm bin; a 30-m FLS's range resolution is about a bin
    pulse_sigma: float = 0.03
    #: the walls' per-beam artefacts (jitter, dropouts, ghosts), :data:`RETURNS`
    returns: ImageNoise = RETURNS
    #: the artefacts over the whole image
    artefacts: ImageArtefacts = field(default_factory=ImageArtefacts)
    #: output scale: "uint8" (a raw FLS image), "uint16", "float32" (linear) or "db" (float32)
    scale: str = "uint8"
    #: the value full scale (1.0) is written as; None = the scale's own (255, 65535, 1, 1)
    full_scale: float | None = None
    #: floor of a dB image (dB of full scale): speckle takes intensities to 0
    db_floor: float = -60.0

    def __post_init__(self) -> None:
        check_fields(self, "fls_image", {"beams": Range(2, 4096, reason="a fan of at least 2 beams"),
                                         "fov_deg": Range(0.0, 360.0, "deg", lo_open=True), "bins": Range(2, 100_000),
                                         "range_max": positive(1e3, "m"), "range_min": non_negative(1e3, "m"),
                                         "vertical_beam_deg": positive(180.0, "deg"), "pulse_sigma": non_negative(10.0, "m"),
                                         "db_floor": Range(-300.0, 0.0, "dB")})
        _check_scale("fls_image", self.scale, self.full_scale)
        if self.range_min >= self.range_max:
            raise ConfigError(f"fls_image.range_min = {self.range_min} must be below range_max = {self.range_max}")

    def sonar(self) -> SonarModel:
        """The fan as a :class:`SonarModel` for the MB2250 image model."""
        spacing = self.fov_deg / (self.beams - 1)
        return SonarModel("simulated FLS", self.fov_deg, self.vertical_beam_deg, self.range_max, spacing,
                          self.vertical_beam_deg, self.beams, spacing, self.range_max / self.bins, 15.0,
                          _widened(self.profile, self.pulse_sigma), min_range=self.range_min)


@dataclass(frozen=True)
class MsisImageConfig:
    """A mechanically scanned sonar's pings: one beam a ping, the head stepping between pings."""

    #: range bin size (m): the harbour bag's MSIS (and the Miniking's)
    bin_size: float = 0.1
    #: maximum range (m); bins are centred at ``bin_size, 2 bin_size, ..., range_max``
    range_max: float = 30.0
    #: nearest range a wall is seen at (m): the Miniking's
    range_min: float = 0.5
    #: head step between pings (deg): the harbour bag's, 200 pings a turn; sizes the fish
    head_step_deg: float = 1.8
    #: vertical beam width (deg): the Miniking's 40 deg
    vertical_beam_deg: float = 40.0
    #: the echo profile: the P900 one the project's MSIS model borrows ...
    profile: BeamProfile = P900_PROFILE
    #: ... widened by the pulse (m, added to its sigma): a 2-cm echo on 10-cm bins would fall
    #: between bin centres; the Miniking's pulse smears a wall over about a bin
    pulse_sigma: float = 0.1
    #: per-ping artefacts of the returns (dropout and ghost patches span consecutive pings,
    #: their rates per turn of the head), :data:`MSIS_RETURNS`
    returns: ImageNoise = MSIS_RETURNS
    #: the artefacts over the pings; no side lobes (one beam a ping: a wall's leak into the
    #: neighbouring bearings is the next ping's own echo)
    artefacts: ImageArtefacts = field(default_factory=lambda: ImageArtefacts(side_lobe_beams=0, fish_rate=0.01,
                                                                             ringing_range=0.5))
    #: output scale, as :attr:`FlsImageConfig.scale`
    scale: str = "uint8"
    #: as :attr:`FlsImageConfig.full_scale`
    full_scale: float | None = None
    #: as :attr:`FlsImageConfig.db_floor`
    db_floor: float = -60.0

    def __post_init__(self) -> None:
        check_fields(self, "msis_image", {"bin_size": positive(1e3, "m"), "range_max": positive(1e3, "m"),
                                          "range_min": non_negative(1e3, "m"), "head_step_deg": positive(360.0, "deg"),
                                          "vertical_beam_deg": positive(180.0, "deg"), "pulse_sigma": non_negative(10.0, "m"),
                                          "db_floor": Range(-300.0, 0.0, "dB")})
        _check_scale("msis_image", self.scale, self.full_scale)
        if not 2 <= self.range_max / self.bin_size <= 100_000:
            raise ConfigError(f"msis_image: range_max / bin_size = {self.range_max / self.bin_size:g} bins is outside [2, 100000]")
        if self.range_min >= self.range_max:
            raise ConfigError(f"msis_image.range_min = {self.range_min} must be below range_max = {self.range_max}")

    def ranges(self) -> np.ndarray:
        n = int(round(self.range_max / self.bin_size))
        return self.bin_size * np.arange(1, n + 1)

    def sonar(self) -> SonarModel:
        return replace(MSIS_MINIKING, max_range=self.range_max, range_resolution=self.bin_size, min_range=self.range_min,
                       beam_width_v_deg=self.vertical_beam_deg, profile=_widened(self.profile, self.pulse_sigma))


def _widened(profile: BeamProfile, pulse_sigma: float) -> BeamProfile:
    """``profile`` with ``pulse_sigma`` (m) added to its sigma (published in centimetres)."""
    return replace(profile, b_s=profile.b_s + 100.0 * pulse_sigma)


# --------------------------------------------------------------------------- inputs

def _track(times, poses, mount, walls) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sonar head's poses in the world ``pose (+) mount`` (N, 3), the times and the walls,
    checked: equal lengths, finite, ``walls`` (W, 2, 2)."""
    t = np.asarray(times, dtype=float)
    p = np.asarray(poses, dtype=float)
    m = np.asarray(mount, dtype=float)
    w = np.asarray(walls, dtype=float)
    if t.ndim != 1 or p.shape != (len(t), 3):
        raise DataError(f"sonar images: poses of shape {p.shape} need (N, 3) for N = {t.shape} times")
    if m.shape != (3,):
        raise DataError(f"sonar images: mount of shape {m.shape} needs (x, y, yaw)")
    if w.ndim != 3 or w.shape[1:] != (2, 2):
        raise DataError(f"sonar images: walls of shape {w.shape} need (W, 2, 2) endpoints")
    for name, a in (("times", t), ("poses", p), ("mount", m), ("walls", w)):
        if not np.all(np.isfinite(a)):
            raise DataError(f"sonar images: {name} have a non-finite value")
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    head = np.column_stack([p[:, 0] + c * m[0] - s * m[1], p[:, 1] + s * m[0] + c * m[1], wrap_angle(p[:, 2] + m[2])])
    return t, head, w


def _check_rng(rng) -> None:
    if not isinstance(rng, np.random.Generator):
        raise ConfigError(f"sonar images need rng, a numpy.random.Generator, not {type(rng).__name__}")


# --------------------------------------------------------------------------- artefacts

def seabed_profile(ranges: np.ndarray, art: ImageArtefacts, vertical_beam_deg: float) -> np.ndarray:
    """The seabed band's level at each range, on the beam's axis.

    A flat bottom ``h`` below the head is at slant range ``r`` at the depression
    ``phi = asin(h / r)`` (nothing for ``r < h``); the vertical beam, Gaussian with full width
    ``w`` at half maximum about the tilt, weighs it::

        B(r) = level exp(-4 ln 2 ((phi - tilt) / w)^2)

    so the band rises through half its level at ``h / sin(tilt + w/2)``, peaks at
    ``h / sin(tilt)`` and falls to half at ``h / sin(tilt - w/2)`` (never if ``tilt <= w/2``).
    """
    ranges = np.asarray(ranges, dtype=float)
    out = np.zeros(len(ranges))
    if art.seabed_level <= 0 or art.altitude <= 0:
        return out
    below = ranges > art.altitude
    phi = np.arcsin(art.altitude / ranges[below])
    x = (phi - np.deg2rad(art.tilt_deg)) / np.deg2rad(vertical_beam_deg)
    out[below] = art.seabed_level * np.exp(-4.0 * np.log(2.0) * x * x)
    return out


def fan_taper(bearings: np.ndarray, edge_gain: float) -> np.ndarray:
    """Gain across the fan: 1 on the boresight, ``edge_gain`` at the edges (``cos^2`` between)."""
    b = np.asarray(bearings, dtype=float)
    half = max(float(np.max(np.abs(b))), 1e-12)
    return edge_gain + (1.0 - edge_gain) * np.cos(0.5 * np.pi * b / half) ** 2


def ringing_profile(ranges: np.ndarray, art: ImageArtefacts) -> np.ndarray:
    """Near-field ringing ``K(r) = level exp(-r / decay)`` for ``r < ringing_range``, else 0."""
    r = np.asarray(ranges, dtype=float)
    return np.where(r < art.ringing_range, art.ringing_level * np.exp(-r / art.ringing_decay), 0.0)


def tvg_gain(ranges: np.ndarray, art: ImageArtefacts) -> np.ndarray:
    """Imperfect TVG: ``g(r) = 10^(-falloff/10 (r - r_0) / (r_max - r_0))`` (1 at the first bin)."""
    r = np.asarray(ranges, dtype=float)
    span = max(float(r[-1] - r[0]), 1e-12)
    return 10.0 ** (-art.tvg_falloff_db / 10.0 * (r - r[0]) / span)


def side_lobes(returns: np.ndarray, art: ImageArtefacts) -> None:
    """Add to ``returns`` ``(bins, beams)``, in place, the leak of each return into the beams
    beside it at its range: the strongest of ``returns[k, j -+ d] 10^(L(d)/10)`` over ``d = 1 ..
    side_lobe_beams``, ``L`` linear in dB from ``side_lobe_db[0]`` next to the beam to
    ``side_lobe_db[1]`` at the last one.

    Only the rows whose leak can reach a hundredth of the background are worked on (the tails
    of the echo profiles fill many rows with returns far below it).
    """
    n = min(int(art.side_lobe_beams), returns.shape[1] - 1)
    if n <= 0:
        return
    near, far = art.side_lobe_db
    cutoff = 0.01 * art.background / 10.0 ** (max(near, far) / 10.0)
    rows = np.flatnonzero(returns.max(axis=1) > cutoff)
    if not len(rows):
        return
    src = returns[rows]
    a = 10.0 ** (near / 10.0)
    q = 10.0 ** ((far - near) / 10.0 / max(n - 1, 1))
    left = _decaying_max(src, n, a, q)
    right = _decaying_max(src[:, ::-1], n, a, q)[:, ::-1]
    returns[rows] = src + np.maximum(left, right)


def _decaying_max(x: np.ndarray, n: int, a: float, q: float) -> np.ndarray:
    """``M[:, j] = max_{d = 1..n} a q^(d-1) x[:, j - d]`` (0 where no ``j - d >= 0``), by doubling:
    a block ``B_s`` holding the maximum over ``d = 1..s`` gives ``B_2s[j] = max(B_s[j], q^s
    B_s[j - s])``, and the blocks of ``n``'s binary digits combine the same way -- ``O(log n)``
    passes over the image instead of ``n``."""
    block = np.zeros_like(x)
    block[:, 1:] = np.float32(a) * x[:, :-1]
    out, covered, size = None, 0, 1
    while size <= n:
        if n & size:
            if out is None:
                out, covered = block.copy(), size
            else:
                if covered < x.shape[1]:
                    np.maximum(out[:, covered:], np.float32(q ** covered) * block[:, :-covered], out=out[:, covered:])
                covered += size
        if 2 * size > n:
            break
        wider = block.copy()
        if size < x.shape[1]:
            np.maximum(wider[:, size:], np.float32(q ** size) * block[:, :-size], out=wider[:, size:])
        block, size = wider, 2 * size
    return out


def add_fish(acoustic: np.ndarray, ranges: np.ndarray, spacing: float, clear: np.ndarray, count: int,
             art: ImageArtefacts, rng: np.random.Generator) -> None:
    """``count`` fish, in place: Gaussian blobs of radius ``a`` (m) and peak ``level`` at a random
    column and a range in open water (beyond the ringing, before the column's first wall
    ``clear``). ``acoustic`` is ``(bins, columns)``, its columns ``spacing`` rad apart."""
    bins, cols = acoustic.shape
    res = float(ranges[1] - ranges[0])
    for _ in range(count):
        c = int(rng.integers(0, cols))
        a = rng.uniform(*art.fish_radius)
        level = rng.uniform(*art.fish_level)
        lo, hi = max(art.ringing_range, float(ranges[0])) + a, min(float(clear[c]), float(ranges[-1])) - 2 * a
        if hi <= lo:
            continue
        r0 = rng.uniform(lo, hi)
        k0 = int(round((r0 - ranges[0]) / res))
        dk = int(np.ceil(3 * a / res))
        dc = int(np.ceil(3 * a / max(r0 * spacing, 1e-9)))
        k = np.arange(max(k0 - dk, 0), min(k0 + dk + 1, bins))
        j = np.arange(max(c - dc, 0), min(c + dc + 1, cols))
        along = (ranges[k] - r0) / a
        across = (j - c) * r0 * spacing / a
        blob = level * np.exp(-0.5 * (along[:, None] ** 2 + across[None, :] ** 2))
        blob *= ranges[k][:, None] < clear[j][None, :]  # a neighbouring beam's wall hides the fish's edge
        acoustic[k[0]:k[-1] + 1, j[0]:j[-1] + 1] += blob.astype(acoustic.dtype)


def speckle(mean: np.ndarray, looks: float, rng: np.random.Generator) -> np.ndarray:
    """``mean X`` with ``X ~ Gamma(L, 1/L)`` (unit mean; ``L = 1``: exponential); ``L = 0``: ``mean``."""
    if looks <= 0:
        return mean
    if looks == 1:
        x = rng.standard_exponential(mean.shape, dtype=np.float32)
    else:
        x = rng.standard_gamma(np.float32(looks), mean.shape, dtype=np.float32) / np.float32(looks)
    return np.multiply(mean, x, out=mean)


def to_scale(intensity: np.ndarray, scale: str, full_scale: float | None = None, db_floor: float = -60.0) -> np.ndarray:
    """Intensity in fractions of full scale written in a sensor's scale: ``uint8``, ``uint16``
    (saturating at full scale), ``float32`` (linear) or ``db`` (float32, ``10 log10(I
    full_scale)`` floored at ``db_floor``). ``full_scale`` is the value 1.0 maps to (None: 255,
    65535, 1, 1; a 12-bit sonar in uint16 is 4095)."""
    check_choice("sonar_image", "scale", scale, tuple(SCALES))
    fs = np.float32(SCALES[scale] if full_scale is None else full_scale)
    x = np.asarray(intensity, dtype=np.float32) * fs
    if scale in ("uint8", "uint16"):
        top = min(fs, SCALES[scale])
        return np.rint(np.clip(x, 0, top, out=x), out=x).astype(np.uint8 if scale == "uint8" else np.uint16)
    if scale == "db":
        floor = np.float32(10.0 ** (db_floor / 10.0))
        return (np.float32(10.0) * np.log10(np.maximum(x, floor, out=x), out=x)).astype(np.float32, copy=False)
    return x


def _compose(returns: np.ndarray, ranges: np.ndarray, static: np.ndarray, clear: np.ndarray, spacing: float,
             fish: int, art: ImageArtefacts, rng: np.random.Generator) -> np.ndarray:
    """The image ``(g (R + S + B + F) + n0 + K) X`` (module docstring) from the returns
    ``R + S`` ``(bins, columns)``, the seabed ``B`` before shadowing ``static`` ``(bins,
    columns)`` and each column's first wall ``clear`` (inf: none); float32, full-scale units."""
    acoustic = returns
    acoustic += np.where(ranges[:, None] < clear[None, :], static, np.float32(0.0))
    if fish:
        add_fish(acoustic, ranges, spacing, clear, fish, art, rng)
    acoustic *= tvg_gain(ranges, art).astype(np.float32)[:, None]
    acoustic += (ringing_profile(ranges, art) + art.background).astype(np.float32)[:, None]
    return speckle(acoustic, art.speckle_looks, rng)


# --------------------------------------------------------------------------- FLS

def fls_geometry(cfg: FlsImageConfig = FlsImageConfig()) -> tuple[np.ndarray, np.ndarray]:
    """``(ranges (bins,), bearings (beams,))`` of the fan: bin centres ``(k + 1/2) range_max /
    bins`` (m) and bearings ascending (rad, counter-clockwise, positive to port)."""
    sonar = cfg.sonar()
    return sonar.ranges(), sonar.bearings()


def fls_frame(head, walls, cfg: FlsImageConfig, rng: np.random.Generator) -> np.ndarray:
    """One FLS frame ``(bins, beams)`` in ``cfg.scale`` seen from the sonar head pose ``head``
    (x, y, yaw in the world) among ``walls`` (W, 2, 2)."""
    return _fls_frame(np.asarray(head, dtype=float), np.asarray(walls, dtype=float), cfg, cfg.sonar(),
                      _fls_static(cfg), rng)


@lru_cache(maxsize=8)
def _fls_static(cfg: FlsImageConfig) -> np.ndarray:
    """The seabed band over the fan before shadowing ``(bins, beams)``, float32, read-only
    (one per config: frame after frame of a survey share it)."""
    sonar = cfg.sonar()
    band = seabed_profile(sonar.ranges(), cfg.artefacts, cfg.vertical_beam_deg)
    out = np.outer(band, fan_taper(sonar.bearings(), cfg.artefacts.seabed_edge_gain)).astype(np.float32)
    out.setflags(write=False)
    return out


def _fls_frame(head, walls, cfg: FlsImageConfig, sonar: SonarModel, static: np.ndarray, rng) -> np.ndarray:
    image = simulate_image(walls, head, sonar, rng=rng, noise=cfg.returns)
    returns = np.ascontiguousarray(image.intensity.T)  # the model's (beams, bins) -> (bins, beams)
    art = cfg.artefacts
    side_lobes(returns, art)
    clear = np.where(np.isfinite(image.hit_range), image.hit_range, np.inf)
    fish = int(rng.poisson(art.fish_rate)) if art.fish_rate > 0 else 0
    spacing = np.deg2rad(cfg.fov_deg) / (cfg.beams - 1)
    frac = _compose(returns, image.ranges, static, clear, spacing, fish, art, rng)
    return to_scale(frac, cfg.scale, cfg.full_scale, cfg.db_floor)


def iter_fls_images(times, poses, mount, walls, cfg: FlsImageConfig = FlsImageConfig(),
                    rng: np.random.Generator | None = None) -> Iterator[np.ndarray]:
    """The FLS frames of a survey one at a time (a 10-minute survey at 5 Hz is 770 MB of
    uint8 frames): ``(bins, beams)`` in ``cfg.scale`` for each of the ``times`` (N,), the
    vehicle at ``poses`` (N, 3; x, y, yaw in the world), the sonar at ``mount`` (x, y, yaw in
    the vehicle frame) among ``walls`` (W, 2, 2). ``rng`` draws every random effect.

    Raises:
        DataError: shapes that disagree, a non-finite value.
        ConfigError: no ``rng``.
    """
    _check_rng(rng)
    _, heads, w = _track(times, poses, mount, walls)
    sonar = cfg.sonar()
    static = _fls_static(cfg)
    for head in heads:
        yield _fls_frame(head, w, cfg, sonar, static, rng)


def fls_images(times, poses, mount, walls, cfg: FlsImageConfig = FlsImageConfig(),
               rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All FLS frames of a survey (:func:`iter_fls_images`) as ``(intensity (N, bins, beams)
    in cfg.scale, ranges (bins,), bearings (beams,))``."""
    ranges, bearings = fls_geometry(cfg)
    frames = list(iter_fls_images(times, poses, mount, walls, cfg, rng))
    shape = (0, len(ranges), len(bearings))
    return (np.stack(frames) if frames else np.zeros(shape, dtype=to_scale(np.zeros(1), cfg.scale).dtype)), ranges, bearings


# --------------------------------------------------------------------------- MSIS

def msis_beams(times, poses, head_bearings, mount, walls, cfg: MsisImageConfig = MsisImageConfig(),
               rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The MSIS pings of a survey: ``(intensity (N, bins) in cfg.scale, ranges (bins,))``, ping
    ``i`` at the head bearing ``head_bearings[i]`` (rad, sonar frame, counter-clockwise
    positive) from the vehicle pose ``poses[i]`` with the sonar at ``mount``, among ``walls``.

    All pings are rendered at once (a ping is a column of one ``(bins, N)`` image: dropout and
    ghost patches span consecutive pings, fish a few pings); ``bins`` is ``range_max /
    bin_size``, centres ``bin_size .. range_max``.

    Raises:
        DataError: shapes that disagree, a non-finite value.
        ConfigError: no ``rng``.
    """
    _check_rng(rng)
    _, heads, w = _track(times, poses, mount, walls)
    hb = np.asarray(head_bearings, dtype=float)
    if hb.shape != (len(heads),) or not np.all(np.isfinite(hb)):
        raise DataError(f"msis_beams: head_bearings of shape {hb.shape} need {len(heads)} finite values")
    sonar = cfg.sonar()
    ranges = cfg.ranges()
    r_hit, beta = _msis_hits(heads, hb, w, sonar)
    pings = np.zeros((len(heads), len(ranges)), dtype=np.float32)
    turn = max(int(round(360.0 / cfg.head_step_deg)), 1)
    for lo in range(0, len(heads), turn):  # the returns' patch rates are per turn of the head
        sel = slice(lo, lo + turn)
        rows = np.flatnonzero(np.isfinite(r_hit[sel]))
        render_returns(pings[sel], ranges, rows, r_hit[sel], beta[sel], sonar, rng, cfg.returns)
    art = cfg.artefacts
    static = np.repeat(seabed_profile(ranges, art, cfg.vertical_beam_deg).astype(np.float32)[:, None], len(heads), 1)
    clear = np.where(np.isfinite(r_hit), r_hit, np.inf)
    fish = int(rng.poisson(art.fish_rate * len(heads))) if art.fish_rate > 0 and len(heads) else 0
    frac = _compose(np.ascontiguousarray(pings.T), ranges, static, clear, np.deg2rad(cfg.head_step_deg), fish, art, rng)
    return np.ascontiguousarray(to_scale(frac, cfg.scale, cfg.full_scale, cfg.db_floor).T), ranges


def _msis_hits(heads: np.ndarray, head_bearings: np.ndarray, walls: np.ndarray, sonar: SonarModel):
    """First wall range and incidence of each ping's beam (NaN: none)."""
    r = np.full(len(heads), np.nan)
    beta = np.full(len(heads), np.nan)
    for i, (h, b) in enumerate(zip(heads, head_bearings)):
        ri, _, bi = cast_rays(walls, h[:2], np.array([h[2] + b]), sonar.min_range, sonar.max_range)
        r[i], beta[i] = ri[0], bi[0]
    return r, beta
