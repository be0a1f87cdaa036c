"""The event and estimate constructors (linegraph.stream) as a boundary: valid
values construct unchanged, non-finite / mis-shaped / absurd ones raise a one-line DataError
naming the field -- property-based over random arrays, plus one regression per failure class."""

import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from linegraph import limits
from linegraph.errors import DataError
from linegraph.geometry import Segment
from linegraph.stream import (
    Control, Estimate, Heading, Landmark, LineObservation, LineScan, check_line_covariance,
)

NUMPY_REPR = re.compile(r"np\.float|array\(|\n")
SEG = Segment(3.0, 0.2, 2.0, 0.0)
R_OK = np.diag([0.03 ** 2, np.deg2rad(1.0) ** 2])


def refused(make, field: str) -> str:
    """The message of the DataError ``make()`` raises; it names ``field`` on one line."""
    with pytest.raises(DataError) as exc:
        make()
    msg = str(exc.value)
    assert field in msg and not NUMPY_REPR.search(msg), msg
    return msg


# ---- property-based: valid values construct unchanged, corrupt ones are refused --------------

finite = st.floats(-1e3, 1e3)
BAD = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300])


def spd(n):
    """Symmetric positive definite n x n with standard deviations within the limits."""
    return arrays(float, (n, n), elements=st.floats(-0.3, 0.3)).map(lambda L: L @ L.T + 1e-3 * np.eye(n))


@st.composite
def controls(draw):
    t = draw(st.floats(-1e9, 1e9))
    dt = draw(st.floats(0.0, limits.MAX_CONTROL_DT))
    u = draw(arrays(float, 3, elements=st.floats(-limits.MAX_SPEED, limits.MAX_SPEED)))
    u[2] = draw(st.floats(-limits.MAX_YAW_RATE, limits.MAX_YAW_RATE))
    return t, dt, u, draw(spd(3))


@settings(max_examples=50, deadline=None)
@given(controls(), st.sampled_from(["t", "dt", "u", "Q", "none"]), BAD, st.integers(0, 8))
def test_property_control(args, field, bad, i):
    t, dt, u, Q = args
    if field == "none":
        c = Control(t, dt, u, Q)
        assert c.t == t and c.u is u and c.Q is Q  # stored as given
        return
    if field in ("t", "dt"):
        t, dt = (bad, dt) if field == "t" else (t, bad)
    elif field == "u":
        u = u.copy()
        u[i % 3] = bad
    else:
        Q = Q.copy()
        Q[i // 3, i % 3] = Q[i % 3, i // 3] = bad
    refused(lambda: Control(t, dt, u, Q), field)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e9, 1e9), st.floats(-10, 10), st.floats(limits.SIGMA_MIN, np.pi),
       st.sampled_from(["t", "psi", "sigma", "none"]), st.one_of(BAD, st.sampled_from([0.0, -1.0, 1e-9, 4.0])))
def test_property_heading(t, psi, sigma, field, bad):
    if field == "none":
        assert Heading(t, psi, sigma).sigma == sigma
        return
    if field == "t" or field == "psi":
        if abs(bad) <= 10 or (field == "t" and abs(bad) <= 1e9):
            return  # a plausible value
    kw = dict(t=t, psi=psi, sigma=sigma) | {field: bad}
    refused(lambda: Heading(**kw), field)


@settings(max_examples=50, deadline=None)
@given(arrays(float, 2, elements=st.floats(0.0, 100.0)), spd(2), st.sampled_from(["z", "R", "none"]),
       BAD, st.integers(0, 3))
def test_property_line_observation(z, R, field, bad, i):
    if field == "none":
        obs = LineObservation(z, R, SEG)
        assert obs.z is z and LineScan(1.0, (obs,)).lines == (obs,)
        return
    if field == "z":
        z = z.copy()
        z[i % 2] = bad
    else:
        R = R.copy()
        R[i // 2, i % 2] = R[i % 2, i // 2] = bad
    refused(lambda: LineObservation(z, R, SEG), field)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 5), st.sampled_from(["times", "poses", "pose_cov", "landmark", "none"]), BAD)
