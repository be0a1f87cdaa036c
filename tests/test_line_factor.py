"""The line observation model (linegraph.line_model) and its GTSAM factor: residuals,
configurations, g(z) and its inverse, Jacobians."""

import gtsam
import numpy as np
import pytest

from linegraph.factors import HeadingFactor, LineFactor, line_noise_model
from linegraph.geometry import Line, line_distance, wrap_angle
from linegraph.line_model import configuration, expected, linearise, to_vehicle, to_world


@pytest.fixture
def rng():
    """A fresh generator per test: its inputs do not depend on which tests ran before."""
    return np.random.default_rng(42)


def random_case(rng, cut: bool | None = None):
    """A pose and a true map line (canonical), optionally forcing whether it separates
    the origin from the vehicle."""
    while True:
        pose = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-np.pi, np.pi)])
        lm = np.array([rng.uniform(0.2, 15), rng.uniform(-np.pi, np.pi)])
        z = expected(pose, lm)
        rho_p = lm[0] - pose[0] * np.cos(lm[1]) - pose[1] * np.sin(lm[1])
        if abs(rho_p) < 0.05 or z[0] < 0.05:
            continue
        if cut is None or (rho_p < 0) == cut:
            return pose, lm, z


@pytest.mark.parametrize("cut", [False, True])
@pytest.mark.parametrize("flip_landmark", [False, True])
def test_residual_zero_at_truth(cut, flip_landmark, rng):
    for _ in range(200):
        pose, lm, z = random_case(rng, cut)
        if flip_landmark:
            lm = np.array([-lm[0], lm[1] + np.pi])
        e, _, _ = linearise(pose, lm, z)
        assert np.max(np.abs(e)) < 1e-9
        assert configuration(pose, lm, z) == (4 if cut else 1)


def test_residual_zero_for_the_other_form_of_the_measurement(rng):
    pose, lm, z = random_case(rng)
    e, _, _ = linearise(pose, lm, [-z[0], z[1] + np.pi])
    assert np.max(np.abs(e)) < 1e-9


def _local_numeric(pose, lm, z, eps=1e-6):
    """Central differences on the manifold: Pose2 retract for the pose, + for the landmark."""
    P = gtsam.Pose2(*pose)
    Hp = np.zeros((2, 3)); Hl = np.zeros((2, 2))
    for i in range(3):
        d = np.zeros(3); d[i] = eps
        pp, pm = P.retract(d), P.retract(-d)
        ep = linearise([pp.x(), pp.y(), pp.theta()], lm, z)[0]
        em = linearise([pm.x(), pm.y(), pm.theta()], lm, z)[0]
        diff = ep - em; diff[1] = wrap_angle(diff[1])
        Hp[:, i] = diff / (2 * eps)
    for i in range(2):
        d = np.zeros(2); d[i] = eps
        diff = linearise(pose, lm + d, z)[0] - linearise(pose, lm - d, z)[0]
        diff[1] = wrap_angle(diff[1])
        Hl[:, i] = diff / (2 * eps)
    return Hp, Hl


def test_jacobians_match_numerical_on_manifold(rng):
    for k in range(300):
        pose, lm, z = random_case(rng, cut=bool(k % 2))
        # away from truth too: a perturbed pose and landmark
        pose = pose + rng.normal(0, [0.3, 0.3, 0.1])
        lm = lm + rng.normal(0, [0.3, 0.1])
        _, Hp, Hl = linearise(pose, lm, z)
        Hp_n, Hl_n = _local_numeric(pose, lm, z)
        assert np.max(np.abs(Hp - Hp_n)) < 1e-6
        assert np.max(np.abs(Hl - Hl_n)) < 1e-6


def test_world_coordinate_jacobian(rng):
    pose, lm, z = random_case(rng)
    _, Hp, _ = linearise(pose, lm, z, pose_coords="world")
    eps = 1e-6
    for i in range(3):
        d = np.zeros(3); d[i] = eps
        diff = linearise(pose + d, lm, z)[0] - linearise(pose - d, lm, z)[0]
        assert np.allclose(diff / (2 * eps), Hp[:, i], atol=1e-6)
    with pytest.raises(ValueError):
        linearise(pose, lm, z, pose_coords="body")


@pytest.mark.parametrize("where", ["vehicle", "origin"])
def test_no_jump_when_line_passes_near_vehicle_or_origin(where, rng):
    """Cases 2 and 3: the canonical measured and predicted lines sit on different sides.
    The residual must stay of the order of the error; the single model jumps."""
    worst_full, worst_single = 0.0, 0.0
    for _ in range(300):
        pose = np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)])
        theta_w = rng.uniform(-np.pi, np.pi)
        n = np.array([np.cos(theta_w), np.sin(theta_w)])
        offset = rng.uniform(-0.02, 0.02)
        # the line passes within 2 cm of the vehicle or of the origin
        rho_w = (pose[:2] @ n + offset) if where == "vehicle" else offset
        lm_true = np.array([rho_w, theta_w])
        z = expected(pose, lm_true)
        err = rng.normal(0, [0.03, 0.01])
        lm_est = lm_true + err
        e, _, _ = linearise(pose, lm_est, z)
        worst_full = max(worst_full, np.max(np.abs(e)))
        es, _, _ = linearise(pose, lm_est if lm_est[0] >= 0 else [-lm_est[0], lm_est[1] + np.pi], z, model="single")
        worst_single = max(worst_single, np.max(np.abs(es)))
    # |error| < ~4 sigma of the perturbation times the lever arm, never a flip of pi or 2 rho
    assert worst_full < 0.5
    assert worst_single > 1.0


def _values(pose, lm):
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(*pose))
    v.insert(1, np.asarray(lm, float))
    return v


