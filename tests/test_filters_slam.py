"""EKF- and UKF-SLAM: vectorised models, the unscented transform, runs against truth."""

import time

import numpy as np
import pytest

from linegraph.estimation.backends import make_backend
from linegraph.estimation.backends import BackendConfig, FilterConfig
from linegraph.estimation.backends.ekf import EKFSlam
from linegraph.estimation.backends.kalman import kalman_update
from linegraph.estimation.backends.ukf import UKFSlam, leading_sqrt_columns
from linegraph.estimation.backends.unscented import ut_moments, ut_weights
from linegraph.errors import ConfigError
from linegraph.factors.odometry import motion_batch, motion_model
from linegraph.geometry import Segment, wrap_angle
from linegraph.line_model import configuration, residual
from linegraph.apps.pipeline import run
from linegraph.evaluation.evaluate import xy_errors

SINGLE = BackendConfig(filter=FilterConfig(observation_model="single"))
from linegraph.sources.sim.scenario import Leg, Scenario, simulate
from linegraph.sources.sim.world import LineMap
from linegraph.stream import Control, Heading, LineObservation, LineScan


@pytest.fixture
def rng():
    """A fresh generator per test: its inputs do not depend on which tests ran before."""
    return np.random.default_rng(11)


# -- vectorised models against the scalar ones ------------------------------------------------

def test_motion_batch_matches_motion_model(rng):
    poses = rng.uniform(-5, 5, (40, 3))
    poses[:, 2] = rng.uniform(-np.pi, np.pi, 40)
    u = rng.normal(0, 1, (40, 3)) * [0.5, 0.1, 0.3]
    u[::5, 2] = 1e-9
    out = motion_batch(poses, u, 0.7)
    for p, uu, o in zip(poses, u, out):
        ref = motion_model(p, uu, 0.7)[0]
        assert np.allclose(o[:2], ref[:2], atol=1e-12) and wrap_angle(o[2] - ref[2]) == pytest.approx(0, abs=1e-12)


# -- unscented transform -----------------------------------------------------------------------

@pytest.mark.parametrize("n,alpha", [(3, None), (6, None), (50, None), (403, None), (5, 1.0), (5, 0.5), (8, 1e-3)])
def test_ukf_weights_sum_to_one(n, alpha):
    c, W0m, W0c, Wi, a2 = ut_weights(n, alpha, beta=2.0, kappa=0.0)
    assert W0m + 2 * n * Wi == pytest.approx(1.0, abs=1e-12)
    lam = a2 * n - n
    assert c == pytest.approx(n + lam)
    assert W0c == pytest.approx(W0m + 1 - a2 + 2.0)
    # the covariance weights reproduce a Gaussian's second moment: 2 n Wi c = n ... per axis 2 Wi c = 1
    assert 2 * Wi * c == pytest.approx(1.0)
    if alpha is None:
        assert c == pytest.approx(3.0)


def test_ut_weights_reject_bad_settings():
    with pytest.raises(ConfigError):
        ut_weights(0, None)
    with pytest.raises(ConfigError):
        ut_weights(3, 0.0)


def _brute_force_ut(x, P, f, angles_in, angles_out, n_aug, L, alpha=None):
    """Reference: all 2N+1 sigma points x +/- sqrt(c) L_k, plain weighted sums, circular means."""
    N = len(x)
    c, W0m, W0c, Wi, _ = ut_weights(n_aug, alpha)
    X = np.vstack([x, x + np.sqrt(c) * L.T, x - np.sqrt(c) * L.T])
    Y = f(X)
    Wm = np.r_[W0m, np.full(2 * N, Wi)]
    Wc = np.r_[W0c, np.full(2 * N, Wi)]
    mean = Wm @ Y
    for a in angles_out:
        mean[a] = np.arctan2(Wm @ np.sin(Y[:, a]), Wm @ np.cos(Y[:, a]))
    dY = Y - mean
    for a in angles_out:
        dY[:, a] = wrap_angle(dY[:, a])
    dX = X - x
    for a in angles_in:
        dX[:, a] = wrap_angle(dX[:, a])
    return mean, (Wc * dY.T) @ dY, (Wc * dX.T) @ dY


def _random_slam_cov(rng, n_lm, scale=1.0):
    N = 3 + 2 * n_lm
    A = rng.normal(0, 1, (N, N)) * 0.1 * scale
    return A @ A.T + 1e-3 * np.eye(N)