def test_property_estimate(k, field, bad):
    times = np.arange(k + 1, dtype=float)
    poses = np.column_stack([times, -times, 0.1 * times])
    cov = np.eye(3) * 1e-2
    lms = [Landmark(0, np.array([5.0, 0.3]), np.eye(2) * 1e-3, np.zeros((2, 2)))]
    if field == "none":
        est = Estimate(times, poses, cov, lms)
        assert est.poses is poses and np.array_equal(est.pose, poses[-1]) and len(est.landmarks) == 1
        return
    if field == "landmark":
        refused(lambda: Landmark(1, np.array([bad, 0.3]), np.eye(2), np.zeros((2, 2))), "line")
        return
    target = {"times": times, "poses": poses, "pose_cov": cov}[field]
    target.flat[k % target.size] = bad
    msg = refused(lambda: Estimate(times, poses, cov, lms), "pose" if field == "poses" else field)
    if field == "poses":  # names the first bad keyframe
        assert f"keyframe {(k % poses.size) // 3}" in msg


# ---- regressions, one per class of failure at this boundary ------------------------------

def test_absurd_values_that_parse_are_refused_not_accepted():
    # a huge DVL value (it reached the odometry and overflowed it), an absurd yaw rate, a
    # control held for a day, a nanosecond timestamp
    refused(lambda: Control(0.0, 0.1, np.array([1e6, 0.0, 0.0]), np.eye(3) * 1e-2), "u[0]")
    refused(lambda: Control(0.0, 0.1, np.array([0.0, 0.0, 50.0]), np.eye(3) * 1e-2), "u[2]")
    refused(lambda: Control(0.0, 86400.0, np.zeros(3), np.eye(3) * 1e-2), "dt")
    refused(lambda: Heading(1.7e18, 0.0, 0.01), "t")
    refused(lambda: Control(0.0, 0.1, np.zeros(3), np.diag([1e6, 1.0, 1.0])), "v_x")


def test_over_confident_line_covariances_are_refused():
    # line covariances x 1e-12 made the EKF end kilometres away; the marina's floors
    # (0.4 m, 1.8 deg) scaled so are refused where they enter
    R = np.diag([0.4 ** 2, np.deg2rad(1.8) ** 2])
    LineObservation(np.array([5.0, 0.1]), R, SEG)
    msg = refused(lambda: LineObservation(np.array([5.0, 0.1]), R * 1e-12, SEG), "R")
    assert "over-confident" in msg
    assert "condition number" in refused(lambda: check_line_covariance([[1.0, 0.9999999999], [0.9999999999, 1.0]]),
                                         "R")
    refused(lambda: check_line_covariance([[1e-2, 1e-3], [0.0, 1e-2]]), "symmetric")
    refused(lambda: check_line_covariance(np.diag([1e8, 1e-3])), "rho")


def test_a_nan_heading_is_a_clear_error_not_an_svd_failure():
    # it used to surface deep in a filter as "SVD did not converge"
    refused(lambda: Heading(10.0, float("nan"), 0.01), "psi")


def test_messages_name_the_field_and_print_no_numpy_reprs():
    # the old messages printed whole arrays ("non-finite value in array([...])", over lines)
    refused(lambda: Control(np.float64(1.0), 0.1, np.array([np.nan, 0, 0]), np.eye(3)), "u")
    refused(lambda: LineObservation(np.array([1.0, 0.0]), [[1e-2, 2e-2], [2e-2, 1e-2]], SEG), "semi-definite")
    refused(lambda: LineObservation(np.array([1.0, 0.0, 2.0]), R_OK, SEG), "shape")
    refused(lambda: LineObservation(np.array([1.0, 0.0]), R_OK, (1.0, 0.0)), "segment")
    refused(lambda: LineScan(2.0, ([1.0, 0.0],)), "lines[0]")
    refused(lambda: LineScan(2.0, (o for o in ())), "lines must be a tuple")
    refused(lambda: Control("soon", 0.1, np.zeros(3), np.eye(3)), "t must be a number")


def test_a_diverged_estimate_is_refused_naming_its_keyframe():
    poses = np.zeros((4, 3))
    poses[2, 0] = np.nan
    assert "keyframe 2 (t=2)" in refused(lambda: Estimate(np.arange(4.0), poses, np.eye(3)), "pose")
    poses[2, 0] = 3e7  # kilometres are fine, 30 000 km is not a position in a local frame
    refused(lambda: Estimate(np.arange(4.0), poses, np.eye(3)), "keyframe 2")
    refused(lambda: Estimate(np.arange(3.0), np.zeros((4, 3)), np.eye(3)), "shape")
