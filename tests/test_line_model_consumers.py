"""Every consumer of the line observation model agrees with linegraph.line_model.

One seeded set of cases (all four sign configurations, lines through or near the vehicle and
the origin, predictions within 1e-9 rad of the flip at 90 deg) is run through each place that
uses the model: the GTSAM LineFactor, the EKF's linearisation, the UKF's sigma points,
association, the mappers, the information policy, marina's line confirmation, the robust
kernels. The model's own Jacobians are checked against numerical derivatives in both pose
conventions, and its vectorised form against its single-case form, row by row.
"""

import gtsam
import numpy as np
import pytest

import linegraph.estimation.backends.ekf as ekf_module
import linegraph.estimation.backends.ukf as ukf_module
from linegraph.attention.information import joint_posterior, landmark_information
from linegraph.estimation.backends import BackendConfig, FilterConfig
from linegraph.estimation.backends.association import AssociationConfig, associate, mahalanobis
from linegraph.estimation.backends.ekf import EKFSlam
from linegraph.estimation.backends.ukf import UKFSlam
from linegraph.errors import ConfigError, DataError
from linegraph.factors import LineFactor, line_noise_model
from linegraph.geometry import Segment, between, interpolate_poses, wrap_angle
from linegraph.line_model import (configuration, cuts_origin_vehicle, expected, linearise, linearise_rows, predict,
                                  residual, to_vehicle, to_world)
from linegraph.estimation.mapping._lines import ORIGIN, line_difference, observation_to_world
from linegraph.estimation.mapping.kf import kf_line_update
from linegraph.sources.marina.scans import confirm_lines
from linegraph.robust import ROBUST_K, robust_weight
from linegraph.stream import Landmark, LineObservation, LineScan

R = np.array([[0.05 ** 2, 2e-5], [2e-5, np.deg2rad(2.0) ** 2]])
KINDS = ("config1", "config2", "config3", "config4", "near_flip")
N_PER_KIND = 12


def _draw(rng, kind):
    """``(pose, landmark, z)``: a pose, a canonical landmark estimate and a canonical
    measurement whose :func:`configuration` is ``kind`` (or whose prediction sits within
    1e-9 rad of the 90-deg flip, ``"near_flip"``)."""
    while True:
        pose = np.array([rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(-np.pi, np.pi)])
        theta = rng.uniform(-np.pi, np.pi)
        n = np.array([np.cos(theta), np.sin(theta)])
        # configurations 2 and 3 need a line within a few cm of the vehicle or the origin
        near = rng.choice(["vehicle", "origin", "anywhere"])
        offset = rng.uniform(-0.03, 0.03) if near != "anywhere" else rng.uniform(-10, 10)
        rho = pose[:2] @ n + offset if near == "vehicle" else offset
        true = np.array([rho, theta])
        z = expected(pose, true) + rng.normal(0, [0.02, 0.005])
        z = np.array([abs(z[0]), wrap_angle(z[1] + (np.pi if z[0] < 0 else 0.0))])
        lm = true + rng.normal(0, [0.02, 0.005])
        lm = np.array([abs(lm[0]), wrap_angle(lm[1] + (np.pi if lm[0] < 0 else 0.0))])
        if kind == "near_flip":
            side = rng.choice([-1.0, 1.0])
            z[1] = wrap_angle(predict(pose, lm)[1] - side * (0.5 * np.pi + rng.uniform(-1e-9, 1e-9)))
            return pose, lm, z
        if configuration(pose, lm, z) == int(kind[-1]):
            return pose, lm, z


def _cases():
    rng = np.random.default_rng(20240611)
    return [(kind, *_draw(rng, kind)) for kind in KINDS for _ in range(N_PER_KIND)]


CASES = _cases()
IDS = [f"{kind}-{i % N_PER_KIND}" for i, (kind, *_) in enumerate(CASES)]


def _dtheta(pose, lm, z):
    return wrap_angle(predict(pose, lm)[1] - z[1])