def test_ukf_prediction_equals_full_sigma_point_transform(rng):
    """The folded 13-point prediction equals the explicit 2N+1-point transform of [x; u]."""
    n_lm = 4
    ukf = UKFSlam()
    ukf.x = np.r_[1.0, -2.0, 3.1, rng.uniform(1, 5, 2 * n_lm)]   # psi near pi: wrapping matters
    ukf.P = _random_slam_cov(rng, n_lm)
    x0, P0 = ukf.x.copy(), ukf.P.copy()
    Q = np.diag([0.05, 0.02, 0.1]) ** 2
    u, T = np.array([0.5, 0.05, 0.2]), 1.0
    ukf.predict(Control(1.0, T, u, Q))
    N = len(x0)
    xa = np.r_[x0, u]
    Pa = np.zeros((N + 3, N + 3))
    Pa[:N, :N], Pa[N:, N:] = P0, Q
    f = lambda X: np.hstack([motion_batch(X[:, :3], X[:, N:], T), X[:, 3:N]])
    mean, cov, _ = _brute_force_ut(xa, Pa, f, [2], [2], N + 3, np.linalg.cholesky(Pa))
    assert np.allclose(ukf.x[:3], mean[:3], atol=1e-10)
    assert np.allclose(ukf.P, cov, atol=1e-10)


def test_ukf_update_equals_full_sigma_point_transform(rng):
    n_lm, j = 3, 1
    ukf = UKFSlam()
    x0 = np.r_[0.5, 0.2, 0.3, 4.0, 0.4, 0.3, 2.9, 6.0, -1.0]      # landmark 1 passes near the origin
    P0 = _random_slam_cov(rng, n_lm, 0.5)
    ukf.x, ukf.P = x0.copy(), P0.copy()
    z = np.array([0.4, 2.5])
    R = np.diag([0.05, 0.02]) ** 2
    ukf._update_line(LineObservation(z, R, Segment(0.4, 2.5, 1.0, 0.0)), j)
    idx = np.r_[0, 1, 2, 3 + 2 * j, 4 + 2 * j]
    # the same square root the filter uses, completed: remaining columns from the Schur complement
    L_r = leading_sqrt_columns(P0, idx)
    rest = np.setdiff1d(np.arange(len(x0)), idx)
    Sc = P0 - L_r @ L_r.T
    L_rest = np.zeros((len(x0), len(rest)))
    L_rest[np.ix_(rest, np.arange(len(rest)))] = np.linalg.cholesky(Sc[np.ix_(rest, rest)])
    L = np.hstack([L_r, L_rest])
    assert np.allclose(L @ L.T, P0)
    f = lambda X: residual(X[:, :3], X[:, 3 + 2 * j:5 + 2 * j], z)
    e_mean, Pzz, Pxz = _brute_force_ut(x0, P0, f, [2, 4, 6, 8], [1], len(x0), L)
    Pzz = Pzz + R
    K = Pxz @ np.linalg.inv(Pzz)
    x_ref = x0 - K @ e_mean
    P_ref = P0 - K @ Pzz @ K.T
    got = ukf.x.copy()
    got[2::2] = wrap_angle(got[2::2] - x_ref[2::2]) + x_ref[2::2]
    assert np.allclose(got, x_ref, atol=1e-10)
    assert np.allclose(ukf.P, P_ref, atol=1e-10)


def test_ut_moments_circular_mean_across_pi():
    # images straddling +/-pi: an arithmetic mean would land near 0
    c, W0m, W0c, Wi, _ = ut_weights(2, None)
    Y0 = np.array([0.0, np.pi - 0.01])
    Yp = np.array([[0.1, -np.pi + 0.05], [0.0, np.pi - 0.01]])
    Ym = np.array([[-0.1, np.pi - 0.07], [0.0, np.pi - 0.01]])
    mean, cov, _, _ = ut_moments(Y0, Yp, Ym, [1], W0m, W0c, Wi)
    assert abs(wrap_angle(mean[1] - (np.pi - 0.01))) < 0.02
    assert cov[1, 1] < 0.01 and np.all(np.linalg.eigvalsh(cov) > -1e-12)


# -- covariance health -------------------------------------------------------------------------

def _assert_psd(P, tol=1e-9):
    """Symmetric, finite and ``lambda_min >= -tol lambda_max``: relative to ``P``'s own scale,
    which an ill-conditioned run can shrink far below 1 (an absolute floor would hide it)."""
    assert np.all(np.isfinite(P))
    assert np.max(np.abs(P - P.T)) <= 1e-15 * np.abs(P).max()
    w = np.linalg.eigvalsh(0.5 * (P + P.T))
    assert w[-1] > 0 and w[0] >= -tol * w[-1]


