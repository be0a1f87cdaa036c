import gtsam
import numpy as np
import pytest

from linegraph.errors import DataError
from linegraph.factors import OdometryPreintegrator, body_increment, motion_model, odometry_factor
from linegraph.geometry import compose, wrap_angle


@pytest.fixture
def rng():
    """A fresh generator per test: its inputs do not depend on which tests ran before."""
    return np.random.default_rng(3)


def euler(pose, u, T, n=20000):
    p = np.array(pose, float)
    h = T / n
    for _ in range(n):
        c, s = np.cos(p[2]), np.sin(p[2])
        p = p + h * np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])
    return p


@pytest.mark.parametrize("omega", [0.0, 1e-9, 1e-4, 0.3, -1.2])
def test_arc_model_matches_fine_integration(omega):
    pose = np.array([1.0, -2.0, 0.7])
    u = np.array([0.5, -0.1, omega])
    new, _, _ = motion_model(pose, u, 2.0)
    ref = euler(pose, u, 2.0)
    assert np.allclose(new[:2], ref[:2], atol=1e-4)
    assert wrap_angle(new[2] - ref[2]) == pytest.approx(0, abs=1e-9)


def test_arc_model_jacobians(rng):
    for _ in range(30):
        pose = rng.uniform(-3, 3, 3)
        u = rng.uniform(-1, 1, 3) * [1, 0.3, 0.5]
        if rng.random() < 0.3:
            u[2] = 1e-8
        _, Fx, Fu = motion_model(pose, u, 0.7)
        eps = 1e-6
        for i in range(3):
            d = np.zeros(3); d[i] = eps
            num = (motion_model(pose + d, u, 0.7)[0] - motion_model(pose - d, u, 0.7)[0]) / (2 * eps)
            assert np.allclose(num, Fx[:, i], atol=1e-6)
            num = (motion_model(pose, u + d, 0.7)[0] - motion_model(pose, u - d, 0.7)[0]) / (2 * eps)
            assert np.allclose(num, Fu[:, i], atol=1e-5)


def test_preintegration_composes_to_sequential_motion(rng):
    pre = OdometryPreintegrator()
    pose = np.array([2.0, 1.0, 0.4])
    p = pose.copy()
    Q = np.diag([0.01, 0.01, 0.001])
    for _ in range(25):
        u = rng.uniform(-0.5, 0.5, 3)
        pre.add(u, 0.1, Q)
        p = motion_model(p, u, 0.1)[0]
    assert np.allclose(compose(pose, pre.delta)[:2], p[:2], atol=1e-12)
    C = pre.local_covariance()
    assert np.allclose(C, C.T) and np.all(np.linalg.eigvalsh(C) > 0)


def test_preintegrated_covariance_matches_monte_carlo(rng):
    u = np.array([0.5, 0.0, 0.2])
    Q = np.diag([0.05, 0.02, 0.01]) ** 2
    pre = OdometryPreintegrator()
    for _ in range(10):
        pre.add(u, 0.2, Q)
    samples = []
    for _ in range(4000):
        p = np.zeros(3)
        for _ in range(10):
            p = motion_model(p, u + rng.multivariate_normal(np.zeros(3), Q), 0.2)[0]
        # local coordinates of the sample w.r.t. the mean: Logmap(mean^-1 sample)
        samples.append(gtsam.Pose2.Logmap(gtsam.Pose2(*pre.delta).between(gtsam.Pose2(*p))))
    emp = np.cov(np.array(samples).T)
    assert np.allclose(emp, pre.local_covariance(), rtol=0.15, atol=2e-5)


def test_bad_control_raises():
    pre = OdometryPreintegrator()
    with pytest.raises(DataError):
        pre.add([np.nan, 0, 0], 0.1, np.eye(3))
    with pytest.raises(DataError):
        pre.add([0, 0, 0], -0.1, np.eye(3))
    with pytest.raises(DataError):
        pre.add([0, 0, 0], 0.1, np.eye(2))


def test_odometry_factor_zero_at_truth():
    pre = OdometryPreintegrator()
    pre.add([0.5, 0.1, 0.3], 1.0, np.diag([1e-3, 1e-3, 1e-4]))
    f = odometry_factor(0, 1, pre)
    v = gtsam.Values()
    a = np.array([1.0, 2.0, 0.5])
    v.insert(0, gtsam.Pose2(*a)); v.insert(1, gtsam.Pose2(*compose(a, pre.delta)))
    assert f.error(v) < 1e-18
    assert body_increment([0.5, 0.1, 0.3], 1.0)[0] == pytest.approx(pre.delta)


def test_scaled_odometry_factor_zero_at_truth_and_jacobians():
    from linegraph.factors.gtsam_factors import ScaledOdometryFactor

    pre = OdometryPreintegrator()
    pre.add([0.5, 0.1, 0.3], 2.0, np.diag([1e-3, 1e-3, 1e-4]))
    f = ScaledOdometryFactor(0, 1, 2, pre)
    a = gtsam.Pose2(1.0, 2.0, 0.5)
    scale = 1.03
    delta = pre.delta.copy(); delta[:2] *= scale
    b = gtsam.Pose2(*compose([1.0, 2.0, 0.5], delta))
    v = gtsam.Values(); v.insert(0, a); v.insert(1, b); v.insert(2, np.array([scale]))
    assert np.max(np.abs(f.unwhitenedError(v))) < 1e-12
    # Jacobians against central differences on the manifold, away from truth
    a2, b2, s2 = gtsam.Pose2(1.1, 1.9, 0.45), gtsam.Pose2(*compose([1.0, 2.0, 0.5], delta)).retract(np.array([0.05, -0.03, 0.02])), 0.97
    v = gtsam.Values(); v.insert(0, a2); v.insert(1, b2); v.insert(2, np.array([s2]))
    A, _ = f.linearize(v).jacobian()
    W = np.linalg.cholesky(np.linalg.inv(pre.local_covariance())).T
    eps = 1e-6

    def err(pa, pb, sc):
        vv = gtsam.Values(); vv.insert(0, pa); vv.insert(1, pb); vv.insert(2, np.array([sc]))
        return f.unwhitenedError(vv)

    num = np.zeros((3, 7))
    for i in range(3):
        d = np.zeros(3); d[i] = eps
        num[:, i] = (err(a2.retract(d), b2, s2) - err(a2.retract(-d), b2, s2)) / (2 * eps)
        num[:, 3 + i] = (err(a2, b2.retract(d), s2) - err(a2, b2.retract(-d), s2)) / (2 * eps)
    num[:, 6] = (err(a2, b2, s2 + eps) - err(a2, b2, s2 - eps)) / (2 * eps)
    assert np.allclose(A, W @ num, atol=1e-6) or np.allclose(A, -W @ num, atol=1e-6)


@pytest.mark.parametrize("u", [(0.5, -0.1, 0.0), (0.5, 0.2, 1e-8), (-0.3, 0.1, 0.4), (0.0, 0.0, -2.5), (1.2, 0.0, 3.0)])
def test_body_velocity_inverts_the_arc(u):
    from linegraph.factors import body_velocity

    delta, _ = body_increment(u, 0.7)
    assert body_velocity(delta, 0.7) == pytest.approx(np.asarray(u), abs=1e-12)


def test_body_velocity_refuses_what_no_single_arc_flies():
    from linegraph.factors import body_velocity

    with pytest.raises(DataError, match="T must be > 0"):
        body_velocity((1.0, 0.0, 0.0), 0.0)
    with pytest.raises(DataError, match="2 pi"):
        body_velocity((1.0, 0.0, 7.0), 1.0)