def test_cases_cover_every_configuration_and_both_sides_of_the_flip():
    configs = {configuration(p, m, z) for kind, p, m, z in CASES if kind != "near_flip"}
    assert configs == {1, 2, 3, 4}
    flips = [abs(_dtheta(p, m, z)) > 0.5 * np.pi for kind, p, m, z in CASES if kind == "near_flip"]
    assert any(flips) and not all(flips)
    assert max(abs(abs(_dtheta(p, m, z)) - 0.5 * np.pi) for kind, p, m, z in CASES if kind == "near_flip") < 2e-9


# -- the model itself: numerical derivatives, vectorised = single case ------------------------

def _numeric(f, x, eps=1e-6, retract=None):
    cols = []
    for i in range(len(x)):
        d = np.zeros(len(x)); d[i] = eps
        plus, minus = (retract(x, d), retract(x, -d)) if retract else (x + d, x - d)
        diff = f(plus) - f(minus)
        diff[1] = wrap_angle(diff[1])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=1)


def _pose2_retract(pose, d):
    p = gtsam.Pose2(*pose).retract(d)
    return np.array([p.x(), p.y(), p.theta()])


@pytest.mark.parametrize("model", ["full", "single"])
@pytest.mark.parametrize("coords", ["local", "world"])
@pytest.mark.parametrize("kind,pose,lm,z", CASES, ids=IDS)
def test_model_jacobians_equal_numerical_derivatives(kind, pose, lm, z, coords, model):
    if kind == "near_flip" and model == "full":
        # a central difference straddling the flip measures the jump, not the slope: move
        # the measurement 1e-3 rad off the boundary, on the side the case is on
        d = _dtheta(pose, lm, z)
        z = z.copy(); z[1] = wrap_angle(z[1] - 1e-3 * np.sign(d) * np.sign(abs(d) - 0.5 * np.pi))
    _, Hp, Hl = linearise(pose, lm, z, pose_coords=coords, model=model)
    retract = _pose2_retract if coords == "local" else None
    Hp_num = _numeric(lambda p: residual(p, lm, z, model), pose, retract=retract)
    Hl_num = _numeric(lambda m: residual(pose, m, z, model), lm)
    assert np.allclose(Hp, Hp_num, atol=1e-6)
    assert np.allclose(Hl, Hl_num, atol=1e-6)


@pytest.mark.parametrize("kind,pose,lm,z", CASES[::5], ids=IDS[::5])
def test_to_world_and_to_vehicle_jacobians_equal_numerical_derivatives(kind, pose, lm, z):
    for canonical in (False, True):
        m, Gx, Gz = to_world(pose, z, canonical=canonical)
        if abs(m[0]) > 1e-3:       # away from the canonical flip of g(z)
            assert np.allclose(Gx, _numeric(lambda p: to_world(p, z, canonical)[0], pose), atol=1e-6)
            assert np.allclose(Gz, _numeric(lambda q: to_world(pose, q, canonical)[0], z), atol=1e-6)
        h, Hx, Hm = to_vehicle(pose, lm, canonical=canonical)
        if abs(h[0]) > 1e-3:
            assert np.allclose(Hx, _numeric(lambda p: to_vehicle(p, lm, canonical)[0], pose), atol=1e-6)
            assert np.allclose(Hm, _numeric(lambda q: to_vehicle(pose, q, canonical)[0], lm), atol=1e-6)
            _, Hx_local, _ = to_vehicle(pose, lm, canonical=canonical, pose_coords="local")
            Hx_num = _numeric(lambda p: to_vehicle(p, lm, canonical)[0], pose, retract=_pose2_retract)
            assert np.allclose(Hx_local, Hx_num, atol=1e-6)


