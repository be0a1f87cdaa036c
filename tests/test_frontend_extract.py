"""Line extractors on synthetic scans with known lines, and on degenerate input."""

import numpy as np
import pytest

from linegraph.frontend import MULTIBEAM_METHODS, extract_lines
from linegraph.frontend.image import extract_points
from linegraph.frontend.sensors import MB2250
from linegraph.frontend.simulate import simulate_image, visible_lines
from linegraph.geometry import angle_diff, line_distance

BEARINGS = MB2250.bearings()


def line_scan(lines, rng, noise=0.005, per_beam=1, spread=0.03):
    """Polar points of head-frame lines [(rho, theta, b_lo, b_hi)], first hit per beam.

    ``per_beam > 1`` adds a radial peak region of that many points with Gaussian weights.
    """
    b_all, r_all, w_all = [], [], []
    for b in BEARINGS:
        hits = []
        for rho, theta, lo, hi in lines:
            c = np.cos(b - theta)
            if lo <= b <= hi and c > 0.2:
                hits.append(rho / c)
        if not hits:
            continue
        r0 = min(hits) + rng.normal(0, noise)
        offs = np.linspace(-spread, spread, per_beam) if per_beam > 1 else np.zeros(1)
        b_all += [b] * len(offs)
        r_all += list(r0 + offs)
        w_all += list(np.exp(-(offs / (0.5 * spread + 1e-9)) ** 2))
    return np.array(b_all), np.array(r_all), np.array(w_all)


# a corner: wall A (rho 4, theta 0.3) on the right half, wall B (rho 3, theta 1.4) on the left
CORNER = [(4.0, 0.3, -0.8, 0.45), (3.0, 1.4, 0.45, 0.8)]


def _check_corner(lines, tol_rho=0.02, tol_theta=np.deg2rad(1.0)):
    assert 2 <= len(lines) <= 3
    for rho, theta, _, _ in CORNER:
        d = [line_distance(ln.as_array(), (rho, theta)) for ln in lines]
        best = lines[int(np.argmin(d))]
        assert abs(best.rho - rho) < tol_rho
        assert abs(angle_diff(best.theta, theta)) < tol_theta


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_corner_one_point_per_beam(method):
    b, r, _ = line_scan(CORNER, np.random.default_rng(0))
    _check_corner(extract_lines(b, r, method=method))


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
@pytest.mark.parametrize("weighted", [False, True])
def test_corner_peak_regions(method, weighted):
    b, r, w = line_scan(CORNER, np.random.default_rng(1), per_beam=7)
    _check_corner(extract_lines(b, r, w if weighted else None, method=method))


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_results_are_canonical_finite_with_covariance(method):
    b, r, w = line_scan(CORNER, np.random.default_rng(2), per_beam=5)
    for ln in extract_lines(b, r, w, method=method):
        seg = ln.segment
        assert seg.rho >= 0 and np.isfinite([seg.rho, seg.theta, seg.length, seg.d]).all()
        assert ln.cov.shape == (2, 2) and np.all(np.linalg.eigvalsh(ln.cov) > 0)
        assert ln.n_beams >= 10 and seg.length >= 0.10


def test_segment_extent_matches_the_visible_part():
    # wall A seen between bearings -0.8 and 0.45: its endpoints are at those bearings
    b, r, _ = line_scan([CORNER[0]], np.random.default_rng(3), noise=0.002)
    (ln,) = extract_lines(b, r)
    ends = ln.segment.endpoints()
    bear = np.sort(np.arctan2(ends[:, 1], ends[:, 0]))
    assert abs(bear[0] - (-0.785)) < 0.01 and abs(bear[1] - 0.45) < 0.01


