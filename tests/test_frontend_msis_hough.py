"""The MSIS point-Hough extractor through ``extract_lines(method="msis_hough")``."""

import numpy as np
import pytest

from linegraph.errors import ConfigError, DataError
from linegraph.frontend import extract_lines
from linegraph.frontend.msis_hough import MsisHoughParams, floored_tls_covariance, signed_tls_line
from linegraph.geometry import angle_diff


def _polar(q):
    return np.arctan2(q[:, 1], q[:, 0]), np.hypot(q[:, 0], q[:, 1])


def _basin(rng, n=3000, thick=2.0):
    """A 40 m x 30 m basin around the vehicle (walls x = 25, x = -15, y = 18, y = -12), each
    wall's echo a band ``thick`` m deep behind its face, plus uniform clutter."""
    s = rng.uniform(-1.0, 1.0, (4, n))
    d = rng.uniform(0.0, thick, (4, n)) ** 2 / thick  # dense at the face
    walls = [np.column_stack([25 + d[0], 3 + 15 * s[0]]), np.column_stack([-15 - d[1], 3 + 15 * s[1]]),
             np.column_stack([5 + 20 * s[2], 18 + d[2]]), np.column_stack([5 + 20 * s[3], -12 - d[3]])]
    clutter = rng.uniform(-14.0, 24.0, (300, 2))
    return np.vstack(walls + [clutter])


TRUTH = [(25.0, 0.0), (15.0, np.pi), (18.0, np.pi / 2), (12.0, -np.pi / 2)]


def test_finds_the_four_walls_of_a_basin_with_canonical_lines():
    q = _basin(np.random.default_rng(0))
    lines = extract_lines(*_polar(q), method="msis_hough", xy=q)
    assert len(lines) == 4
    for rho, theta in TRUTH:
        best = min(lines, key=lambda ln: abs(angle_diff(ln.theta, theta)) + abs(ln.rho - rho))
        assert abs(angle_diff(best.theta, theta)) < np.deg2rad(1.0)
        assert 0.0 < best.rho - rho < 0.6  # the fit sits in the dense part of the band, behind the face
        assert best.segment.length > 20.0 and best.rho >= 0
    for ln in lines:
        assert np.all(np.linalg.eigvalsh(ln.cov) > 0)
        assert ln.cov[1, 1] >= np.deg2rad(1.8) ** 2 * (1 - 1e-12)       # floors
        assert ln.n_points >= 40 and ln.n_beams == ln.n_points           # every echo its own bearing


def test_each_line_removes_its_echo_band_so_no_twins():
    q = _basin(np.random.default_rng(1), thick=3.5)
    thin = extract_lines(*_polar(q), method="msis_hough", xy=q, consume=None, max_lines=12)
    wide = extract_lines(*_polar(q), method="msis_hough", xy=q, max_lines=12)
    assert len(wide) == 4 and len(thin) > 4  # the rest of a 3.5 m band comes back as a parallel line


def test_input_order_does_not_change_the_lines():
    q = _basin(np.random.default_rng(2))
    perm = np.random.default_rng(3).permutation(len(q))
    a = extract_lines(*_polar(q), method="msis_hough", xy=q)
    b = extract_lines(*_polar(q[perm]), method="msis_hough", xy=q[perm])
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x.as_array(), y.as_array(), rtol=0, atol=1e-9)
        np.testing.assert_allclose(x.cov, y.cov, rtol=1e-9)


def test_xy_must_be_the_same_points():
    q = _basin(np.random.default_rng(4))
    b, r = _polar(q)
    with pytest.raises(ValueError, match="not the points"):
        extract_lines(b, r, method="msis_hough", xy=q + [0.01, 0.0])
    with pytest.raises(ValueError, match="shape"):
        extract_lines(b, r, method="msis_hough", xy=q[:-1])
    # without xy the polar points are used; only the rounding of the conversion differs
    a = extract_lines(b, r, method="msis_hough", xy=q)
    c = extract_lines(b, r, method="msis_hough")
    assert len(a) == len(c) == 4
    for x, y in zip(a, c):
        np.testing.assert_allclose(x.as_array(), y.as_array(), atol=1e-9)


