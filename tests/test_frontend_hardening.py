"""The line extractors on hostile input: bounded allocation whatever the data,
degenerate input gives [] (never a dereferenced None), bad input and parameters a one-line
error naming them, and -- property-based -- random bearings / ranges / intensities with NaN,
inf, negative, huge and degenerate values give either a clean error or finite lines with
positive-definite covariances."""

import re
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from linegraph.errors import ConfigError, DataError, LinegraphError
from linegraph.frontend import METHODS, MULTIBEAM_METHODS, extract_lines
from linegraph.frontend.fitting import ExtractedLine, LineParams
from linegraph.frontend.hough import accumulator_shape, hough_votes
from linegraph.frontend.image import extract_points, polar_to_cartesian
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.limits import MAX_ACCUMULATOR_CELLS

FAN = np.linspace(-0.6, 0.6, 80)
NUMPY_REPR = re.compile(r"np\.float|array\(|\n")


def wall(b=FAN, rho=3.0, theta=0.2):
    return b, rho / np.cos(b - theta)


def basin_turn(n=400, seed=0):
    """Points of a 360-deg turn inside a 20 m x 16 m basin (an MSIS scan), polar and xy."""
    rng = np.random.default_rng(seed)
    b = np.sort(rng.uniform(-np.pi, np.pi, n))
    c, s = np.cos(b), np.sin(b)
    with np.errstate(divide="ignore"):
        t = np.min(np.stack([np.where(c > 0, 10 / c, np.inf), np.where(c < 0, -10 / c, np.inf),
                             np.where(s > 0, 8 / s, np.inf), np.where(s < 0, -8 / s, np.inf)]), axis=0)
    r = t + rng.normal(0, 0.05, n)
    return b, r


def assert_one_line(exc):
    msg = str(exc)
    assert msg and not NUMPY_REPR.search(msg), msg


# ---- 1. the Hough accumulators are bounded by the sensor's range ------------------------------

def test_hough_accumulator_shape_is_set_by_the_range_not_the_data():
    b, r = wall()
    r_far = r.copy()
    r_far[7] = 1e7  # one far return: before, the accumulator grew to 180 x 6.7e7 cells
    acc, _, _, j_end = hough_votes(b, r_far)
    assert acc.shape == accumulator_shape(0.15, np.deg2rad(2.0), LineParams().max_range) == (180, 668)
    assert acc.nbytes < 1.1e6
    near, _, _, _ = hough_votes(b, r)
    assert near.shape == acc.shape
    # the far return's votes fall outside [0, max_range) and are dropped; the rest is unchanged
    assert acc.sum() < near.sum() and j_end == int(np.floor(r.max() / 0.15)) + 1


@pytest.mark.parametrize("method", MULTIBEAM_METHODS)
def test_a_far_return_is_refused_before_anything_is_allocated(method):
    b, r = wall()
    r[7] = 1e7
    tracemalloc.start()
    try:
        with pytest.raises(DataError, match="beyond max_range = 100 m") as exc:
            extract_lines(b, r, method=method)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 5e6, peak  # the refusal costs the checks, not an accumulator
    assert_one_line(exc.value)
    # a longer-range sonar says so; the accumulator grows with that range only
    assert len(extract_lines(b, wall()[1], method=method, max_range=1000.0)) == 1


def test_msis_drops_returns_beyond_its_range_with_a_fixed_accumulator():
    b, r = basin_turn()
    base = extract_lines(b, r, method="msis_hough")
    r2, b2 = np.append(r, [1e7, 1e300]), np.append(b, [0.3, -1.0])
    tracemalloc.start()
    try:
        far = extract_lines(b2, r2, method="msis_hough")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 60e6, peak  # 180 x 335 cells and the points' votes, whatever the far returns
    assert len(base) == len(far) >= 3
    for x, y in zip(base, far):
        np.testing.assert_array_equal(x.as_array(), y.as_array())


def test_accumulators_finer_than_the_cell_limit_are_refused():
    with pytest.raises(ConfigError, match="MAX_ACCUMULATOR_CELLS"):
        accumulator_shape(1e-6, np.deg2rad(2.0), 100.0)
    with pytest.raises(ConfigError, match="accumulator"):
        extract_lines(*wall(), method="hough", rho_res=1e-5)
    with pytest.raises(ConfigError, match="accumulator"):
        MsisHoughParams(rho_cell=1e-4)
    assert 180 * 668 < MAX_ACCUMULATOR_CELLS