def test_line_factor_error_equals_residual(rng):
    R = np.diag([0.05 ** 2, np.deg2rad(2) ** 2])
    for _ in range(50):
        pose, lm, z = random_case(rng)
        lm_est = lm + rng.normal(0, [0.2, 0.05])
        f = LineFactor(0, 1, z, line_noise_model(R))
        v = _values(pose, lm_est)
        e, Hp, Hl = linearise(pose, lm_est, z)
        unwhitened = f.unwhitenedError(v)
        assert np.allclose(unwhitened, e, atol=1e-12)
        assert f.error(v) == pytest.approx(0.5 * e @ np.linalg.solve(R, e), rel=1e-9)
        lin = f.linearize(v)
        A, b = lin.jacobian()
        W = np.linalg.cholesky(np.linalg.inv(R)).T  # whitening: W^T W = R^-1
        assert np.allclose(A, W @ np.hstack([Hp, Hl]), atol=1e-8) or np.allclose(A, -W @ np.hstack([Hp, Hl]), atol=1e-8)


@pytest.mark.parametrize("robust", ["huber", "cauchy"])
def test_robust_noise_models(robust, rng):
    pose, lm, z = random_case(rng)
    R = np.diag([0.05 ** 2, np.deg2rad(2) ** 2])
    f = LineFactor(0, 1, z, line_noise_model(R, robust=robust))
    v = _values(pose, lm + np.array([2.0, 0.0]))  # a gross outlier
    plain = LineFactor(0, 1, z, line_noise_model(R)).error(v)
    assert 0 < f.error(v) < plain
    f.linearize(v)  # must not crash


def test_bad_inputs_raise_clear_errors():
    R = np.diag([0.05 ** 2, 1e-3])
    with pytest.raises(ValueError):
        LineFactor(0, 1, [np.nan, 0.0], line_noise_model(R))
    with pytest.raises(ValueError):
        line_noise_model(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        line_noise_model(np.diag([1.0, np.inf]))
    with pytest.raises(ValueError):
        line_noise_model(R, robust="tukeyish")
    with pytest.raises(ValueError):
        HeadingFactor(0, 0.1, 0.0)


def test_heading_factor_wraps():
    f = HeadingFactor(0, np.pi - 0.01, 0.02)
    v = gtsam.Values(); v.insert(0, gtsam.Pose2(0, 0, -np.pi + 0.01))
    assert f.unwhitenedError(v)[2] == pytest.approx(0.02, abs=1e-12)


def test_heading_factor_weighs_the_angle_only():
    """The C++ prior with zero precision on x, y is the heading factor: error
    0.5 (dpsi / sigma)^2 wherever the pose is, Jacobian [0, 0, 1] / sigma."""
    f = HeadingFactor(0, 0.3, 0.02)
    for x, y in [(0.0, 0.0), (1234.5, -678.0)]:
        v = gtsam.Values(); v.insert(0, gtsam.Pose2(x, y, 0.3 + 0.01))
        assert f.error(v) == pytest.approx(0.5 * (0.01 / 0.02) ** 2, rel=1e-9)
        A, b = f.linearize(v).jacobian()
        np.testing.assert_allclose(A[np.abs(A).sum(axis=1) > 0], [[0.0, 0.0, 1 / 0.02]], atol=1e-9)


def test_optimisation_pulls_perturbed_landmark_back():
    true_lm = np.array([4.0, 0.3])
    poses = [np.array([0.5 * k, 0.2 * k, 0.05 * k]) for k in range(5)]
    g = gtsam.NonlinearFactorGraph()
    v = gtsam.Values()
    R = np.diag([0.01 ** 2, np.deg2rad(0.5) ** 2])
    for k, p in enumerate(poses):
        g.add(gtsam.PriorFactorPose2(k, gtsam.Pose2(*p), gtsam.noiseModel.Isotropic.Sigma(3, 1e-4)))
        v.insert(k, gtsam.Pose2(*p))
        g.add(LineFactor(k, 100, expected(p, true_lm), line_noise_model(R)))
    v.insert(100, true_lm + np.array([0.5, 0.2]))
    res = gtsam.LevenbergMarquardtOptimizer(g, v).optimize()
    est = res.atVector(100)
    assert np.allclose(est, true_lm, atol=1e-6)


def test_g_then_residual_zero(rng):
    """A landmark initialised with g(z) explains the measurement exactly."""
    for _ in range(100):
        pose, lm, z = random_case(rng)
        m, _, _ = to_world(pose, z)
        assert np.max(np.abs(linearise(pose, m, z)[0])) < 1e-9


def test_to_world_and_to_vehicle_are_inverse_and_consistent_with_points(rng):
    for _ in range(100):
        pose = rng.uniform(-5, 5, 3)
        z = np.array([rng.uniform(0.1, 8), rng.uniform(-np.pi, np.pi)])
        m, _, _ = to_world(pose, z)
        assert m[0] >= 0
        back, _, _ = to_vehicle(pose, m)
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


def test_to_world_jacobians(rng):
    for _ in range(50):
        pose = rng.uniform(-5, 5, 3)
        z = np.array([rng.uniform(0.1, 8), rng.uniform(-np.pi, np.pi)])
        _, Gx, Gz = to_world(pose, z)
        m0 = to_world(pose, z)[0]
        # compare in the same (non-flipping) branch: evaluate near z, keep sign of m0
        def fx(p):
            m = to_world(p, z)[0]
            return m
        def fz(zz):
            return to_world(pose, zz)[0]
        if m0[0] > 1e-3:
            assert np.allclose(_num_jac(fx, pose), Gx, atol=1e-6)
            assert np.allclose(_num_jac(fz, z), Gz, atol=1e-6)
