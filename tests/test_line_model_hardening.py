"""The line model and the GTSAM factors as a boundary: finite inputs give finite
results of the documented shapes, non-finite or absurd ones a one-line DataError naming the
input -- never NaN, never an infinite factor error that LM or iSAM2 would accept -- and GTSAM
passes the callbacks' DataError out unchanged."""

import re

import gtsam
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from linegraph.errors import DataError
from linegraph.factors import HeadingFactor, LineFactor, OdometryPreintegrator, line_noise_model
from linegraph.factors.gtsam_factors import ScaledOdometryFactor
from linegraph.line_model import expected, linearise, residual, to_vehicle, to_world

NUMPY_REPR = re.compile(r"np\.float|array\(|\n")
R_OK = np.diag([0.05 ** 2, np.deg2rad(2.0) ** 2])


def refused(make, field: str, error=DataError) -> str:
    with pytest.raises(error) as exc:
        make()
    msg = str(exc.value)
    assert field in msg and not NUMPY_REPR.search(msg), msg
    return msg


# ---- property-based -------------------------------------------------------------------------

SHAPES = st.sampled_from([(), (3,), (2, 4)])


def batch(shape, n, lo, hi):
    return arrays(float, shape + (n,), elements=st.floats(lo, hi))


@settings(max_examples=50, deadline=None)
@given(SHAPES.flatmap(lambda s: st.tuples(st.just(s), batch(s, 3, -1e3, 1e3), batch(s, 2, -1e3, 1e3),
                                          batch(s, 2, -1e3, 1e3))),
       st.sampled_from(["local", "world"]), st.sampled_from(["full", "single"]))
def test_property_finite_inputs_give_finite_results_of_the_documented_shapes(case, pose_coords, model):
    shape, pose, lm, z = case
    e, Hp, Hl = linearise(pose, lm, z, pose_coords=pose_coords, model=model)
    assert e.shape == shape + (2,) and Hp.shape == shape + (2, 3) and Hl.shape == shape + (2, 2)
    assert np.all(np.isfinite(e)) and np.all(np.isfinite(Hp)) and np.all(np.isfinite(Hl))
    np.testing.assert_array_equal(residual(pose, lm, z, model=model), e)
    for fn, arg in ((to_vehicle, lm), (to_world, z)):
        out, J1, J2 = fn(pose, arg)
        assert out.shape == shape + (2,) and J1.shape == shape + (2, 3) and J2.shape == shape + (2, 2)
        assert np.all(np.isfinite(out)) and np.all(np.isfinite(J1)) and np.all(np.isfinite(J2))
    # the residual is zero at the measurement a perfect sensor would report
    np.testing.assert_allclose(residual(pose, lm, expected(pose, lm)), 0.0, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(SHAPES, st.sampled_from(["pose", "landmark", "measured"]), st.integers(0, 2),
       st.sampled_from([np.nan, np.inf, -np.inf]), st.sampled_from([residual, linearise]))
def test_property_non_finite_inputs_are_a_data_error_naming_them(shape, which, i, bad, fn):
    args = dict(pose=np.ones(shape + (3,)), landmark=np.full(shape + (2,), 4.0), measured=np.full(shape + (2,), 3.0))
    a = args[which]
    a[..., i % a.shape[-1]] = bad
    with np.errstate(invalid="ignore"):
        refused(lambda: fn(args["pose"], args["landmark"], args["measured"]), which)


# ---- regressions ----------------------------------------------------------------------------

def test_line_residual_refuses_a_nan_pose_instead_of_returning_nan():
    refused(lambda: residual((np.nan, 0.0, 0.0), (4.0, 0.1), (3.0, 0.1)), "pose")
    refused(lambda: to_world((0.0, 0.0, 0.0), (np.nan, 0.1)), "line")
    refused(lambda: to_vehicle((0.0, 0.0, 0.0), (1e300, 0.1)), "beyond")
    refused(lambda: residual((0.0, 0.0), (4.0, 0.1), (3.0, 0.1)), "pose")
    refused(lambda: residual("here", (4.0, 0.1), (3.0, 0.1)), "pose")


def _values(pose, lm):
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(*pose))
    v.insert(1, np.asarray(lm, dtype=float))
    return v


