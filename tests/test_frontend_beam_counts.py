"""The same walls give the same lines whatever the beam count, and every extractor keeps a
floor of found walls on every kind of scan of the widened extraction bench."""

import numpy as np
import pytest

from linegraph.apps.bench import scan_kinds
from linegraph.frontend import MULTIBEAM_METHODS, extract_lines
from linegraph.frontend.scan import frame_thresholds
from linegraph.frontend.simulate import cast_rays
from linegraph.geometry import Segment, angle_diff

#: a harbour-like corner and quay at 4-14 m, seen by a 130-deg fan
WALLS = np.array([[[12.0, -9.0], [12.0, 3.0]], [[12.0, 3.0], [4.0, 8.0]]])
RHO_TOL, THETA_TOL = 0.05, np.deg2rad(1.0)        # m, rad: 5 cm range noise on 12 m walls


def _lines_at(beams: int, seed: int):
    rng = np.random.default_rng(seed)
    b = np.linspace(-np.deg2rad(65), np.deg2rad(65), beams)
    r, _, _ = cast_rays(WALLS, np.zeros(2), b, 0.0, 30.0)
    r = r + rng.normal(0.0, 0.05, r.shape)
    ok = np.isfinite(r) & (rng.random(beams) > 0.05)     # 5 % dropouts, as the harbour's multibeam
    th = frame_thresholds(b[ok], r[ok])
    return extract_lines(b[ok], r[ok], max_range=30.0, **th.params())


def _truth():
    return [Segment.from_endpoints(*w) for w in WALLS]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_same_walls_same_lines_at_128_to_1024_beams(seed):
    truth = _truth()
    for beams in (128, 256, 512, 1024):
        lines = _lines_at(beams, seed)
        # one or two lines a wall (a wall cut in two by a dropout run is allowed, no more)
        assert len(truth) <= len(lines) <= 2 * len(truth), (beams, len(lines))
        for t in truth:
            best = min(lines, key=lambda ln: abs(ln.rho - t.rho) + abs(angle_diff(ln.theta, t.theta)))
            assert abs(best.rho - t.rho) < RHO_TOL, (beams, best.rho, t.rho)
            assert abs(angle_diff(best.theta, t.theta)) < THETA_TOL, (beams, best.theta, t.theta)


def test_line_counts_agree_across_beam_counts():
    counts = [len(_lines_at(beams, 7)) for beams in (128, 256, 512, 1024)]
    assert max(counts) - min(counts) <= len(WALLS), counts


def test_errors_shared_by_neighbouring_beams_are_measured_and_ask_more_beams():
    rng = np.random.default_rng(4)
    b = np.linspace(-0.6, 0.6, 1024)   # 0.067 deg a beam: the 0.5-deg lag is 8 beams
    r, _, _ = cast_rays(WALLS[:1], np.zeros(2), b, 0.0, 30.0)
    ok = np.isfinite(r)
    shared = np.repeat(rng.normal(0.0, 0.05, 1024 // 4 + 1), 4)[:1024]  # one error per 4 beams
    b, r = b[ok], r[ok] + shared[ok]
    th = frame_thresholds(b, r)
    assert abs(th.noise - 0.05) < 0.015                 # lag 1 alone sees mostly zeros
    assert 30 <= th.line_points <= 80                   # about ten independent beams of four


def test_merge_sigma_joins_noisy_parts_of_one_wall():
    rng = np.random.default_rng(3)
    b = np.linspace(-0.6, 0.6, 1024)
    r, _, _ = cast_rays(WALLS[:1], np.zeros(2), b, 0.0, 30.0)
    ok = np.isfinite(r)
    b, r = b[ok], r[ok] + rng.normal(0.0, 0.05, int(ok.sum()))
    th = frame_thresholds(b, r)
    assert abs(th.noise - 0.05) < 0.01          # measured alike at any beam spacing
    tight = {**th.params(), "split_threshold": 2.0 * th.noise}   # a wall cut into many parts
    assert tight["line_points"] == 10  # independent errors: ten beams are ten independent ones
    without = extract_lines(b, r, **{**tight, "merge_sigma": 0.0, "line_points": 0})  # its parts
    with_ = extract_lines(b, r, **tight)
    assert len(with_) == 1 < len(without)


#: found % floors per kind and extractor on 8 frames (seed 0): the measured figures on 40
#: frames less a margin of 10 points (a frame holds about 3.5 walls, so 8 frames ~ 28 walls)
FLOORS = {
    "noise_1cm": (90, 90, 90), "noise_3cm": (70, 90, 90), "noise_10cm": (0, 0, 40),
    "range_5m": (89, 90, 90), "range_15m": (90, 90, 90), "range_50m": (90, 15, 5),
    "beams_64": (75, 0, 0), "beams_128": (85, 30, 15), "beams_256": (90, 90, 85),
    "beams_512": (90, 90, 89), "beams_1024": (90, 90, 90), "dropouts": (90, 90, 88),
    "clutter": (88, 40, 89), "grazing": (40, 75, 20), "speckle": (85, 90, 90),
}


@pytest.mark.parametrize("kind", sorted(scan_kinds.KINDS))
def test_every_extractor_keeps_its_floor_on_every_kind(kind):
    res = scan_kinds.run_kinds(scan_kinds.QUICK_FRAMES, seed=0, kinds=[kind], auto=False)[kind]
    for method, floor in zip(("split_merge", "incremental", "hough"), FLOORS[kind]):
        assert method in MULTIBEAM_METHODS
        assert res[method]["pct_found"] >= floor, (kind, method, res[method]["pct_found"])


def test_kinds_are_fixed_by_their_seed():
    a = next(scan_kinds.frames("clutter", 1, seed=4))
    b = next(scan_kinds.frames("clutter", 1, seed=4))
    assert np.array_equal(a.ranges, b.ranges) and len(a.visible) == len(b.visible) > 0