def _ill_conditioned_updates(rng, check, steps=20):
    """Eigenvalues from 1e-14 to 1e4 (condition 1e18, beyond float64: the prior's smallest
    eigenvalues are round-off already), then ``steps`` near-exact updates of 5 of its 9
    columns: ``lambda_max`` falls to ~1e-6, where the prior's round-off is no longer small."""
    N = 9
    Q, _ = np.linalg.qr(rng.normal(size=(N, N)))
    P = (Q * np.logspace(-14, 4, N)) @ Q.T
    P = 0.5 * (P + P.T)
    x = np.zeros(N)
    cols = np.array([0, 1, 2, 5, 6])
    for _ in range(steps):
        Hc = rng.normal(size=(2, 5))
        x, P, _ = kalman_update(x, P, cols, Hc, rng.normal(size=2), np.diag([1e-10, 1e-12]))
        check(P)


def test_kalman_update_ill_conditioned_stays_psd(rng):
    _ill_conditioned_updates(rng, _assert_psd)


def test_kalman_update_stays_psd_in_300_ill_conditioned_draws():
    # the expanded Joseph form alone raised in 31 of these draws and left lambda_min below
    # -1e-9 lambda_max in 160 more (linegraph bench kalman)
    worst = np.inf

    def check(P):
        nonlocal worst
        w = np.linalg.eigvalsh(P)
        worst = min(worst, w[0] / w[-1])

    for seed in range(300):
        _ill_conditioned_updates(np.random.default_rng(seed), check)
    assert worst >= -1e-9


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_filters_stay_psd_on_ill_conditioned_run(name):
    # tiny initial uncertainty on x, huge on y, almost exact lines: condition number ~1e14
    cfg = BackendConfig(initial_sigma=(1e-7, 10.0, 1e-6))
    f = make_backend(name, cfg)
    R = np.diag([1e-6 ** 2, 1e-7 ** 2])
    for k in range(30):
        f.predict(Control(0.1 * (k + 1), 0.1, np.array([0.5, 0.0, 0.01]), np.diag([1e-12, 1e-12, 1e-14])))
        if k % 3 == 0:
            f.heading(Heading(0.1 * (k + 1), float(f.x[2]), 1e-7))
        seg_a = Segment(5.0, 0.0, 4.0, 0.0)
        seg_b = Segment(3.0, np.pi / 2, 4.0, 0.0)
        f.update(LineScan(0.1 * (k + 1), (LineObservation.from_segment(seg_a, R), LineObservation.from_segment(seg_b, R))))
        _assert_psd(f.P)
    est = f.estimate()
    _assert_psd(est.pose_cov)
    for lm in est.landmarks:
        _assert_psd(lm.cov)


# -- runs on a small world ---------------------------------------------------------------------

def small_world(repeat=1, sigma_u=(0.05, 0.05, np.deg2rad(1.0)), compass=None, legs=None) -> Scenario:
    """A 16 m x 12 m room with a central wall, a short loop around it back to the start.

    The central wall's line (y = 4) separates the map origin from the far straight, so the
    measured and predicted forms of that line differ there (configurations 2-4)."""
    walls = np.array([[[-3, -3], [13, -3]], [[13, -3], [13, 9]], [[13, 9], [-3, 9]], [[-3, 9], [-3, -3]],
                      [[2, 3], [8, 3]], [[8, 3], [8, 4]], [[2, 4], [8, 4]], [[2, 3], [2, 4]]], float)
    w = 0.5 / 1.5  # 1.5 m radius turns at 0.5 m/s
    t90 = (np.pi / 2) / w
    legs = legs or (Leg(20.0, 0.5), Leg(t90, 0.5, w), Leg(8.0, 0.5), Leg(t90, 0.5, w),
                    Leg(20.0, 0.5), Leg(t90, 0.5, w), Leg(8.0, 0.5), Leg(t90, 0.5, w))
    return Scenario(map=LineMap("small", walls), start=(0.0, 0.0, 0.0), legs=tuple(legs), dt=0.1, repeat=repeat,
                    sigma_u=sigma_u, compass_sigma=compass, sensor_period=1.0)


@pytest.fixture(scope="module")
def small_runs():
    out = {}
    sc = small_world()
    for seed in (1, 2, 3):
        sim = simulate(sc, seed)
        res = {}
        for label, name, kw in [("dr", "dr", {}), ("ekf", "ekf", {}), ("ukf", "ukf", {}),
                                ("ekf_single", "ekf", {"config": SINGLE}),
                                ("ukf_single", "ukf", {"config": SINGLE})]:
            est = run(make_backend(name, **kw), sim.events).estimate
            res[label] = (est, xy_errors(est.times, est.poses, sim.gt_times, sim.gt_poses))
        out[seed] = (sim, res)
    return out


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_filters_beat_dead_reckoning(small_runs, name):
    ratios = []
    for seed, (sim, res) in small_runs.items():
        est, err = res[name]
        ratios.append(err.mean() / res["dr"][1].mean())
        assert err[-1] < 0.5 * res["dr"][1][-1] + 0.05    # back at the start
        assert len(est.times) == len(sim.scan_times)        # one pose per keyframe
    assert np.mean(ratios) < 0.5