@pytest.mark.parametrize("pose, lm, field", [
    ((0.0, 0.0, 0.0), (1e300, 0.2), "beyond"),      # an absurd landmark: the error was inf
    ((0.0, 0.0, 0.0), (np.nan, 0.2), "landmark"),
    ((np.nan, 0.0, 0.0), (3.0, 0.2), "pose"),
    ((0.0, 0.0, np.inf), (3.0, 0.2), "pose"),
    ((1e300, 0.0, 0.0), (1e300, 0.0), "pose"),       # cancels in the residual, not in the Jacobian
])
def test_line_factor_raises_instead_of_returning_an_infinite_error(pose, lm, field):
    f = LineFactor(0, 1, [3.0, 0.2], line_noise_model(R_OK))
    v = _values(pose, lm)
    with np.errstate(invalid="ignore"):
        refused(lambda: f.error(v), field)
        refused(lambda: f.linearize(v), field)


def test_lm_and_isam2_pass_the_callbacks_data_error_out():
    g = gtsam.NonlinearFactorGraph()
    g.add(gtsam.PriorFactorPose2(0, gtsam.Pose2(0, 0, 0), gtsam.noiseModel.Isotropic.Sigma(3, 0.1)))
    g.add(LineFactor(0, 1, [3.0, 0.2], line_noise_model(R_OK)))
    v = _values((0.0, 0.0, 0.0), (1e300, 0.2))
    refused(lambda: gtsam.LevenbergMarquardtOptimizer(g, v).optimize(), "beyond")
    refused(lambda: gtsam.ISAM2().update(g, v), "beyond")
    good = _values((0.0, 0.0, 0.0), (3.0, 0.25))  # the same graph solves from sane values
    est = gtsam.LevenbergMarquardtOptimizer(g, good).optimize()
    assert est.atVector(1)[0] == pytest.approx(3.0, abs=1e-6)


def test_absurd_sigmas_and_measurements_are_refused_at_construction():
    refused(lambda: line_noise_model(R_OK * 1e-12), "over-confident")
    refused(lambda: line_noise_model(np.diag([1e10, 1e-3])), "ceiling")
    refused(lambda: line_noise_model(np.diag([1.0, np.inf])), "non-finite")
    refused(lambda: LineFactor(0, 1, [3.0, 0.2], gtsam.noiseModel.Isotropic.Sigma(2, 1e-300)), "noise model")
    refused(lambda: LineFactor(0, 1, [3.0, 0.2], gtsam.noiseModel.Isotropic.Sigma(3, 0.1)), "2-dimensional")
    refused(lambda: LineFactor(0, 1, [np.nan, 0.2], line_noise_model(R_OK)), "measured")
    refused(lambda: LineFactor(0, 1, [1e6, 0.2], line_noise_model(R_OK)), "measured")
    refused(lambda: line_noise_model(R_OK, robust="huber", robust_k=float("nan")), "robust_k")
    refused(lambda: HeadingFactor(0, 0.1, 1e-300), "sigma")
    refused(lambda: HeadingFactor(0, np.nan, 0.01), "psi")


def test_heading_error_is_not_finite_at_a_non_finite_angle_and_scaled_odometry_refuses():
    # the heading factor is GTSAM's own (no callback to raise from): its error is NaN there,
    # which the backends' diagnosis names (test_backends_numerics)
    h = HeadingFactor(0, 0.1, 0.01)
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(0.0, 0.0, np.nan))
    assert not np.isfinite(h.error(v))
    pre = OdometryPreintegrator()
    pre.add([0.5, 0.0, 0.1], 1.0, np.eye(3) * 1e-3)
    f = ScaledOdometryFactor(0, 1, 2, pre)
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(0, 0, 0))
    v.insert(1, gtsam.Pose2(0.5, 0, 0.1))
    v.insert(2, np.array([np.nan]))
    refused(lambda: f.error(v), "scale")


def test_odometry_refuses_samples_that_would_overflow_it():
    pre = OdometryPreintegrator()
    refused(lambda: pre.add([1e300, 0.0, 0.0], 0.1, np.eye(3)), "control u")
    refused(lambda: pre.add([0.5, 0.0, 0.0], 1e9, np.eye(3)), "T")
    refused(lambda: pre.add([0.5, 0.0], 0.1, np.eye(3)), "shape (2,)")
    refused(lambda: pre.add([0.5, 0.0, 0.0], 0.1, np.eye(2)), "Q")
    assert pre.samples == 0 and np.all(pre.delta == 0)
