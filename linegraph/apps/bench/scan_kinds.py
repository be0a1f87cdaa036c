"""Kinds of multibeam scans for ``linegraph bench extraction`` beyond the MB2250 arenas.

The arenas' frames are one sonar (MB2250: 10 m, 512 beams, 1 cm bins) with its own artefacts,
so they do not show how an extractor does on a sonar it was not tuned for. Each named kind
here varies one thing from a base scan (10 m range, 512 beams over 130 deg, 2 cm range
noise) and draws ``frames`` fixed-seed frames of it:

* ``noise_1cm, noise_3cm, noise_10cm``: Gaussian range noise of that standard deviation;
* ``range_5m, range_15m, range_50m``: the room (and the sonar's range) scaled to it;
* ``beams_64 .. beams_1024``: the same fan sampled by that many beams;
* ``dropouts``: 10-40 % of the beams return nothing, in runs (mean 8 beams);
* ``clutter``: 5-20 % of the beams return a random range instead of the wall;
* ``grazing``: one wall seen at 70-85 deg incidence (at its visible part's middle);
* ``speckle``: points of a polar image (2 cm bins) whose wall return is multiplied by
  exponential speckle over an exponential background, every bin above 0.25 of the mean wall
  peak a point weighted by its intensity (several points a beam, some beams none, some
  background points).

A room is a polyline of 3-4 walls around the sonar (vertices in bearing order, at 35-85 % of
the range), so every beam sees one wall and none hides another. A wall is *visible* when
>= 10 beams return from it and the returns span >= 0.25 m (as ``visible_lines``); found and
``d_h`` are scored by :func:`linegraph.apps.bench.extraction.match`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Iterator

import numpy as np

from linegraph.frontend.simulate import cast_rays
from linegraph.geometry import Segment


@dataclass(frozen=True)
class ScanKind:
    """One kind of scan: the sonar and what goes wrong with its returns."""

    #: sonar range (m); the room is drawn within it
    range_max: float = 10.0
    #: beams over the fan
    beams: int = 512
    #: fan width (deg)
    fov_deg: float = 130.0
    #: standard deviation of the range noise (m)
    noise: float = 0.02
    #: fraction of beams missing, drawn uniformly in this interval per frame (in runs)
    dropout: tuple[float, float] = (0.0, 0.0)
    #: fraction of beams replaced by a random range, drawn uniformly in this interval per frame
    clutter: tuple[float, float] = (0.0, 0.0)
    #: incidence (deg) of a single grazing wall, drawn in this interval; (0, 0): a room
    grazing: tuple[float, float] = (0.0, 0.0)
    #: points from a speckled polar image (intensities as weights) instead of one per beam
    speckle: bool = False


BASE = ScanKind()
KINDS = {
    "noise_1cm": replace(BASE, noise=0.01), "noise_3cm": replace(BASE, noise=0.03),
    "noise_10cm": replace(BASE, noise=0.10),
    "range_5m": replace(BASE, range_max=5.0), "range_15m": replace(BASE, range_max=15.0),
    "range_50m": replace(BASE, range_max=50.0),
    **{f"beams_{n}": replace(BASE, beams=n) for n in (64, 128, 256, 512, 1024)},
    "dropouts": replace(BASE, dropout=(0.10, 0.40)), "clutter": replace(BASE, clutter=(0.05, 0.20)),
    "grazing": replace(BASE, grazing=(70.0, 85.0)), "speckle": replace(BASE, speckle=True),
}
MIN_BEAMS, MIN_SPAN = 10, 0.25          # a visible wall (as frontend.simulate.visible_lines)
SPECKLE_BIN, SPECKLE_KEEP, SPECKLE_BACKGROUND = 0.02, 0.25, 0.03


@dataclass
class Visible:
    """A visible wall: its line with the extent of its returns (head frame)."""

    index: int
    segment: Segment


@dataclass
class Frame:
    """One scan: flat points (``weights`` None: one unweighted point per beam) and the walls."""

    bearings: np.ndarray
    ranges: np.ndarray
    weights: np.ndarray | None
    visible: list
    range_max: float


def _room(kind: ScanKind, rng) -> np.ndarray:
    """``(W, 2, 2)`` wall end points: a polyline around the sonar, or one grazing wall."""
    R = kind.range_max
    if kind.grazing[1] > 0:
        phi = rng.uniform(-0.5, 0.5)
        beta = np.deg2rad(rng.uniform(*kind.grazing)) * rng.choice((-1.0, 1.0))
        p = rng.uniform(0.4, 0.6) * R * np.array([np.cos(phi), np.sin(phi)])
        t = np.array([-np.sin(phi + beta), np.cos(phi + beta)])      # along the wall
        return np.array([[p - 0.3 * R * t, p + 0.3 * R * t]])
    k = int(rng.integers(3, 5))
    half = np.deg2rad(kind.fov_deg) / 2 + 0.15
    b = np.linspace(-half, half, k + 1) + rng.uniform(-0.1, 0.1, k + 1)
    r = rng.uniform(0.35, 0.85, k + 1) * R
    v = np.column_stack([r * np.cos(b), r * np.sin(b)])
    return np.stack([v[:-1], v[1:]], axis=1)


def _runs_mask(n: int, fraction: float, rng) -> np.ndarray:
    """``n`` beams, about ``fraction`` of them True, in runs of mean length 8."""
    mask = np.zeros(n, bool)
    while mask.mean() < fraction:
        a = int(rng.integers(0, n))
        mask[a:a + int(rng.geometric(1 / 8))] = True
    return mask


def _visible(walls: np.ndarray, idx: np.ndarray, bearings: np.ndarray, hit_r: np.ndarray) -> list:
    out = []
    for k in np.unique(idx[idx >= 0]):
        sel = idx == k
        if sel.sum() < MIN_BEAMS:
            continue
        m = Segment.from_endpoints(*walls[k])
        pts = hit_r[sel, None] * np.column_stack([np.cos(bearings[sel]), np.sin(bearings[sel])])
        s = pts @ np.array([-np.sin(m.theta), np.cos(m.theta)])
        if s.max() - s.min() >= MIN_SPAN:
            out.append(Visible(int(k), Segment(m.rho, m.theta, float(s.max() - s.min()),
                                               float(0.5 * (s.max() + s.min())))))
    return out


def _speckle_points(bearings: np.ndarray, r: np.ndarray, range_max: float, rng):
    """Weighted points of a speckled polar image with the walls at ``r`` (NaN: no wall)."""
    bins = np.arange(0.5, range_max, SPECKLE_BIN)
    img = rng.exponential(SPECKLE_BACKGROUND, (len(bearings), len(bins)))
    wall = np.isfinite(r)
    prof = np.exp(-0.5 * ((bins[None, :] - np.nan_to_num(r, nan=-1e3)[:, None]) / SPECKLE_BIN) ** 2)
    img += wall[:, None] * prof * rng.exponential(1.0, img.shape)
    bi, ri = np.nonzero(img > SPECKLE_KEEP)
    return bearings[bi], bins[ri], img[bi, ri]


def make_frame(kind: ScanKind, rng) -> Frame:
    """One frame of ``kind`` (see the module doc)."""
    walls = _room(kind, rng)
    half = np.deg2rad(kind.fov_deg) / 2
    bearings = np.linspace(-half, half, kind.beams)
    r, idx, _ = cast_rays(walls, np.zeros(2), bearings, 0.0, kind.range_max)
    measured = r + rng.normal(0.0, kind.noise, r.shape)
    idx = np.where(np.isfinite(r), idx, -1)
    if kind.dropout[1] > 0:
        gone = _runs_mask(kind.beams, rng.uniform(*kind.dropout), rng)
        measured[gone], idx[gone] = np.nan, -1
    if kind.clutter[1] > 0:
        cl = rng.random(kind.beams) < rng.uniform(*kind.clutter)
        measured[cl], idx[cl] = rng.uniform(0.5, kind.range_max, int(cl.sum())), -1
    visible = _visible(walls, idx, bearings, r)
    if kind.speckle:
        b, rr, w = _speckle_points(bearings, measured, kind.range_max, rng)
        return Frame(b, rr, w, visible, kind.range_max)
    ok = np.isfinite(measured) & (measured > 0) & (measured <= kind.range_max)
    return Frame(bearings[ok], measured[ok], None, visible, kind.range_max)


def frames(name: str, n: int, seed: int = 0) -> Iterator[Frame]:
    """``n`` frames of the kind ``name``, the same for the same seed (one generator per kind)."""
    rng = np.random.default_rng([seed, sorted(KINDS).index(name)])
    for _ in range(n):
        yield make_frame(KINDS[name], rng)


# ---- the bench over the kinds ----------------------------------------------------------------

#: frames per kind of the default run (and of --quick)
FRAMES, QUICK_FRAMES = 40, 8


def _auto_params(method: str, b: np.ndarray, r: np.ndarray) -> dict | None:
    """The thresholds measured on the frame (``frame_thresholds``) as ``method``'s keywords;
    None where the frontend has no ``frame_thresholds``."""
    try:
        from linegraph.frontend.scan import frame_thresholds
    except ImportError:
        return None
    th = frame_thresholds(b, r)
    try:
        return th.params(method)
    except TypeError:            # a frontend whose thresholds are split and merge's only
        return th.params() if method == "split_merge" else None


def run_kinds(n_frames: int = FRAMES, seed: int = 0, kinds=None, methods=None, auto: bool = True) -> dict:
    """Every multibeam extractor (defaults, and with the thresholds measured on each frame
    when ``auto``) on ``n_frames`` frames of every kind: ``{kind: {row: Tally.row}}``."""
    from linegraph.apps.bench.matching import Tally, match
    from linegraph.frontend import MULTIBEAM_METHODS, extract_lines

    methods = tuple(methods or MULTIBEAM_METHODS)
    out = {}
    for name in kinds or KINDS:
        tallies: dict = {}
        for fr in frames(name, n_frames, seed):
            b1, r1 = _beam_representatives(fr)
            for m in methods:
                variants = [(m, {})]
                if auto:
                    p = _auto_params(m, b1, r1)
                    if p is not None:
                        variants.append((f"{m} auto", p))
                for row, p in variants:
                    lines = extract_lines(fr.bearings, fr.ranges, fr.weights, method=m,
                                          max_range=fr.range_max, **p)
                    t = tallies.setdefault(row, Tally())
                    t.add_time(0.0)
                    match([ln.segment for ln in lines], fr.visible, t)
        out[name] = {row: t.row(0.0) for row, t in tallies.items()}
    return out


def _beam_representatives(fr: Frame) -> tuple[np.ndarray, np.ndarray]:
    """One return per beam for ``frame_thresholds``: the strongest point of each beam."""
    if fr.weights is None:
        return fr.bearings, fr.ranges
    order = np.lexsort((-fr.weights, fr.bearings))
    b, r = fr.bearings[order], fr.ranges[order]
    first = np.concatenate(([True], b[1:] != b[:-1]))
    return b[first], r[first]


def format_kinds(res: dict, before: dict | None = None) -> str:
    """One line per kind and row: found % and RMSE d_h (cm), and the ``before`` figures beside."""
    head = f"{'kind':<12}{'extractor':<20}{'visible':>8}{'found %':>9}{'d_h cm':>8}{'segments':>9}"
    if before:
        head += f"{'before %':>10}{'before d_h':>11}"
    lines = [head, "-" * len(head)]
    for kind, rows in res.items():
        for row, r in rows.items():
            s = (f"{kind:<12}{row:<20}{r['visible']:>8d}{r['pct_found']:>9.1f}{r['rmse_dh_cm']:>8.2f}"
                 f"{r['segments']:>9d}")
            if before:
                b = before.get(kind, {}).get(row)
                s += f"{b['pct_found']:>10.1f}{b['rmse_dh_cm']:>11.2f}" if b else f"{'n/a':>10}{'n/a':>11}"
            lines.append(s)
    return "\n".join(lines)