@pytest.mark.parametrize("model", ["full", "single"])
def test_vectorised_model_equals_single_cases_row_by_row(model):
    poses = np.array([c[1] for c in CASES])
    lms = np.array([c[2] for c in CASES])
    zs = np.array([c[3] for c in CASES])
    for coords in ("local", "world"):
        e, Hp, Hl = linearise(poses, lms, zs, pose_coords=coords, model=model)
        assert e.shape == (len(CASES), 2) and Hp.shape == (len(CASES), 2, 3) and Hl.shape == (len(CASES), 2, 2)
        for k in range(len(CASES)):
            one = linearise(poses[k], lms[k], zs[k], pose_coords=coords, model=model)
            assert [a.shape for a in one] == [(2,), (2, 3), (2, 2)]
            for got, ref in zip((e[k], Hp[k], Hl[k]), one):
                assert np.allclose(got, ref, rtol=0, atol=1e-12)
    assert np.allclose(residual(poses, lms, zs, model), linearise(poses, lms, zs, model=model)[0], rtol=0, atol=0)
    # broadcasting: one pose against many landmarks, many poses against one measurement
    assert np.allclose(residual(poses[0], lms, zs[0], model),
                       [residual(poses[0], m, zs[0], model) for m in lms], rtol=0, atol=1e-12)
    assert np.allclose(residual(poses, lms[0], zs[0], model),
                       [residual(p, lms[0], zs[0], model) for p in poses], rtol=0, atol=1e-12)
    for f in (to_world, to_vehicle):
        for canonical in (False, True):
            out = f(poses, zs if f is to_world else lms, canonical=canonical)
            for k in range(len(CASES)):
                one = f(poses[k], zs[k] if f is to_world else lms[k], canonical=canonical)
                assert all(np.allclose(a[k], b, rtol=0, atol=1e-12) for a, b in zip(out, one))
    assert list(configuration(poses, lms, zs)) == [configuration(p, m, z) for p, m, z in zip(poses, lms, zs)]
    assert list(cuts_origin_vehicle(poses, zs)) == [cuts_origin_vehicle(p, z) for p, z in zip(poses, zs)]


@pytest.mark.parametrize("kind,pose,lm,z", CASES, ids=IDS)
def test_linearise_rows_are_linearise_unpacked(kind, pose, lm, z):
    """The keyframe factor stacks linearise_rows itself: the same numbers, bit for bit, from
    Python floats (its inputs) and from arrays."""
    for coords in ("local", "world"):
        ref = linearise(pose, lm, z, pose_coords=coords)
        for args in ((pose, lm, z), tuple(tuple(map(float, a)) for a in (pose, lm, z))):
            rows = linearise_rows(*args, pose_coords=coords)
            assert all(np.array_equal(np.array(r, dtype=float), a) for r, a in zip(rows, ref))


def test_bad_arguments_raise_linegraph_errors():
    pose, lm, z = CASES[0][1:]
    with pytest.raises(DataError):
        linearise(pose[:2], lm, z)
    with pytest.raises(DataError):
        to_world(pose, [1.0, 2.0, 3.0])
    with pytest.raises(ConfigError):
        linearise(pose, lm, z, pose_coords="body")
    with pytest.raises(ConfigError):
        residual(pose, lm, z, model="naive")


# -- the GTSAM factor ------------------------------------------------------------------------