def test_bad_parameters_and_weights_are_refused():
    q = _basin(np.random.default_rng(5), n=200)
    b, r = _polar(q)
    with pytest.raises(ValueError, match="msis_hough"):
        extract_lines(b, r, method="msis_hough", split_threshold=0.1)
    with pytest.raises(ConfigError, match="rho_cell"):
        extract_lines(b, r, method="msis_hough", rho_cell=0.0)
    with pytest.raises(ConfigError, match="min_points"):
        MsisHoughParams(min_points=1)
    with pytest.raises(ValueError, match="intensities"):
        extract_lines(b, r, np.ones_like(r), method="msis_hough")
    assert extract_lines(b[:30], r[:30], method="msis_hough") == []          # fewer than min_points
    assert extract_lines(b, r, method="msis_hough", max_range=5.0) == []     # everything beyond range


def test_covariance_of_an_exact_line_is_the_floors_and_flips_with_the_canonical_form():
    # wall x = -10 seen from y = 2 .. 12: the signed fit has theta = 0, rho = -10; canonical is
    # (10, pi), where d rho' = -d rho, so the cross term changes sign
    y = np.linspace(2.0, 12.0, 101)
    p = np.column_stack([np.full_like(y, -10.0), y])
    rho, theta, c = signed_tls_line(p)
    assert rho == pytest.approx(-10.0) and theta == pytest.approx(0.0, abs=1e-12)
    params = MsisHoughParams()
    R = floored_tls_covariance(p, rho, theta, c, params)
    vth, ct = np.deg2rad(params.sigma_theta_min_deg) ** 2, 7.0       # c . t = centroid y
    np.testing.assert_allclose(R, [[0.4 ** 2 + ct * ct * vth, ct * vth], [ct * vth, vth]], rtol=1e-12)
    (ln,) = extract_lines(*_polar(p), method="msis_hough", xy=p, min_points=40, min_votes=40)
    assert ln.rho == pytest.approx(10.0) and abs(angle_diff(ln.theta, np.pi)) < 1e-9
    np.testing.assert_allclose(ln.cov, R * [[1, -1], [-1, 1]], rtol=1e-9)


def _pinged_wall_and_streak(rng):
    """A wall x = 20 seen by 40 pings (1.8-deg steps, each ping one echo 0.5 m deep at the face)
    and, at bearing 130 deg, one ping whose echo is a 9 m radial streak (the smear of one beam):
    ``(points, ping labels)``."""
    pts, labels = [], []
    for i, b in enumerate(np.deg2rad(np.arange(-35.0, 35.0, 1.8))):
        r = 20.0 / np.cos(b) + rng.uniform(0.0, 0.5, 3)
        pts.append(np.column_stack([r * np.cos(b), r * np.sin(b)]))
        labels.append(np.full(3, i))
    b, r = np.deg2rad(130.0), np.linspace(15.0, 24.0, 90)
    pts.append(np.column_stack([r * np.cos(b), r * np.sin(b)]))
    labels.append(np.full(90, 999))
    return np.vstack(pts), np.concatenate(labels)


def test_a_single_pings_streak_is_not_a_wall_when_pings_are_counted():
    q, pings = _pinged_wall_and_streak(np.random.default_rng(3))
    kw = dict(method="msis_hough", xy=q, min_points=40, min_votes=40, min_length=6.0)
    every = extract_lines(*_polar(q), **kw)
    assert len(every) == 2  # the streak passes every point-count rule: 90 echoes over 9 m
    counted = extract_lines(*_polar(q), pings=pings, **kw)
    assert sorted(ln.n_beams for ln in counted) == [1, 39]  # n_beams counts pings
    walls = extract_lines(*_polar(q), pings=pings, min_pings=4, **kw)
    assert len(walls) == 1 and walls[0].rho == pytest.approx(20.25, abs=0.3) and abs(walls[0].theta) < 0.02
    # the labels follow their points through the extractor's sort by bearing
    order = np.random.default_rng(4).permutation(len(q))
    shuffled = extract_lines(*_polar(q[order]), xy=q[order], pings=pings[order], min_pings=4,
                             **{k: v for k, v in kw.items() if k != "xy"})
    assert len(shuffled) == 1 and shuffled[0].rho == pytest.approx(walls[0].rho)