def test_fit_covariance_option_scales_with_noise():
    quiet = extract_lines(*line_scan([CORNER[0]], np.random.default_rng(4), noise=0.002)[:2], covariance="fit")
    loud = extract_lines(*line_scan([CORNER[0]], np.random.default_rng(4), noise=0.01)[:2], covariance="fit")
    assert loud[0].cov[0, 0] > 4 * quiet[0].cov[0, 0]
    assert np.all(np.linalg.eigvalsh(quiet[0].cov) > 0)


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_simulated_room_all_visible_walls_found(method):
    walls = np.array([[[0, 0], [8, 0]], [[8, 0], [8, 8]], [[8, 8], [0, 8]], [[0, 8], [0, 0]],
                      [[5, 3], [5.6, 3]], [[5.6, 3], [5.6, 3.6]], [[5.6, 3.6], [5, 3.6]], [[5, 3.6], [5, 3]]], float)
    pose = np.array([2.0, 2.5, 0.35])
    im = simulate_image(walls, pose, MB2250, np.random.default_rng(5))
    truth = visible_lines(im, walls, pose)
    assert len(truth) >= 3
    pts = extract_points(im.intensity, im.bearings, im.ranges, 0.01, MB2250.min_range)
    lines = extract_lines(*pts.category("c"), method=method)
    for v in truth:
        d = min(line_distance(ln.as_array(), (v.segment.rho, v.segment.theta)) for ln in lines)
        assert d < 0.06, (method, v.index, d)
    assert len(lines) <= 2 * len(truth)


# ---- degenerate input ---------------------------------------------------------------------

@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_empty_and_tiny_input(method):
    assert extract_lines([], [], method=method) == []
    assert extract_lines([0.1], [2.0], method=method) == []
    assert extract_lines([0.1, 0.2], [2.0, 2.0], method=method) == []
    assert extract_lines(np.linspace(-0.1, 0.1, 5), np.full(5, 3.0), method=method) == []  # < min_points beams


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_collinear_points_only_give_one_exact_line(method):
    b = np.linspace(-0.5, 0.5, 60)
    r = 3.0 / np.cos(b - 0.2)
    (ln,) = extract_lines(b, r, method=method)
    assert ln.rho == pytest.approx(3.0, abs=1e-9)
    assert ln.theta == pytest.approx(0.2, abs=1e-9)
    assert np.isfinite(ln.segment.length) and ln.segment.length > 3.0


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_single_beam_gives_nothing(method):
    # many points along one ray are collinear but come from one beam: not a wall
    assert extract_lines(np.zeros(50), np.linspace(1, 5, 50), method=method) == []


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_all_noise_images_give_no_lines(method):
    rng = np.random.default_rng(6)
    shape = (MB2250.n_beams, 300)  # 3 m of range keeps the saturated case quick for Hough
    blobs = np.zeros(shape, dtype=np.float32)                                      # 3x3 blobs at random
    for i, k in zip(rng.integers(1, shape[0] - 1, 300), rng.integers(100, shape[1] - 1, 300)):
        blobs[i - 1:i + 2, k - 1:k + 2] = 0.5
    for img in (rng.random(shape).astype(np.float32),                              # saturated noise
                0.002 * rng.standard_exponential(shape).astype(np.float32),        # background only
                blobs):                                                            # clutter surviving the median
        pts = extract_points(img, MB2250.bearings(), MB2250.ranges()[:300], 0.01, MB2250.min_range)
        for c in "abc":
            lines = extract_lines(*pts.category(c), method=method)
            if method == "hough":
                # voting without neighbour continuity chains a few aligned blobs into short
                # segments (the thesis's Hough also over-segmented); nothing wall-sized appears
                assert len(lines) <= 8 and all(ln.segment.length < 1.0 for ln in lines)
            else:
                assert lines == []


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises(bad):
    b, r, w = line_scan(CORNER, np.random.default_rng(7))
    r[10] = bad
    with pytest.raises(ValueError, match="non-finite"):
        extract_lines(b, r)
    r[10] = 3.0
    w[3] = bad
    with pytest.raises(ValueError, match="non-finite"):
        extract_lines(b, r, w)


def test_bad_arguments_raise():
    b, r, _ = line_scan(CORNER, np.random.default_rng(8))
    with pytest.raises(ValueError, match="same length"):
        extract_lines(b, r[:-1])
    with pytest.raises(ValueError, match="unknown method"):
        extract_lines(b, r, method="ransac")
    with pytest.raises(ValueError, match="split_merge"):
        extract_lines(b, r, no_such_param=1)
    with pytest.raises(ValueError, match=">= 0"):
        extract_lines(b, -r)


def test_unsorted_input_gives_the_same_lines():
    b, r, w = line_scan(CORNER, np.random.default_rng(9), per_beam=3)
    perm = np.random.default_rng(10).permutation(len(b))
    a = extract_lines(b, r, w)
    c = extract_lines(b[perm], r[perm], w[perm])
    assert len(a) == len(c)
    for x, y in zip(a, c):
        assert x.rho == pytest.approx(y.rho, abs=1e-9) and x.theta == pytest.approx(y.theta, abs=1e-9)