@pytest.mark.parametrize("kind,pose,lm,z", CASES, ids=IDS)
def test_line_factor_error_and_jacobians_are_the_model(kind, pose, lm, z):
    noise = line_noise_model(R)
    f = LineFactor(0, 1, z, noise)
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(*pose))
    v.insert(1, np.asarray(lm, float))
    e, Hp, Hl = linearise(pose, lm, z, pose_coords="local")
    assert np.allclose(f.unwhitenedError(v), e, rtol=0, atol=1e-12)
    A, b = f.linearize(v).jacobian()
    W = noise.R()                                   # whitening: W^T W = R^-1
    assert np.allclose(A, W @ np.hstack([Hp, Hl]), rtol=0, atol=1e-9)
    assert np.allclose(b, -W @ e, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kernel", sorted(ROBUST_K))
def test_filter_robust_weights_are_the_factor_graph_kernels(kernel):
    m_estimator = line_noise_model(R, kernel).robust()
    for d in (0.0, 0.3, 1.0, ROBUST_K[kernel], 2.0, 5.0, 40.0):
        assert robust_weight(d * d, kernel) == pytest.approx(m_estimator.weight(d), rel=1e-12)


# -- the filters -------------------------------------------------------------------------------

def _filter_state(rng, pose, lm, n_other=2):
    """A state ``[pose, other..., lm]`` (landmark ``lm`` last) and a random SPD covariance."""
    others = np.c_[rng.uniform(1, 6, n_other), rng.uniform(-np.pi, np.pi, n_other)]
    x = np.concatenate([pose, others.ravel(), lm])
    N = len(x)
    A = rng.normal(0, 0.05, (N, N))
    return x, A @ A.T + 1e-3 * np.eye(N), n_other


@pytest.mark.parametrize("model", ["full", "single"])
@pytest.mark.parametrize("kind,pose,lm,z", CASES[::2], ids=IDS[::2])
def test_ekf_linearises_with_the_world_jacobian(kind, pose, lm, z, model, monkeypatch):
    rng = np.random.default_rng(7)
    x, P, j = _filter_state(rng, pose, lm)
    seen = {}

    def spy(x_, P_, cols, Hc, nu, R_):
        seen.update(cols=cols, Hc=Hc, nu=nu)
        return x_, P_, 0.0

    monkeypatch.setattr(ekf_module, "kalman_update", spy)
    f = EKFSlam(BackendConfig(filter=FilterConfig(observation_model=model)))
    f.x, f.P = x.copy(), P.copy()
    f._update_line(LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0)), j)
    e, Hx, Hm = linearise(pose, lm, z, pose_coords="world", model=model)
    assert list(seen["cols"]) == [0, 1, 2, 3 + 2 * j, 4 + 2 * j]
    assert np.array_equal(seen["Hc"], np.hstack([Hx, Hm]))
    assert np.array_equal(seen["nu"], -e)


def _recorder(monkeypatch, module, name):
    calls = []
    inner = getattr(module, name)

    def spy(*args, **kwargs):
        out = inner(*args, **kwargs)
        calls.append((args, kwargs, out))
        return out

    monkeypatch.setattr(module, name, spy)
    return calls


@pytest.mark.parametrize("model", ["full", "single"])
def test_ukf_sigma_point_residuals_are_the_model_row_by_row(model, monkeypatch):
    rng = np.random.default_rng(3)
    calls = _recorder(monkeypatch, ukf_module, "residual")
    for kind, pose, lm, z in CASES:
        x, P, j = _filter_state(rng, pose, lm)
        f = UKFSlam(BackendConfig(filter=FilterConfig(observation_model=model)))
        f.x, f.P = x, P
        f._update_line(LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0)), j)
    assert len(calls) == 3 * len(CASES)
    mixed = 0
    for (poses, lms, zz, mdl), _, E in calls:
        assert mdl == model
        poses, lms = np.atleast_2d(poses), np.atleast_2d(lms)
        E = np.atleast_2d(E)
        signs = []
        for p, m, row in zip(poses, lms, E):
            ref, _, Hl = linearise(p, m, zz, model=model)
            assert np.allclose(row, ref, rtol=0, atol=1e-12)
            signs.append(Hl[0, 0])
        mixed += len(set(signs)) > 1
    # the near-flip cases put sigma points on both sides of the flip within one call
    assert (mixed > 0) == (model == "full")


def test_ukf_augments_through_g_uncanonicalised(monkeypatch):
    calls = _recorder(monkeypatch, ukf_module, "to_world")
    for kind, pose, lm, z in CASES[::3]:
        f = UKFSlam()
        f.x, f.P = pose.copy(), np.diag([0.04, 0.04, 0.01])
        f._augment(LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0)))
    for (poses, zs), kwargs, (M, _, _) in calls:
        assert kwargs == {"canonical": False}
        for p, q, row in zip(np.atleast_2d(poses), np.atleast_2d(zs), np.atleast_2d(M)):
            assert np.allclose(row, to_world(p, q, canonical=False)[0], rtol=0, atol=1e-12)


