import numpy as np
import pytest

from linegraph.geometry import (
    GeometryError, Line, Segment, between, canonical_line, compose, interpolate_poses, inverse, line_distance,
    segment_overlap, union_intervals, wrap_angle,
)
from linegraph.errors import DataError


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


# -- interpolate_poses: the end rule and the angle rule -----------------------------------------

T3 = np.array([0.0, 1.0, 3.0])
P3 = np.array([[0.0, 0.0, 0.1], [2.0, -1.0, 0.5], [4.0, 3.0, -0.5]])


@pytest.mark.parametrize("angle", ["circular", "linear"])
def test_interpolate_poses_hold_gives_the_end_poses_beyond_the_ends(angle):
    out = interpolate_poses([-5.0, 0.5, 2.0, 7.0], T3, P3, ends="hold", angle=angle)
    assert np.allclose(out[0], P3[0]) and np.allclose(out[3], P3[2])
    assert np.allclose(out[1, :2], [1.0, -0.5]) and np.allclose(out[2, :2], [3.0, 1.0])
    assert interpolate_poses(0.5, T3, P3, ends="hold", angle=angle).shape == (1, 3)


def test_interpolate_poses_raise_refuses_queries_outside_the_reference():
    with pytest.raises(DataError, match="outside reference"):
        interpolate_poses([0.5, 3.1], T3, P3, ends="raise", angle="circular")
    with pytest.raises(DataError, match="outside reference"):
        interpolate_poses([-0.1], T3, P3, ends="raise", angle="circular")
    # at the ends (to rounding) and with no query at all it answers
    out = interpolate_poses([-1e-12, 3.0 + 1e-12], T3, P3, ends="raise", angle="circular")
    assert np.allclose(out, P3[[0, 2]])
    assert interpolate_poses([], T3, P3, ends="raise", angle="circular").shape == (0, 3)


def test_interpolate_poses_circular_turns_the_short_way_across_pi():
    t, p = np.array([0.0, 1.0]), np.array([[0.0, 0.0, np.pi - 0.1], [0.0, 0.0, -np.pi + 0.1]])
    psi = interpolate_poses([0.25, 0.5, 0.75], t, p, ends="hold", angle="circular")[:, 2]
    # along the chord between the unit vectors: the midpoint exactly, the others near the constant rate
    assert psi[1] == pytest.approx(np.pi)
    assert np.allclose(wrap_angle(psi - np.array([np.pi - 0.05, np.pi, -np.pi + 0.05])), 0.0, atol=2e-4)
    assert np.all((psi > -np.pi) & (psi <= np.pi)) and np.all(np.abs(psi) > np.pi - 0.1)
    # linear interpolates the numbers as given: the long way unless the heading is unwrapped
    assert interpolate_poses([0.5], t, p, ends="hold", angle="linear")[0, 2] == pytest.approx(0.0)
    unwrapped = p.copy()
    unwrapped[:, 2] = np.unwrap(p[:, 2])
    assert interpolate_poses([0.5], t, unwrapped, ends="hold", angle="linear")[0, 2] == pytest.approx(np.pi)


def test_interpolate_poses_linear_keeps_whole_turns():
    t, p = np.array([0.0, 1.0]), np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 4 * np.pi]])
    assert interpolate_poses([0.5], t, p, ends="hold", angle="linear")[0, 2] == pytest.approx(2 * np.pi)
    assert interpolate_poses([0.5], t, p, ends="hold", angle="circular")[0, 2] == pytest.approx(0.0)


@pytest.mark.parametrize("ends", ["hold", "raise"])
@pytest.mark.parametrize("times", [[0.0, 2.0, 1.0], [0.0, 1.0, 1.0], [0.0, np.nan, 2.0]])
def test_interpolate_poses_refuses_times_not_strictly_increasing(ends, times):
    with pytest.raises(DataError, match="strictly increasing"):
        interpolate_poses([0.5], np.array(times), P3, ends=ends, angle="circular")


def test_interpolate_poses_refuses_bad_shapes_and_rules():
    with pytest.raises(DataError, match="poses"):
        interpolate_poses([0.5], T3, P3[:2], ends="hold", angle="circular")
    with pytest.raises(DataError, match="poses"):
        interpolate_poses([0.5], [], np.zeros((0, 3)), ends="hold", angle="circular")
    with pytest.raises(DataError, match="ends"):
        interpolate_poses([0.5], T3, P3, ends="extrapolate", angle="circular")
    with pytest.raises(DataError, match="angle"):
        interpolate_poses([0.5], T3, P3, ends="hold", angle="slerp")


def test_interpolate_poses_is_bitwise_np_interp_per_rule(rng):
    """The callers' results stay the same bits: x, y and the linear heading are np.interp of
    the columns, the circular one atan2 of np.interp of sin and cos."""
    t = np.cumsum(rng.uniform(0.01, 1.0, 200))
    p = np.column_stack([rng.normal(0, 50, 200), rng.normal(0, 50, 200), rng.uniform(-np.pi, np.pi, 200)])
    tq = rng.uniform(t[0], t[-1], 500)
    circ = interpolate_poses(tq, t, p, ends="raise", angle="circular")
    lin = interpolate_poses(tq, t, p, ends="hold", angle="linear")
    for i in range(2):
        assert np.array_equal(circ[:, i], np.interp(tq, t, p[:, i])) and np.array_equal(lin[:, i], circ[:, i])
    assert np.array_equal(lin[:, 2], np.interp(tq, t, p[:, 2]))
    assert np.array_equal(circ[:, 2], np.arctan2(np.interp(tq, t, np.sin(p[:, 2])), np.interp(tq, t, np.cos(p[:, 2]))))