def test_small_world_passes_through_flip_configurations(small_runs):
    sim, _ = small_runs[1]
    configs = set()
    scans = [e for e in sim.events if isinstance(e, LineScan)]
    walls = sim.scenario.map.as_segments()
    for pose, scan, ids in zip(sim.scan_poses, scans, sim.scan_walls):
        for obs, w in zip(scan.lines, ids):
            configs.add(configuration(pose, (walls[w].rho, walls[w].theta), obs.z))
    assert 1 in configs and configs & {2, 3, 4}


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_single_model_is_much_worse(small_runs, name):
    full = np.mean([res[name][1].mean() for _, res in small_runs.values()])
    single = np.mean([res[name + "_single"][1].mean() for _, res in small_runs.values()])
    assert single > 2.0 * full


def test_estimate_contents(small_runs):
    sim, res = small_runs[1]
    est = res["ekf"][0]
    assert est.poses.shape == (len(sim.scan_times), 3)
    assert np.array_equal(est.times, sim.scan_times)
    assert est.pose_cov.shape == (3, 3)
    walls = [Segment.from_endpoints(*w) for w in sim.scenario.map.segments]
    from linegraph.geometry import line_distance

    assert len(est.landmarks) >= 6
    for lm in est.landmarks:
        assert lm.cov.shape == (2, 2) and np.all(np.linalg.eigvalsh(lm.cov) > 0)
        assert lm.line[0] >= 0
        best = min(line_distance(lm.line, [w.rho, w.theta], h=np.deg2rad(10)) for w in walls)
        if lm.n_obs >= 5:
            assert best < 0.3
            assert lm.segment().length > 0.5


def test_filters_and_batch_agree_on_nearly_linear_problem():
    """Low noise, one straight leg past walls: EKF, UKF and batch LM agree to 1 cm / 0.1 deg."""
    sc = small_world(sigma_u=(0.01, 0.01, np.deg2rad(0.1)), legs=(Leg(20.0, 0.5),))
    sim = simulate(sc, seed=4)
    ests = {n: run(make_backend(n), sim.events).estimate for n in ("ekf", "ukf", "batch")}
    pe, pu, pb = ests["ekf"].poses, ests["ukf"].poses, ests["batch"].poses[1:]   # batch also keeps pose 0
    for a, b in [(pe, pu), (pe, pb), (pu, pb)]:
        assert np.max(np.hypot(*(a[:, :2] - b[:, :2]).T)) < 0.01
        assert np.max(np.abs(wrap_angle(a[:, 2] - b[:, 2]))) < np.deg2rad(0.1)
    la = {lm.id: lm.line for lm in ests["ekf"].landmarks}
    for other in ("ukf", "batch"):
        lb = {lm.id: lm.line for lm in ests[other].landmarks}
        assert la.keys() == lb.keys()
        for k in la:
            assert abs(la[k][0] - lb[k][0]) < 0.01 and abs(wrap_angle(la[k][1] - lb[k][1])) < np.deg2rad(0.1)


def test_make_backend_and_bad_options():
    assert isinstance(make_backend("ekf"), EKFSlam)
    assert isinstance(make_backend("ukf", SINGLE), UKFSlam)
    assert make_backend("ukf", SINGLE).observation_model == "single"
    with pytest.raises(ConfigError):
        FilterConfig(observation_model="double")
    with pytest.raises(ConfigError):
        FilterConfig(ukf_alpha=-1.0)
    with pytest.raises(ConfigError):
        make_backend("ekf", FilterConfig())  # a section is not a BackendConfig


@pytest.mark.parametrize("cls", [EKFSlam, UKFSlam])
def test_step_time_at_200_landmarks(cls, rng):
    f = cls()
    n = 200
    f.x = np.r_[0.0, 0.0, 0.0, np.c_[rng.uniform(1, 30, n), rng.uniform(-np.pi, np.pi, n)].ravel()]
    f.P = _random_slam_cov(rng, n, 0.3)
    for i in range(n):
        f.map.add(f.x[:3], f.x[3 + 2 * i:5 + 2 * i].copy(), f.landmark_cov(i), np.zeros((2, 2)))
    R = np.diag([0.05, 0.02]) ** 2
    times = []
    for k in range(5):
        t0 = time.perf_counter()
        f.predict(Control(1.0, 0.1, np.array([0.5, 0.0, 0.01]), np.eye(3) * 1e-4))
        for j in range(4):
            f._update_line(LineObservation(f.x[3 + 2 * j:5 + 2 * j].copy(), R, Segment(1, 0, 1, 0)), j)
            f._normalise()
        times.append(time.perf_counter() - t0)
    # one predict + four line updates at N = 403; milliseconds (loose bound for a shared machine)
    assert np.median(times) < 0.1
