"""What real sonar images show beyond :class:`~linegraph.frontend.simulate.ImageNoise`, and the
sensors' intensity scales: for testing image chains on data nobody tuned them for.

:func:`sonar_frame` renders an MB2250-like frame in the layout of sonar-image messages
(``(bins, beams)``) with, besides the ray-cast walls and ``ImageNoise``'s artefacts:

* multiplicative speckle: the diffuse scatterers (background, seabed, fish, ringing) times
  ``Exp(1)`` (fully developed speckle: Rayleigh amplitude, exponential intensity), the wall
  returns times ``Gamma(wall_looks, 1 / wall_looks)`` (a wall is partly specular);
* a gain falling with range, ``g(r) = exp(-r / gain_length)`` on everything (time-varied gain
  off or imperfect), so the noise floor and the walls fall together;
* a seabed band: a return bright across every beam from ``seabed_range`` for ``seabed_width``
  metres (a rise over 5 cm, then a linear fall to zero), level ``seabed_level``;
* near-field ringing: ``ringing_level exp(-r / ringing_length)`` across every beam below
  ``ringing_range``;
* fish: ``Poisson(fish_rate)`` elliptic blobs a frame;
* side lobes of strong walls along their rows: the clean wall image convolved across bearing
  with ``sidelobe_level / (1 + (db / 1 deg)^2)`` for ``1 deg < |db| < 15 deg`` (per degree
  of the scene: a 1-deg main lobe integrates to 1).

:func:`to_scale` gives the same frame as a sensor would publish it (``x1`` float, ``x255``
uint8 counts, ``x65535`` uint16 counts, ``dB``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from linegraph.frontend.sensors import MB2250, SonarModel
from linegraph.frontend.simulate import ImageNoise, PolarImage, simulate_image

SCALES = ("x1", "x255", "x65535", "dB")


@dataclass(frozen=True)
class Artefacts:
    """Sizes of the extra artefacts (intensities in full-scale units before the gain)."""

    #: mean of the exponential background (ImageNoise's default)
    background: float = 0.002
    #: looks of the wall returns' speckle (Gamma shape; 1 = exponential)
    wall_looks: float = 4.0
    #: e-folding range of the falling gain (m): 10 m -> 0.08
    gain_length: float = 4.0
    #: seabed band: start range (m) drawn from this interval, width (m), level
    seabed_range: tuple[float, float] = (5.0, 8.0)
    seabed_width: float = 1.5
    seabed_level: float = 0.02
    #: ringing below this range (m), its level at 0 m and its e-folding length (m)
    ringing_range: float = 0.25
    ringing_level: float = 0.3
    ringing_length: float = 0.1
    #: fish blobs a frame (Poisson), their range and across-range sizes (m), level
    fish_rate: float = 3.0
    fish_depth: tuple[float, float] = (0.15, 0.5)
    fish_width: tuple[float, float] = (0.05, 0.4)
    fish_level: tuple[float, float] = (0.05, 0.3)
    #: side-lobe level relative to the wall at 1 deg off its beam
    sidelobe_level: float = 0.02


@dataclass
class Frame:
    """One frame: ``intensity (bins, beams)`` float64 full scale, the axes, and the truth."""

    intensity: np.ndarray
    ranges: np.ndarray
    bearings: np.ndarray
    image: PolarImage          #: the ray cast (hit_range, hit_segment, incidence per beam)
    ringing: np.ndarray        #: bool per row
    seabed: np.ndarray         #: bool per row
    fish: np.ndarray           #: bool (bins, beams)


def _sidelobes(clean: np.ndarray, bearings: np.ndarray, level: float) -> np.ndarray:
    """The clean image (beams x bins) convolved across bearing with the side-lobe pattern."""
    import cv2

    if level <= 0 or len(bearings) < 2:
        return np.zeros_like(clean)
    db = np.rad2deg(abs(bearings[1] - bearings[0]))
    half = int(15.0 / db)
    off = np.arange(-half, half + 1) * db
    # per beam: the pattern over the beams per degree (the main lobe's 1 deg), so a wall spread
    # over many beams gives lobes of ``level`` whatever the beam count
    kern = np.where(np.abs(off) > 1.0, level * db / (1.0 + off ** 2), 0.0).astype(np.float32)
    return cv2.filter2D(clean.astype(np.float32), -1, kern[:, None], borderType=cv2.BORDER_CONSTANT)


def _fish(rng, ranges, bearings, art: Artefacts) -> tuple[np.ndarray, np.ndarray]:
    """``(intensity, mask)`` (bins, beams) of the fish blobs."""
    img = np.zeros((len(ranges), len(bearings)), dtype=np.float32)
    R = ranges[:, None]
    for _ in range(rng.poisson(art.fish_rate)):
        r0 = rng.uniform(1.0, ranges[-1] - 1.0)
        b0 = rng.uniform(bearings.min(), bearings.max())
        a = rng.uniform(*art.fish_depth) / 2
        c = rng.uniform(*art.fish_width) / 2
        across = R * (bearings[None, :] - b0)
        inside = ((R - r0) / a) ** 2 + (across / c) ** 2 <= 1.0
        img[inside] = np.maximum(img[inside], rng.uniform(*art.fish_level))
    return img, img > 0


def sonar_frame(segments, pose, rng: np.random.Generator, n_beams: int = 512, sensor: SonarModel = MB2250,
                noise: ImageNoise = ImageNoise(), art: Artefacts = Artefacts()) -> Frame:
    """An MB2250-like frame with every artefact (module doc), ``n_beams`` over the sensor's fan."""
    half = np.deg2rad(sensor.fov_h_deg) / 2
    bearings = np.linspace(-half, half, n_beams)
    im = simulate_image(segments, pose, sensor, rng, replace(noise, background=0.0), bearings=bearings)
    clean = simulate_image(segments, pose, sensor, None, bearings=bearings).intensity
    ranges = im.ranges
    wall = (im.intensity + _sidelobes(clean, bearings, art.sidelobe_level)).T
    wall = wall * rng.gamma(art.wall_looks, 1.0 / art.wall_looks, wall.shape).astype(np.float32)
    s0 = rng.uniform(*art.seabed_range)
    rel = ranges - s0
    seabed_rows = (rel >= 0) & (rel <= art.seabed_width)
    seabed = art.seabed_level * np.clip(np.minimum(rel / 0.05, 1.0 - rel / art.seabed_width), 0.0, None)
    ringing_rows = ranges < art.ringing_range
    ringing = np.where(ringing_rows, art.ringing_level * np.exp(-ranges / art.ringing_length), 0.0)
    fish, fish_mask = _fish(rng, ranges, bearings, art)
    diffuse = art.background + (seabed + ringing)[:, None] + fish
    diffuse = diffuse * rng.standard_exponential(diffuse.shape)
    gain = np.exp(-ranges / art.gain_length)[:, None]
    return Frame((wall + diffuse) * gain, ranges, bearings, im, ringing_rows, seabed_rows, fish_mask)


def to_scale(intensity: np.ndarray, scale: str) -> np.ndarray:
    """The frame as a sensor would publish it, as float64: ``x1`` as is, ``x255`` / ``x65535``
    rounded and clipped counts (uint8 / uint16), ``dB`` = ``10 log10(max(I, 1e-7))``."""
    if scale == "x1":
        return intensity.astype(float)
    if scale == "x255":
        return np.clip(np.round(intensity * 255.0), 0, 255).astype(np.uint8).astype(float)
    if scale == "x65535":
        return np.clip(np.round(intensity * 65535.0), 0, 65535).astype(np.uint16).astype(float)
    if scale == "dB":
        return 10.0 * np.log10(np.maximum(intensity, 1e-7))
    raise ValueError(f"unknown scale {scale!r}; use one of {SCALES}")