def test_the_cartesian_resampling_is_bounded():
    img = np.zeros((4, 3), np.float32)
    with pytest.raises(DataError, match="MAX_CARTESIAN_PIXELS"):
        polar_to_cartesian(img, [-0.1, 0.0, 0.1, 0.2], [1.0, 500.0, 999.0], pixel=0.01)


# ---- 2. degenerate input: [] or a clear error, never a dereferenced None -------------------

DEGENERATE = {
    "all ranges zero": (FAN, np.zeros(FAN.size)),
    "one point": (np.array([0.1]), np.array([2.0])),
    "all points identical": (np.zeros(60), np.full(60, 3.0)),
    "coincident points on many beams": (np.repeat(FAN, 3), np.zeros(3 * FAN.size)),
    "ranges a denormal": (FAN, np.full(FAN.size, 1e-310)),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", sorted(DEGENERATE))
def test_degenerate_input_gives_no_lines(method, case):
    b, r = DEGENERATE[case]
    kw = dict(min_points=2, min_votes=2, min_length=0.0) if method == "msis_hough" else {}
    assert extract_lines(b, r, method=method, **kw) == []
    if method != "msis_hough":
        assert extract_lines(b, r, np.ones_like(r), method=method) == []


@pytest.mark.parametrize("method", METHODS)
def test_collinear_duplicates_give_the_one_line(method):
    b, r = wall()
    bb, rr = np.repeat(b, 4), np.repeat(r, 4)
    kw = dict(min_points=20, min_votes=20, min_length=1.0) if method == "msis_hough" else {}
    (ln,) = extract_lines(bb, rr, method=method, **kw)
    assert ln.rho == pytest.approx(3.0, abs=1e-9) and ln.theta == pytest.approx(0.2, abs=1e-9)


# ---- 3. bad input and parameters: one line, naming the argument ----------------------------

@pytest.mark.parametrize("kw, match", [
    (dict(bearings=["a"] * 80), "bearings must be numeric"),
    (dict(ranges=-wall()[1]), "ranges must be >= 0"),
    (dict(intensities=np.full(80, 1e300)), "MAX_INTENSITY"),
    (dict(intensities=-np.ones(80)), "intensities"),
    (dict(bearings=FAN + 1e5), "bearings beyond"),
    (dict(xy=np.zeros((80, 2))), "xy is not the points"),
])
def test_bad_input_is_a_one_line_data_error_naming_it(kw, match):
    b, r = wall()
    args = dict(bearings=b, ranges=r, intensities=None) | kw
    with pytest.raises(DataError, match=match) as exc:
        extract_lines(**args)
    assert_one_line(exc.value)


@pytest.mark.parametrize("method, kw, name", [
    ("split_merge", dict(min_points=1), "min_points"),
    ("split_merge", dict(max_gap=float("nan")), "max_gap"),
    ("split_merge", dict(sigma_rho=0.0), "sigma_rho"),
    ("split_merge", dict(max_range=-1.0), "max_range"),
    ("split_merge", dict(split_threshold=-0.1), "split_threshold"),
    ("split_merge", dict(smooth_window=2.5), "smooth_window"),
    ("incremental", dict(max_outliers=-1), "max_outliers"),
    ("hough", dict(beta_max=2.0), "beta_max"),
    ("hough", dict(theta_res=0.0), "theta_res"),
    ("hough", dict(min_votes=float("inf")), "min_votes"),
    ("msis_hough", dict(max_range=float("inf")), "max_range"),
    ("split_merge", dict(no_such_param=1), "no_such_param"),
])
def test_bad_parameters_are_a_config_error_naming_them(method, kw, name):
    b, r = wall()
    with pytest.raises(ConfigError, match=name) as exc:
        extract_lines(b, r, method=method, **kw)
    assert_one_line(exc.value)


def test_extract_points_refuses_a_corrupt_image_or_axes():
    img = np.zeros((4, 5), np.float64)
    b, r = np.linspace(-0.1, 0.1, 4), np.linspace(0.5, 2.5, 5)
    with pytest.raises(DataError, match="does not match"):
        extract_points(img[:, :4], b, r)
    with pytest.raises(DataError, match="increase"):
        extract_points(img, b, r[::-1])
    with pytest.raises(DataError, match="finite"):
        extract_points(img, b, np.append(r[:-1], np.nan))
    with pytest.raises(DataError, match="MAX_INTENSITY"):
        extract_points(img + 1e300, b, r)
    with pytest.raises(DataError, match="numeric"):
        extract_points(img.astype(object), b, r)
    with pytest.raises(ConfigError, match="threshold"):
        extract_points(img, b, r, threshold=float("nan"))
    # NaN / inf pixels stay "no return" (documented), not an error
    assert len(extract_points(np.full((4, 5), np.nan), b, r)) == 0


# ---- 4. property-based: clean error, or finite lines with PD covariances ------------------

SPECIAL = st.sampled_from([np.nan, np.inf, -np.inf, -1.0, 0.0, 1e-300, 1e7, 1e300])


@st.composite
def scans(draw):
    """A scan of up to 150 points: a noisy wall, clutter or one range, and a few corrupt values."""
    n = draw(st.sampled_from([0, 1, 2, 5, 30, 80, 150]))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)
    fov = draw(st.sampled_from([1.2, 2 * np.pi]))
    b = np.sort(rng.uniform(-fov / 2, fov / 2, n))
    if draw(st.booleans()):
        b = np.repeat(b[: n // 3], 3)[:n] if n >= 3 else b  # peak regions: several points a beam
    n = b.size
    kind = draw(st.sampled_from(["walls", "walls", "clutter", "constant"]))
    if kind == "walls":
        rho, theta = draw(st.floats(0.5, 40)), draw(st.floats(-0.8, 0.8)) * (1.0 if fov < 2 else 4.0)
        c = np.cos(b - theta)
        r = np.where(c > 0.2, rho / np.maximum(c, 0.2), rng.uniform(0.5, 40, n)) + rng.normal(0, 0.01, n)
    elif kind == "clutter":
        r = rng.uniform(0.0, 60.0, n)
    else:
        r = np.full(n, draw(st.floats(0.0, 50.0)))
    w = None
    if draw(st.booleans()):
        w = rng.uniform(0.0, 2.0, n) * draw(st.sampled_from([1.0, 1e-300, 1e6]))
    for _ in range(draw(st.integers(0, 3)) if n else 0):  # corrupt a few values
        where = draw(st.sampled_from(["b", "r", "w"]))
        i = draw(st.integers(0, n - 1))
        v = draw(SPECIAL)
        if where == "b":
            b = b.copy()
            b[i] = v
        elif where == "r":
            r[i] = v
        elif w is not None:
            w[i] = v
    return b, np.abs(r) if kind != "walls" else r, w


def check_lines(lines):
    assert isinstance(lines, list)
    for ln in lines:
        assert isinstance(ln, ExtractedLine)
        s = ln.segment
        assert np.all(np.isfinite([s.rho, s.theta, s.length, s.d, ln.residual])) and s.rho >= 0
        assert ln.cov.shape == (2, 2) and np.all(np.isfinite(ln.cov))
        assert np.allclose(ln.cov, ln.cov.T) and np.linalg.eigvalsh(ln.cov)[0] > 0


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scans(), st.sampled_from(METHODS), st.sampled_from(["constant", "fit"]))
def test_property_extractors_give_a_clean_error_or_finite_lines(scan, method, covariance):
    b, r, w = scan
    kw = dict(covariance=covariance) if method != "msis_hough" else dict(min_points=8, min_votes=8, min_length=0.5)
    if method == "msis_hough" and w is not None:
        w = None if covariance == "fit" else w  # half the cases: the refusal of weights
    try:
        lines = extract_lines(b, r, w, method=method, **kw)
    except (ValueError, LinegraphError) as exc:
        assert isinstance(exc, LinegraphError), repr(exc)  # every refusal is linegraph's own
        assert_one_line(exc)
        return
    check_lines(lines)


ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(0.0, 30.0),
                      st.sampled_from([0.0, 1.0, 3.0]))


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 60).flatmap(lambda n: st.tuples(
           arrays(float, n, elements=ANY_FLOAT), arrays(float, n, elements=ANY_FLOAT),
           st.one_of(st.none(), arrays(float, n, elements=ANY_FLOAT)))),
       st.sampled_from(METHODS), st.integers(2, 12))
def test_property_arbitrary_arrays_give_a_clean_error_or_finite_lines(arrays_, method, min_points):
    b, r, w = arrays_
    kw = dict(min_points=min_points) | (dict(min_votes=2) if method == "msis_hough" else {})
    try:
        lines = extract_lines(b, r, w, method=method, **kw)
    except LinegraphError as exc:
        assert_one_line(exc)
        return
    check_lines(lines)


def test_split_merge_with_fewer_beams_than_its_smoothing_window():
    # three beams, window 3: np.convolve(mode="same") padded the two gaps to three (a crash)
    check_lines(extract_lines([0.0, 0.1, 0.2], [2.0, 2.0, 2.0], min_points=2))
    (ln,) = extract_lines(*wall(np.linspace(-0.1, 0.1, 3)), min_points=2, min_length=0.0)
    assert ln.rho == pytest.approx(3.0)