def test_ping_labels_are_checked():
    q, pings = _pinged_wall_and_streak(np.random.default_rng(3))
    with pytest.raises(DataError, match="one label per point"):
        extract_lines(*_polar(q), method="msis_hough", xy=q, pings=pings[:-1])
    with pytest.raises(DataError, match="integer labels"):
        extract_lines(*_polar(q), method="msis_hough", xy=q, pings=pings + 0.5)
    with pytest.raises(ConfigError, match="msis_hough"):
        extract_lines(*_polar(q), method="split_merge", pings=pings)
    with pytest.raises(ConfigError):
        MsisHoughParams(min_pings=-1)


def test_a_streak_spans_no_bearing_and_a_wall_does():
    # the streak's 90 echoes were measured at one head angle; the wall's over 70 deg of them
    q, pings = _pinged_wall_and_streak(np.random.default_rng(3))
    kw = dict(method="msis_hough", xy=q, min_points=40, min_votes=40, min_length=6.0)
    measured = np.arctan2(q[:, 1], q[:, 0])
    walls = extract_lines(*_polar(q), ping_bearings=measured, min_bearing_span_deg=3.0, **kw)
    assert len(walls) == 1 and walls[0].rho == pytest.approx(20.25, abs=0.3) and abs(walls[0].theta) < 0.02
    # without ping_bearings the points' own bearings are used: the same here (no compensation)
    assert len(extract_lines(*_polar(q), min_bearing_span_deg=3.0, **kw)) == 1
    # a compensated streak no longer points at the origin: its points' bearings spread over
    # several degrees, but the bearing it was measured at is still one
    shifted = q.copy()
    streak = pings == 999
    # 3 m across its beam (a vehicle's travel over part of a turn): 4 deg of bearing from V
    shifted[streak] += 3.0 * np.array([-np.sin(np.deg2rad(130.0)), np.cos(np.deg2rad(130.0))])
    kw["xy"] = shifted
    by_points = extract_lines(*_polar(shifted), min_bearing_span_deg=3.0, **kw)
    by_ping = extract_lines(*_polar(shifted), ping_bearings=measured, min_bearing_span_deg=3.0, **kw)
    assert len(by_points) == 2 and len(by_ping) == 1


def test_bearing_span_is_the_smallest_arc():
    from linegraph.frontend.msis_hough import bearing_span

    assert bearing_span(np.array([0.3])) == 0.0
    assert bearing_span(np.deg2rad([179.0, -179.0, 180.0])) == pytest.approx(np.deg2rad(2.0))
    assert bearing_span(np.deg2rad([0.0, 90.0, 10.0])) == pytest.approx(np.deg2rad(90.0))


def test_ping_bearings_are_checked():
    q, _ = _pinged_wall_and_streak(np.random.default_rng(3))
    b = np.arctan2(q[:, 1], q[:, 0])
    with pytest.raises(DataError, match="one bearing per point"):
        extract_lines(*_polar(q), method="msis_hough", xy=q, ping_bearings=b[:-1])
    bad = b.copy()
    bad[0] = np.nan
    with pytest.raises(DataError, match="finite"):
        extract_lines(*_polar(q), method="msis_hough", xy=q, ping_bearings=bad)
    with pytest.raises(ConfigError, match="msis_hough"):
        extract_lines(*_polar(q), method="split_merge", ping_bearings=b)
    with pytest.raises(ConfigError):
        MsisHoughParams(min_bearing_span_deg=-1.0)