# -- association -------------------------------------------------------------------------------

@pytest.mark.parametrize("coords", ["local", "world"])
@pytest.mark.parametrize("kind,pose,lm,z", CASES, ids=IDS)
def test_association_mahalanobis_is_the_model(kind, pose, lm, z, coords):
    rng = np.random.default_rng(int(abs(z[0]) * 1e9) % 2 ** 32)
    A = rng.normal(0, 0.1, (5, 5))
    C = A @ A.T + 1e-3 * np.eye(5)
    Pp, Pm, cross = C[:3, :3], C[3:, 3:], C[:3, 3:]
    obs = LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0))
    v, Hx, Hm = linearise(pose, lm, z, pose_coords=coords)
    for X in (None, cross):
        S = Hx @ Pp @ Hx.T + Hm @ Pm @ Hm.T + R
        if X is not None:
            S = S + Hx @ X @ Hm.T + (Hx @ X @ Hm.T).T
        d2, got_v = mahalanobis(pose, Pp, lm, Pm, obs, pose_coords=coords, cross=X)
        assert np.array_equal(got_v, v)
        assert d2 == pytest.approx(float(v @ np.linalg.solve(S, v)), rel=1e-10)


def test_association_coarse_gate_is_the_model_residual():
    cfg = AssociationConfig(alpha=0.999999, max_gap=np.inf, coarse_rho=1.0, coarse_theta=np.deg2rad(20))
    rng = np.random.default_rng(5)
    for kind, pose, lm, z in CASES:
        # landmarks around the measured one: some inside the coarse gate, some outside, both forms
        lines = expected(pose, lm)[None] + rng.normal(0, [1.0, 0.4], (12, 2))
        world = np.array([to_world(pose, h)[0] for h in lines] + [lm])
        world[::3] = np.c_[-world[::3, 0], world[::3, 1] + np.pi]
        # max_gap = inf: extents never decide, only the two gates
        lms = [Landmark(i, m, np.eye(2), np.zeros((2, 2))) for i, m in enumerate(world)]
        asked = []
        obs = LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0))
        associate(pose, np.eye(3), lms, [obs], cfg, landmark_cov=lambda l: asked.append(l.id) or np.eye(2))
        e = np.array([residual(pose, m, z) for m in world])
        gate = np.flatnonzero((np.abs(e[:, 0]) < cfg.coarse_rho) & (np.abs(e[:, 1]) < cfg.coarse_theta))
        assert sorted(asked) == list(gate)


# -- mappers, information policy, marina ------------------------------------------------------

@pytest.mark.parametrize("kind,pose,lm,z", CASES, ids=IDS)
def test_mappers_use_g_and_the_residual_at_the_origin(kind, pose, lm, z):
    obs = LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0))
    zw, Rw = observation_to_world(pose, obs)
    m_ref, _, Gz = to_world(pose, z)
    assert np.array_equal(zw, m_ref) and np.array_equal(Rw, Gz @ R @ Gz.T)
    # the mappers compare W lines: the observation model seen from the origin
    means = np.array([lm, [-lm[0], lm[1] + np.pi], lm + [0.3, 1.6]])
    e, s = line_difference(means, zw)
    e_ref, _, Hl = linearise(ORIGIN, means, zw)
    assert np.array_equal(e, e_ref) and np.array_equal(s, Hl[:, 0, 0])
    # one KF map update with H = dh/dm of the model (at the origin)
    P = np.diag([0.04, 0.01])
    m_new, P_new = kf_line_update(lm, P, zw, Rw)
    e1, _, H = linearise(ORIGIN, lm, zw)
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + Rw)
    ref = lm - K @ e1
    A = np.eye(2) - K @ H
    P_ref = A @ P @ A.T + K @ Rw @ K.T
    if ref[0] < 0:
        ref, P_ref = np.array([-ref[0], ref[1] + np.pi]), np.diag([-1.0, 1.0]) @ P_ref @ np.diag([-1.0, 1.0])
    assert m_new[0] == pytest.approx(ref[0], abs=1e-12) and wrap_angle(m_new[1] - ref[1]) == pytest.approx(0, abs=1e-12)
    assert np.allclose(P_new, P_ref, rtol=0, atol=1e-12)


