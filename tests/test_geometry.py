import numpy as np
import pytest

from linegraph.geometry import (
    GeometryError, Line, Segment, between, canonical_line, compose, inverse, line_distance,
    segment_overlap, union_intervals, wrap_angle,
)


@pytest.fixture
def rng():
    """A fresh generator per test: its inputs do not depend on which tests ran before."""
    return np.random.default_rng(0)


def test_wrap_angle_range():
    a = np.linspace(-20, 20, 1001)
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    assert np.allclose(np.sin(w), np.sin(a)) and np.allclose(np.cos(w), np.cos(a))
    assert wrap_angle(-np.pi) == pytest.approx(np.pi)


def test_wrap_angle_float_path_is_bitwise_the_array_path(rng):
    a = np.r_[rng.uniform(-20, 20, 5000), np.pi, -np.pi, 0.0, -0.0, 3 * np.pi, 1e-300, np.nextafter(np.pi, 4)]
    w = wrap_angle(a)
    for v, ref in zip(a, w):
        for scalar in (float(v), np.float64(v)):
            got = wrap_angle(scalar)
            assert type(got) is float and got == ref
    assert type(wrap_angle(np.array(0.5))) is float and wrap_angle(np.array([0.5])).shape == (1,)


def test_segment_roundtrip_endpoints(rng):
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


def test_se2_compose_inverse_between(rng):
    for _ in range(50):
        a = rng.uniform(-5, 5, 3)
        b = rng.uniform(-5, 5, 3)
        a[2] = wrap_angle(a[2]); b[2] = wrap_angle(b[2])
        ab = compose(a, b)
        assert np.allclose(between(a, ab)[:2], b[:2])
        assert wrap_angle(between(a, ab)[2] - b[2]) == pytest.approx(0, abs=1e-12)
        ident = compose(a, inverse(a))
        assert np.allclose(ident[:2], 0, atol=1e-12) and abs(ident[2]) < 1e-12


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
