import numpy as np
import pytest

from linegraph.geometry import (
    GeometryError, Line, Segment, between, canonical_line, compose, inverse, line_distance,
    line_to_child, line_to_parent, segment_overlap, union_intervals, wrap_angle,
)

rng = np.random.default_rng(0)


def test_wrap_angle_range():
    a = np.linspace(-20, 20, 1001)
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    assert np.allclose(np.sin(w), np.sin(a)) and np.allclose(np.cos(w), np.cos(a))
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_segment_roundtrip_endpoints():
    for _ in range(200):
        p0, p1 = rng.uniform(-10, 10, (2, 2))
        s = Segment.from_endpoints(p0, p1)
        assert s.rho >= 0
        e = s.endpoints()
        # endpoints come back (order may swap when canonicalisation flips t)
        ok = np.allclose(e, [p0, p1]) or np.allclose(e, [p1, p0])
        assert ok
        assert s.length == pytest.approx(np.linalg.norm(p1 - p0))
        # both endpoints lie on the line
        assert np.allclose(s.line.signed_distance(e), 0, atol=1e-9)


def test_segment_canonical_flip_keeps_endpoints():
    s = Segment(-2.0, 0.3, 4.0, 1.0)
    c = s.canonical()
    assert c.rho == 2.0
    e1 = np.sort(s.endpoints(), axis=0)
    e2 = np.sort(c.endpoints(), axis=0)
    assert np.allclose(e1, e2)


def test_degenerate_segment_raises():
    with pytest.raises(GeometryError):
        Segment.from_endpoints([1, 1], [1, 1])
    with pytest.raises(GeometryError):
        Line(np.nan, 0.0)
    with pytest.raises(GeometryError):
        Segment(1.0, 0.0, -1.0, 0.0)


def test_se2_compose_inverse_between():
    for _ in range(50):
        a = rng.uniform(-5, 5, 3)
        b = rng.uniform(-5, 5, 3)
        a[2] = wrap_angle(a[2]); b[2] = wrap_angle(b[2])
        ab = compose(a, b)
        assert np.allclose(between(a, ab)[:2], b[:2])
        assert wrap_angle(between(a, ab)[2] - b[2]) == pytest.approx(0, abs=1e-12)
        ident = compose(a, inverse(a))
        assert np.allclose(ident[:2], 0, atol=1e-12) and abs(ident[2]) < 1e-12


def test_line_to_parent_and_child_are_inverse_and_consistent_with_points():
    for _ in range(100):
        pose = rng.uniform(-5, 5, 3)
        z = np.array([rng.uniform(0.1, 8), rng.uniform(-np.pi, np.pi)])
        m, _, _ = line_to_parent(pose, z)
        assert m[0] >= 0
        back, _, _ = line_to_child(pose, m)
        assert line_distance(back, z) < 1e-9
        # a point on z in the vehicle frame, moved to W, lies on m
        t = np.array([-np.sin(z[1]), np.cos(z[1])])
        p_v = z[0] * np.array([np.cos(z[1]), np.sin(z[1])]) + 1.7 * t
        c, s = np.cos(pose[2]), np.sin(pose[2])
        p_w = np.array([c * p_v[0] - s * p_v[1], s * p_v[0] + c * p_v[1]]) + pose[:2]
        assert Line(*m).signed_distance(p_w)[0] == pytest.approx(0, abs=1e-9)


def _num_jac(f, x, eps=1e-6):
    x = np.asarray(x, float)
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x); d[i] = eps
        diff = f(x + d) - f(x - d)
        diff[1] = wrap_angle(diff[1])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=1)


def test_line_to_parent_jacobians():
    for _ in range(50):
        pose = rng.uniform(-5, 5, 3)
        z = np.array([rng.uniform(0.1, 8), rng.uniform(-np.pi, np.pi)])
        _, Gx, Gz = line_to_parent(pose, z)
        m0 = line_to_parent(pose, z)[0]
        # compare in the same (non-flipping) branch: evaluate near z, keep sign of m0
        def fx(p):
            m = line_to_parent(p, z)[0]
            return m
        def fz(zz):
            return line_to_parent(pose, zz)[0]
        if m0[0] > 1e-3:
            assert np.allclose(_num_jac(fx, pose), Gx, atol=1e-6)
            assert np.allclose(_num_jac(fz, z), Gz, atol=1e-6)


def test_line_distance_form_invariant():
    assert line_distance([2.0, 0.3], [-2.0, 0.3 + np.pi]) == pytest.approx(0, abs=1e-12)
    assert line_distance([1.0, 0.0], [1.0, np.deg2rad(25)]) == pytest.approx(1.0)
    assert line_distance([1.0, 0.0], [1.0, np.deg2rad(10)], h=np.deg2rad(10)) == pytest.approx(1.0)


def test_canonical_line_vectorised():
    r, t = canonical_line(np.array([-1.0, 2.0]), np.array([0.0, 1.0]))
    assert np.allclose(r, [1.0, 2.0]) and np.allclose(t, [np.pi, 1.0])


def test_union_and_overlap():
    assert union_intervals([(0, 1), (1.05, 2), (5, 6)], max_gap=0.1) == [(0, 2), (5, 6)]
    a = Segment.from_endpoints([0, 1], [4, 1])
    b = Segment.from_endpoints([3, 1], [6, 1])
    c = Segment.from_endpoints([5, 1], [6, 1])
    assert segment_overlap(a, b) == pytest.approx(1.0)
    assert segment_overlap(a, c) == 0.0