def test_information_policy_uses_the_model_jacobians():
    # A diagonal R: the residual's sign flips a row of H and L, which cancels in H^T S^-1 H
    # only when it leaves R unchanged (diag(s, 1) R diag(s, 1) = R)
    R = np.diag([0.05 ** 2, np.deg2rad(2.0) ** 2])
    rng = np.random.default_rng(9)
    for kind, pose, lm, z in CASES[::4]:
        lines = np.array([lm] + [expected(pose, lm) + rng.normal(0, 1.0, 2) for _ in range(3)])
        lines[1:] = [to_world(pose, h)[0] for h in lines[1:]]
        covs = np.array([np.diag(rng.uniform(1e-3, 1e-1, 2)) for _ in lines])
        info = landmark_information(pose, lines, covs, R)
        # H^T S^-1 H with the residual's own Jacobians (any measurement: the sign cancels)
        for m, P, J in zip(lines, covs, info):
            _, H, L = linearise(pose, m, z, pose_coords="world")
            assert np.allclose(J, H.T @ np.linalg.solve(R + L @ P @ L.T, H), rtol=1e-10, atol=1e-12)
        n = len(lines)
        B = rng.normal(0, 0.05, (3 + 2 * n, 3 + 2 * n))
        Sig = B @ B.T + 1e-3 * np.eye(3 + 2 * n)
        visible = np.array([[True] * n, [True, False, True, False]])
        post = joint_posterior(pose, Sig, lines, R, visible)
        for c, vis in enumerate(visible):
            rows = []
            for i in np.flatnonzero(vis):
                _, H, L = linearise(pose, lines[i], z, pose_coords="world")
                A = np.zeros((2, 3 + 2 * n)); A[:, :3] = H; A[:, 3 + 2 * i:5 + 2 * i] = L
                rows.append(A)
            A = np.vstack(rows)
            S = A @ Sig @ A.T + np.kron(np.eye(len(rows)), R)
            G = Sig[:3] @ A.T
            assert np.allclose(post[c], Sig[:3, :3] - G @ np.linalg.solve(S, G.T), rtol=1e-9, atol=1e-12)


def test_marina_confirm_lines_gates_on_the_model_residual():
    rng = np.random.default_rng(13)
    track_t = np.array([0.0, 1.0])
    gate = 9.21
    for kind, pose, lm, z in CASES[::2]:
        track = np.array([[0.0, 0.0, 0.0], pose])          # set a at the origin, set b at ``pose``
        za = [to_world(pose, z)[0]] + [to_world(pose, z + rng.normal(0, [0.15, 0.05]))[0] for _ in range(2)]
        zb = [z + rng.normal(0, [0.1, 0.03]) for _ in range(4)]
        # long extents: only the NIS gate decides
        a = LineScan(0.0, tuple(LineObservation(q, R, Segment(q[0], q[1], 400.0, 0.0)) for q in za))
        b = LineScan(1.0, tuple(LineObservation(q, R, Segment(q[0], q[1], 400.0, 0.0)) for q in zb))
        kept = confirm_lines([a, b], track_t, track, gate)[1].lines
        rel = between(*interpolate_poses(track_t, track_t, track, ends="hold", angle="circular"))
        ref = []
        for lb in b.lines:
            for la in a.lines:
                v, _, Hm = linearise(rel, la.z, lb.z)
                if float(v @ np.linalg.solve(Hm @ la.R @ Hm.T + lb.R, v)) < gate:
                    ref.append(lb)
                    break
        assert [id(o) for o in kept] == [id(o) for o in ref]
