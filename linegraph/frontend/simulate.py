"""2D multibeam sonar simulation: ray casting, beam profile, image artefacts (docs/METHOD.md §4.2).

Frames: map segments are ``(N, 2, 2)`` endpoints in the map frame W (metres). The sonar
pose ``(x, y, psi)`` places the sonar head in W (``psi`` = boresight heading, rad, CCW).
Bearings are in the head frame (CCW from the boresight). A :class:`PolarImage` is
``(n_beams, n_bins)``: row ``i`` is the beam at ``bearings[i]``, column ``k`` the range bin
centred at ``ranges[k]``; intensities are fractions of full scale.

Ray casting (vectorised over beams x segments): ray ``o + r u``, segment ``p0 + s v``,
``w = p0 - o``, ``c = u x v``:  ``r = (w x v) / c``, ``s = (w x u) / c``; a hit needs
``s in [0, 1]`` and ``r in [min_range, max_range]``; the first (smallest) ``r`` wins. The
incidence ``beta`` (between the ray and the surface normal) is ``cos beta = |u x v| / |v|``.

All randomness goes through the ``numpy.random.Generator`` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from linegraph.frontend.sensors import MB2250, SonarModel
from linegraph.geometry import Segment
from linegraph.line_model import to_vehicle


@dataclass
class PolarImage:
    """A polar sonar image plus the ray-cast ground truth it was made from.

    ``intensity`` (n_beams, n_bins) float32 in [0, ~1]; ``bearings`` (rad, head frame);
    ``ranges`` (m, bin centres). Ground truth per beam: ``hit_range`` (m, NaN = no hit),
    ``hit_segment`` (map segment index, -1 = none), ``incidence`` (rad, NaN = none).
    """

    intensity: np.ndarray
    bearings: np.ndarray
    ranges: np.ndarray
    hit_range: np.ndarray
    hit_segment: np.ndarray
    incidence: np.ndarray

    @property
    def range_resolution(self) -> float:
        return float(self.ranges[1] - self.ranges[0]) if len(self.ranges) > 1 else 1.0


@dataclass(frozen=True)
class ImageNoise:
    """What real images show besides the clean profile (all intensities in full-scale units).

    * ``background``: mean of exponentially distributed background noise (Rayleigh amplitude
      gives exponential intensity);
    * ``speckle``: fraction of pixels set to salt (U[0.3, 1]) or pepper (0), half each;
    * ``range_jitter`` (m, std) and ``amplitude_jitter`` (relative std): surface roughness per
      beam;
    * dropouts: ``dropout_rate`` patches per frame (Poisson) of ``dropout_beams`` contiguous
      hit beams whose return is scaled by U[0, ``dropout_gain``] (dark rough patches);
    * ghosts (multipath): ``ghost_rate`` patches per frame of ``ghost_beams`` beams with an
      extra peak ``ghost_delay`` metres behind the first return at ``ghost_gain`` of its
      amplitude.
    """

    background: float = 0.002
    speckle: float = 2e-4
    range_jitter: float = 0.003
    amplitude_jitter: float = 0.15
    dropout_rate: float = 1.0
    dropout_beams: tuple[int, int] = (4, 24)
    dropout_gain: float = 0.015
    ghost_rate: float = 0.7
    ghost_beams: tuple[int, int] = (10, 80)
    ghost_delay: tuple[float, float] = (0.2, 1.5)
    ghost_gain: tuple[float, float] = (0.2, 0.6)


NO_NOISE = ImageNoise(0.0, 0.0, 0.0, 0.0, 0.0, (1, 1), 1.0, 0.0, (1, 1), (0.0, 0.0), (0.0, 0.0))


def _as_segments(segments) -> np.ndarray:
    """Accept an ``(N, 2, 2)`` array, an ``(N, 4)`` array or anything with ``.segments``."""
    seg = np.asarray(getattr(segments, "segments", segments), dtype=float)
    if seg.size == 0:
        return np.zeros((0, 2, 2))
    seg = seg.reshape(-1, 2, 2)
    if not np.all(np.isfinite(seg)):
        raise ValueError("map segments must be finite")
    return seg


def cast_rays(segments, origin, angles, min_range: float = 0.0, max_range: float = np.inf):
    """First hit of each ray ``origin + r (cos a, sin a)`` against map segments.

    ``segments``: ``(N, 2, 2)`` endpoints; ``origin``: ``(2,)``; ``angles``: ``(B,)`` ray
    directions in the same frame (rad). Returns ``(r, index, beta)``: hit range (m, NaN if
    none), segment index (-1 if none) and incidence angle (rad, in [0, pi/2], NaN if none).
    """
    seg = _as_segments(segments)
    angles = np.asarray(angles, dtype=float)
    B = angles.shape[0]
    r_out = np.full(B, np.nan)
    idx_out = np.full(B, -1, dtype=int)
    beta_out = np.full(B, np.nan)
    if len(seg) == 0 or B == 0:
        return r_out, idx_out, beta_out
    o = np.asarray(origin, dtype=float)[:2]
    ux, uy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    v = seg[:, 1] - seg[:, 0]
    w = seg[:, 0] - o
    c = ux * v[:, 1] - uy * v[:, 0]                      # u x v, (B, N)
    wxv = w[:, 0] * v[:, 1] - w[:, 1] * v[:, 0]          # (N,)
    wxu = w[:, 0] * uy - w[:, 1] * ux                    # (B, N)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = wxv / c
        s = wxu / c
    ok = (np.abs(c) > 1e-12) & (s >= 0.0) & (s <= 1.0) & (r >= min_range) & (r <= max_range)
    r = np.where(ok, r, np.inf)
    j = np.argmin(r, axis=1)
    rb = r[np.arange(B), j]
    hit = np.isfinite(rb)
    r_out[hit] = rb[hit]
    idx_out[hit] = j[hit]
    vlen = np.linalg.norm(v, axis=1)
    cosb = np.abs(c[np.arange(B), j]) / vlen[j]
    beta_out[hit] = np.arccos(np.clip(cosb[hit], 0.0, 1.0))
    return r_out, idx_out, beta_out


def _render_profiles(img, ranges, rows, r_hit, amp, sigma) -> None:
    """Add ``amp exp(-(r - r_hit)^2 / sigma^2)`` to ``img[rows]`` in a window around ``r_hit``.

    Only ``+-4 sigma`` around each peak is evaluated (beyond that the profile is < 1e-7), so the
    cost is beams x window instead of beams x bins.
    """
    if len(rows) == 0:
        return
    res = ranges[1] - ranges[0]
    half = int(np.ceil(4.0 * float(np.max(sigma)) / res)) + 1
    centre = np.floor((r_hit - ranges[0]) / res + 0.5).astype(int)
    cols = centre[:, None] + np.arange(-half, half + 1)[None, :]
    valid = (cols >= 0) & (cols < len(ranges))
    colc = np.clip(cols, 0, len(ranges) - 1)
    vals = amp[:, None] * np.exp(-((ranges[colc] - r_hit[:, None]) ** 2) / sigma[:, None] ** 2)
    rr = np.broadcast_to(rows[:, None], cols.shape)
    # (row, col) pairs are unique within one call, so fancy-index += is exact here.
    img[rr[valid], colc[valid]] += vals[valid].astype(img.dtype)


def _patches(rng, n_hit: int, rate: float, width: tuple[int, int]):
    """Random contiguous index ranges ``[start, stop)`` into the hit-beam list."""
    if rate <= 0 or n_hit == 0:
        return []
    k = rng.poisson(rate)
    out = []
    for _ in range(k):
        w = int(rng.integers(width[0], width[1] + 1))
        start = int(rng.integers(0, max(n_hit - 1, 1)))
        out.append((start, min(start + w, n_hit)))
    return out


def resolve_noise(rng: np.random.Generator | None, noise: ImageNoise | None) -> ImageNoise:
    """The noise model to use: the default artefacts with an ``rng``, none without; a noisy
    model without an ``rng`` is an error (its draws would not be reproducible)."""
    if noise is None:
        noise = ImageNoise() if rng is not None else NO_NOISE
    if rng is None and noise != NO_NOISE:
        raise ValueError("a noisy image needs rng (a numpy.random.Generator)")
    return noise


def simulate_image(segments, pose, sensor: SonarModel = MB2250, rng: np.random.Generator | None = None,
                   noise: ImageNoise | None = None, bearings: np.ndarray | None = None,
                   beam_rays: int = 1) -> PolarImage:
    """Ray-cast a polar image of the map ``segments`` from the sonar ``pose`` (x, y, psi in W).

    ``rng`` drives every random effect; ``rng=None`` gives the clean (noise-free) image and
    is an error together with a noisy ``noise`` model. ``bearings`` overrides the sensor's
    beam bearings (head frame, rad).

    ``beam_rays`` > 1 gives each beam its horizontal width: ``n`` rays at offsets
    ``w (i + 1/2)/n - w/2`` (``w = beam_width_h``, a uniform aperture), each with ``1/n`` of
    the beam's amplitude. A wall at incidence ``beta`` then fills the range interval
    ``~ r w tan(beta)`` of its footprint (9 cm at 3 m and 60 deg for a 1-deg beam): grazing
    walls give thick returns, as real ones do (lines fitted to the intensity-weighted regions,
    category c, stay accurate to millimetres either way). With 1 ray (default) each beam is a
    line, the thesis's simulator. ``hit_segment``/``hit_range``/``incidence`` stay those of the beam's
    central direction.
    """
    noise = resolve_noise(rng, noise)
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (3,) or not np.all(np.isfinite(pose)):
        raise ValueError(f"pose must be finite (x, y, psi), got {pose}")
    if int(beam_rays) != beam_rays or beam_rays < 1:
        raise ValueError(f"beam_rays must be an integer >= 1, got {beam_rays}")
    b = sensor.bearings() if bearings is None else np.asarray(bearings, dtype=float)
    ranges = sensor.ranges()
    r_hit, seg_idx, beta = cast_rays(segments, pose[:2], pose[2] + b, sensor.min_range, sensor.max_range)
    img = np.zeros((len(b), len(ranges)), dtype=np.float32)

    if beam_rays == 1:
        render_returns(img, ranges, np.flatnonzero(np.isfinite(r_hit)), r_hit, beta, sensor, rng, noise)
    else:
        n = int(beam_rays)
        w = np.deg2rad(sensor.beam_width_h_deg)
        # jitter per sub-ray (speckle within the footprint); dropouts and ghosts per whole beam
        per_ray = replace(noise, dropout_rate=0.0, ghost_rate=0.0)
        for off in w * (np.arange(n) + 0.5) / n - w / 2:
            # each sub-ray is rendered on its own (its beam rows are unique within one call)
            r_i, _, beta_i = cast_rays(segments, pose[:2], pose[2] + b + off, sensor.min_range, sensor.max_range)
            render_returns(img, ranges, np.flatnonzero(np.isfinite(r_i)), r_i, beta_i, sensor, rng, per_ray,
                           gain=1.0 / n)
        _beam_artefacts(img, ranges, np.flatnonzero(np.isfinite(r_hit)), r_hit, beta, sensor, rng, noise)
    add_image_noise(img, rng, noise)
    return PolarImage(img, b, ranges, r_hit, seg_idx, beta)


def render_returns(img: np.ndarray, ranges: np.ndarray, rows: np.ndarray, r_hit: np.ndarray, beta: np.ndarray,
                   sensor: SonarModel, rng: np.random.Generator | None, noise: ImageNoise, gain: float = 1.0) -> None:
    """Add the beam profiles of the hits ``r_hit[rows]`` (incidence ``beta[rows]``, rad) to
    ``img`` with the per-beam artefacts: range/amplitude jitter, dropout patches and ghost
    peaks behind the return (only when ``rng`` is given). ``gain`` scales every amplitude
    (the 3D simulator splits a beam's energy over its vertical rays)."""
    beta_deg = np.rad2deg(beta[rows])
    amp = gain * sensor.profile.amplitude(beta_deg)
    sigma = sensor.profile.sigma_m(beta_deg)
    r_draw = r_hit[rows].copy()
    if rng is not None and len(rows):
        if noise.range_jitter > 0:
            r_draw += rng.normal(0.0, noise.range_jitter, len(rows))
        if noise.amplitude_jitter > 0:
            amp = amp * np.clip(1.0 + rng.normal(0.0, noise.amplitude_jitter, len(rows)), 0.0, None)
        for lo, hi in _patches(rng, len(rows), noise.dropout_rate, noise.dropout_beams):
            amp[lo:hi] *= rng.uniform(0.0, noise.dropout_gain)
    _render_profiles(img, ranges, rows, r_draw, amp, sigma)
    if rng is not None and len(rows):
        _render_ghosts(img, ranges, rows, r_draw, amp, sigma, rng, noise)


def _render_ghosts(img, ranges, rows, r_hit, amp, sigma, rng: np.random.Generator, noise: ImageNoise) -> None:
    """Ghost peaks (multipath) behind the returns ``r_hit`` of random patches of the beams ``rows``."""
    for lo, hi in _patches(rng, len(rows), noise.ghost_rate, noise.ghost_beams):
        delay = rng.uniform(*noise.ghost_delay)
        g = rng.uniform(*noise.ghost_gain)
        sel = slice(lo, hi)
        keep = r_hit[sel] + delay < ranges[-1]
        _render_profiles(img, ranges, rows[sel][keep], r_hit[sel][keep] + delay, g * amp[sel][keep], sigma[sel][keep])


def _beam_artefacts(img: np.ndarray, ranges: np.ndarray, rows: np.ndarray, r_hit: np.ndarray, beta: np.ndarray,
                    sensor: SonarModel, rng: np.random.Generator | None, noise: ImageNoise) -> None:
    """Dropout patches (whole beams attenuated) and ghost peaks behind the central return, for
    images whose beams were rendered from several sub-rays (:func:`simulate_image`)."""
    if rng is None or not len(rows):
        return
    for lo, hi in _patches(rng, len(rows), noise.dropout_rate, noise.dropout_beams):
        img[rows[lo:hi]] *= np.float32(rng.uniform(0.0, noise.dropout_gain))
    beta_deg = np.rad2deg(beta[rows])
    _render_ghosts(img, ranges, rows, r_hit[rows], sensor.profile.amplitude(beta_deg), sensor.profile.sigma_m(beta_deg),
                   rng, noise)


def add_image_noise(img: np.ndarray, rng: np.random.Generator | None, noise: ImageNoise) -> None:
    """Exponential background and salt-and-pepper speckle, in place (nothing without ``rng``)."""
    if rng is None:
        return
    if noise.background > 0:
        img += noise.background * rng.standard_exponential(img.shape, dtype=np.float32)
    if noise.speckle > 0:
        n = int(rng.binomial(img.size, noise.speckle))
        flat = rng.integers(0, img.size, n)
        salt = rng.random(n) < 0.5
        img.flat[flat[salt]] = rng.uniform(0.3, 1.0, int(salt.sum())).astype(np.float32)
        img.flat[flat[~salt]] = 0.0


@dataclass(frozen=True)
class VisibleLine:
    """Ground truth: the visible part of map segment ``index`` as seen by the sonar.

    ``segment`` is in the head frame (canonical), spanning the projections of the beams that
    hit it with a return above threshold; ``n_beams`` counts those beams.
    """

    index: int
    segment: Segment
    n_beams: int


def visible_lines(image: PolarImage, segments, pose, sensor: SonarModel = MB2250, threshold: float = 0.01,
                  min_beams: int = 10, min_length: float = 0.25) -> list[VisibleLine]:
    """Walls visible in ``image``'s ray cast: hit by >= ``min_beams`` beams whose clean peak
    amplitude exceeds ``2 * threshold`` and spanning >= ``min_length`` metres.

    This is the denominator of "% found" in the extraction benchmark.
    """
    seg = _as_segments(segments)
    pose = np.asarray(pose, dtype=float)
    amp = sensor.profile.amplitude(np.rad2deg(np.nan_to_num(image.incidence, nan=90.0)))
    ok = (image.hit_segment >= 0) & (amp > 2.0 * threshold)
    out = []
    for k in np.unique(image.hit_segment[ok]):
        sel = ok & (image.hit_segment == k)
        if sel.sum() < min_beams:
            continue
        p0, p1 = seg[k]
        m = Segment.from_endpoints(p0, p1)
        z, _, _ = to_vehicle(pose, (m.rho, m.theta))
        r, b = image.hit_range[sel], image.bearings[sel]
        pts = np.column_stack([r * np.cos(b), r * np.sin(b)])
        t = np.array([-np.sin(z[1]), np.cos(z[1])])
        s = pts @ t
        if s.max() - s.min() < min_length:
            continue
        out.append(VisibleLine(int(k), Segment(float(z[0]), float(z[1]), float(s.max() - s.min()),
                                               float(0.5 * (s.max() + s.min()))), int(sel.sum())))
    return out


def sample_lines(line, cov, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` lines ``(rho, theta)`` drawn from ``N(line, cov)`` (docs/METHOD.md §4.2 line-space simulation)."""
    return rng.multivariate_normal(np.asarray(line, dtype=float)[:2], np.asarray(cov, dtype=float), size=n)


def line_space_image(line, cov, bearings, ranges, rng: np.random.Generator, n: int = 100,
                     beam_mask: np.ndarray | None = None):
    """Polar image whose pixel value is the number of ``n`` sampled lines crossing it.

    Each sampled line ``(rho, theta)`` (head frame) meets beam ``b`` at
    ``r = rho / cos(b - theta)`` (only where ``cos > 0`` and ``r`` is inside the image).
    ``beam_mask`` limits the drawing to the beams where the true segment is visible.
    Returns ``(image float32 (n_beams, n_bins), samples (n, 2))``.
    """
    bearings = np.asarray(bearings, dtype=float)
    ranges = np.asarray(ranges, dtype=float)
    samples = sample_lines(line, cov, n, rng)
    res = ranges[1] - ranges[0]
    beams = np.arange(len(bearings)) if beam_mask is None else np.flatnonzero(beam_mask)
    c = np.cos(bearings[beams][None, :] - samples[:, 1:2])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = samples[:, 0:1] / c
    k = np.floor((r - ranges[0]) / res + 0.5)
    ok = (c > 1e-6) & (k >= 0) & (k < len(ranges))
    flat = (np.broadcast_to(beams[None, :], ok.shape)[ok] * len(ranges) + k[ok].astype(int))
    img = np.bincount(flat, minlength=len(bearings) * len(ranges)).astype(np.float32)
    return img.reshape(len(bearings), len(ranges)), samples
