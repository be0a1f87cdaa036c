"""Numerical safety of the estimators (docs/METHOD.md §3, "Numerical safety").

Every class of numerical failure, reproduced on a simulated stream and held
here: over-confident line covariances (R x 1e-12), a huge time gap, NaN / inf reaching the
estimate, absurd covariances, a covariance that loses positive definiteness. Each must end in
a one-line :class:`DataError` naming the backend and the keyframe -- or, where the input is
still usable, in an estimate no worse than dead reckoning. Property tests (hypothesis) hold
the Kalman and unscented-transform pieces: random SPD inputs give symmetric, positive
definite, finite covariances.
"""

import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import linegraph.estimation.backends.ekf as ekf_module
import linegraph.estimation.backends.graph as graph_module
import linegraph.estimation.backends.ukf as ukf_module
from linegraph.estimation.backends import BackendConfig, FilterConfig, make_backend
from linegraph.estimation.backends.kalman import EIG_FLOOR, ROUND_OFF, checked_state, floor_eigenvalues, kalman_update
from linegraph.estimation.backends.unscented import ut_moments, ut_weights
from linegraph.estimation.backends.base import HEADING_SD_MAX
from linegraph.errors import ConfigError, DataError
from linegraph.factors.gtsam_factors import KeyframeLinesFactor, LineFactor
from linegraph.geometry import Segment, wrap_angle
from linegraph.line_model import expected
from linegraph.apps.pipeline import feed, run
from linegraph.evaluation.evaluate import xy_errors
from linegraph.sources.sim.scenario import load_scenario, simulate
from linegraph.stream import Control, Heading, LineObservation, LineScan

FILTERS = ("ekf", "ukf")
LINE_BACKENDS = ("ekf", "ukf", "isam2", "batch")
SIM = simulate(load_scenario("filter-slam"), seed=1)
START = tuple(SIM.scenario.start)
#: a keyframe-naming one-line message: "<backend>: ... keyframe <k> (t=<t>) ..."
KEYFRAME = r"keyframe \d+ \(t=[0-9.e+]+\)"


def scaled_R(events, factor):
    return [replace(ev, lines=tuple(replace(o, R=o.R * factor) for o in ev.lines)) if isinstance(ev, LineScan)
            else ev for ev in events]


def with_gap(events, gap):
    """The stream with the odometry of one control stretched by ``gap`` seconds mid-run (every
    later event shifted by ``gap``): a log whose odometry stops and resumes."""
    i0 = next(i for i, e in enumerate(events) if isinstance(e, Control) and i > len(events) // 2)
    out = list(events[:i0]) + [replace(events[i0], t=events[i0].t + gap, dt=events[i0].dt + gap)]
    return out + [replace(e, t=e.t + gap) for e in events[i0 + 1:]]


def mean_error(est):
    return float(np.mean(xy_errors(est.times, est.poses, SIM.gt_times, SIM.gt_poses)))


def assert_one_line_error(exc_info, name):
    msg = str(exc_info.value)
    assert "\n" not in msg and msg.startswith(f"{name}: ") and "np.float64" not in msg


# -- over-confident line covariances -----------------------------------------------------------

def test_lines_over_confident_by_1e12_are_refused_at_the_event():
    """R x 1e-12 (sigma 1e6 times too small, below the sigma floor of linegraph.limits): the
    observation itself is refused, in one line, before any backend sees it."""
    obs = next(o for ev in SIM.events if isinstance(ev, LineScan) for o in ev.lines)
    with pytest.raises(DataError, match="below the floor") as info:
        replace(obs, R=obs.R * 1e-12)
    assert "\n" not in str(info.value) and "np.float64" not in str(info.value)


@pytest.mark.parametrize("name", LINE_BACKENDS)
def test_lines_over_confident_by_1e8_are_refused(name):
    """Before: with R x 1e-12 the EKF ended kilometres away with P indefinite, the UKF 9 m off,
    both exit 0; the graphs gave GTSAM's multi-line message. R x 1e-8 passes the sigma floor,
    and every backend stops at a named keyframe."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning on the way either
        with pytest.raises(DataError, match=KEYFRAME) as info:
            run(make_backend(name, BackendConfig(), START), scaled_R(SIM.events, 1e-8))
    assert_one_line_error(info, name)
    if name in FILTERS:
        assert "NIS" in str(info.value) and "over-confident" in str(info.value)
    else:
        assert "singular" in str(info.value)


@pytest.mark.parametrize("name", FILTERS)
def test_the_nis_gate_is_what_stops_over_confident_filters(name):
    """R x 1e-4 (sigma 100 times too small): refused at the first 100-sigma innovation; with the
    gate off (max_nis = inf) the same run goes through. R x 1e-2 stays under the gate and the
    filter still ends well below dead reckoning's error (stated bound: no worse than DR)."""
    with pytest.raises(DataError, match="max_nis"):
        run(make_backend(name, BackendConfig(), START), scaled_R(SIM.events, 1e-4))
    ungated = BackendConfig(filter=FilterConfig(max_nis=np.inf))
    assert np.all(np.isfinite(run(make_backend(name, ungated, START), scaled_R(SIM.events, 1e-4)).estimate.poses))
    dr = mean_error(run(make_backend("dr", BackendConfig(), START), SIM.events).estimate)
    est = run(make_backend(name, BackendConfig(), START), scaled_R(SIM.events, 1e-2)).estimate
    assert mean_error(est) < 0.7 * dr            # measured 0.48 m against DR's 0.82 m


def test_max_nis_must_be_positive():
    with pytest.raises(ConfigError, match="max_nis"):
        FilterConfig(max_nis=0.0)


def test_single_model_is_not_gated():
    """The naive model's innovation is wrong by pi in configurations 2-4 by construction (NIS
    up to 5e4 on this stream); it is kept to show the divergence, so the gate skips it."""
    cfg = BackendConfig(filter=FilterConfig(observation_model="single"))
    est = run(make_backend("ekf", cfg, START), SIM.events).estimate
    assert mean_error(est) > 1.0 > mean_error(run(make_backend("ekf", BackendConfig(), START), SIM.events).estimate)


def test_over_confident_compass_is_refused():
    f = make_backend("ekf")
    f.predict(Control(0.1, 0.1, np.array([0.5, 0.0, 0.0]), np.eye(3) * 1e-4))
    f.update(LineScan(0.1))
    with pytest.raises(DataError, match=r"ekf: the heading at t=0.2 after keyframe 0 \(t=0.1\): the compass "
                                        r"innovation has NIS 1.23e\+04"):
        f.heading(Heading(0.2, np.pi / 2, 1e-2))
    assert f.x[2] == 0.0  # refused before it was applied


# -- huge time gap -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", LINE_BACKENDS)
def test_a_huge_time_gap_is_refused(name):
    """A control held for 3000 s (within the events' 3600-s limit; a 1e6-s one is refused by the
    Control itself) adds a heading standard deviation of 60 rad. Before: the EKF ended
    non-finite (filter-slam) or 1e74 m away (loop), the UKF's wrapped sigma points hid the loss;
    now every line backend stops there with the cause."""
    with pytest.raises(DataError, match="heading standard deviation of 60.2[0-9]* rad") as info:
        run(make_backend(name, BackendConfig(), START), with_gap(SIM.events, 3000.0))
    assert_one_line_error(info, name)
    assert "gap in the odometry" in str(info.value)
    assert ("after keyframe" if name in FILTERS else "keyframe") in str(info.value)


def test_dead_reckoning_integrates_a_gap():
    """Dead reckoning is the reference and integrates what the odometry says, gap included."""
    est = run(make_backend("dr", BackendConfig(), START), with_gap(SIM.events, 3000.0)).estimate
    assert np.all(np.isfinite(est.poses)) and np.all(np.isfinite(est.pose_cov))


def test_a_short_gap_is_used():
    """A 10 s gap (heading sd +0.2 rad, well under the 1 rad limit): the filters carry on and
    end near the factor graph's answer on the same stream."""
    events = with_gap(SIM.events, 10.0)
    ref = run(make_backend("batch", BackendConfig(), START), events).estimate.poses[-1]
    for name in FILTERS:
        pose = run(make_backend(name, BackendConfig(), START), events).estimate.poses[-1]
        assert np.hypot(*(pose[:2] - ref[:2])) < 0.3
    assert 10.0 * float(np.sqrt(SIM.events[0].Q[2, 2])) < HEADING_SD_MAX / 2


def test_a_wide_prior_on_psi_is_not_a_gap():
    """Only the odometry's share counts: a prior of 3 rad on psi that a compass then fixes is valid."""
    f = make_backend("ukf", BackendConfig(initial_sigma=(1e-2, 1e-2, 3.0)))
    f.predict(Control(0.1, 0.1, np.array([0.5, 0.0, 0.0]), np.eye(3) * 1e-4))
    f.heading(Heading(0.1, 0.2, 0.01))
    f.update(LineScan(0.1))
    assert abs(f.x[2] - 0.2) < 0.01


# -- NaN / inf / overflow reaching the estimate -------------------------------------------------

@pytest.mark.parametrize("name", FILTERS)
def test_nan_reaching_a_filter_update_is_refused(name, monkeypatch):
    """A NaN residual (whatever produced it) never reaches the state: its NIS is not finite."""
    module, fn = (ekf_module, "linearise") if name == "ekf" else (ukf_module, "residual")
    real, calls = getattr(module, fn), []

    def poisoned(*args, **kwargs):
        out = real(*args, **kwargs)
        calls.append(1)
        if len(calls) == 25:
            out = (out[0] * np.nan,) + tuple(out[1:]) if isinstance(out, tuple) else out * np.nan
        return out

    monkeypatch.setattr(module, fn, poisoned)
    b = make_backend(name, BackendConfig(), START)
    with pytest.raises(DataError, match="NIS nan") as info:
        for ev in SIM.events:
            feed(b, ev)
    assert_one_line_error(info, name)
    assert np.all(np.isfinite(b.x)) and np.all(np.isfinite(b.P))


@pytest.mark.parametrize("name", FILTERS)
def test_an_absurd_line_covariance_is_an_error_not_a_warning(name):
    """One line with R = 1e300 I. Before: the EKF overflowed with 500 RuntimeWarnings and ended
    with a non-finite pose, exit 0. Now the observation is refused where it is made (its
    standard deviation is above the ceiling of linegraph.limits), in one line, before the
    filter (``name``) could see it."""
    k = next(i for i, e in enumerate(SIM.events) if isinstance(e, LineScan) and e.lines)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DataError, match="above the ceiling") as info:
            replace(SIM.events[k].lines[0], R=np.eye(2) * 1e300)
    assert "\n" not in str(info.value)


def test_overflow_in_dead_reckoning_is_an_error():
    b = make_backend("dr")
    b.update(LineScan(0.0))
    b.P = np.eye(3) * 1e308                      # an already absurd state: the next step overflows
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(DataError, match=r"dr: the control at t=0.1 \(dt=0.1 s\) after keyframe 0 \(t=0\): "
                                            r"floating-point overflow"):
            b.predict(Control(0.1, 0.1, np.array([10.0, 0.0, 0.1]), np.eye(3)))


@pytest.mark.parametrize("name", ["isam2", "batch"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_factor_with_a_non_finite_error_is_refused(name, bad, monkeypatch):
    """A line factor whose error turns NaN / inf (whatever the factor's own checks let through).
    Before: batch's Levenberg-Marquardt met an inf error, accepted no step and returned its
    initial values, exit 0 (iSAM2: a multi-line "singular" message). Now both name it."""
    import gtsam

    from linegraph.line_model import linearise

    count = [0]

    def poisoned_factor(pose_key, landmark_key, measured, noise, anchor=None):
        # batch: one factor per line; the 40th is poisoned (its error need only be non-finite)
        count[0] += 1
        if count[0] != 40:
            return LineFactor(pose_key, landmark_key, measured, noise, anchor=anchor)

        def error(this, values, H):
            p = values.atPose2(this.keys()[0])
            e, Hp, Hl = linearise((p.x(), p.y(), p.theta()), values.atVector(this.keys()[1]), measured)
            if H is not None:
                H[0], H[1] = np.ascontiguousarray(Hp), np.ascontiguousarray(Hl)
            return e + np.array([bad, 0.0])

        return gtsam.CustomFactor(noise, [pose_key, landmark_key], error)

    def poisoned_group(pose_key, landmark_keys, measured, covariances, robust=None, anchors=None):
        # iSAM2: one factor per keyframe; the 20th is the real one with a non-finite error added
        count[0] += 1
        real = KeyframeLinesFactor(pose_key, landmark_keys, measured, covariances, robust, anchors)
        if count[0] != 20:
            return real
        keys = list(real.keys())

        def error(this, values, H):
            if H is not None:
                A, _ = real.linearize(values).jacobian()  # columns: the pose's 3, then 2 a landmark
                for i, (a, b) in enumerate(zip([0, *range(3, A.shape[1], 2)], range(3, A.shape[1] + 1, 2))):
                    H[i] = np.ascontiguousarray(A[:, a:b])
            e = real.unwhitenedError(values)
            return e + np.where(np.arange(len(e)) == 0, bad, 0.0)

        return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(2 * len(measured)), keys, error)

    monkeypatch.setattr(graph_module, "LineFactor", poisoned_factor)
    monkeypatch.setattr(graph_module, "KeyframeLinesFactor", poisoned_group)
    with pytest.raises(DataError, match=KEYFRAME) as info:
        run(make_backend(name, BackendConfig(), START), SIM.events)
    assert_one_line_error(info, name)
    expected = r"the factor on x\d+(, l\d+)+ has a non-finite error" if name == "isam2" else "graph error is (nan|inf)"
    assert info.match(expected)


# -- covariance health ----------------------------------------------------------------------------

def test_a_covariance_that_lost_positive_definiteness_is_named():
    f = make_backend("ekf")
    R = np.diag([1e-3, 1e-4])
    f.update(LineScan(1.0, (LineObservation.from_segment(Segment(5.0, 0.0, 4.0, 0.0), R),)))
    f.P[3, 3] = -1e-3                            # a landmark variance gone negative
    with pytest.raises(DataError, match=r"ekf: keyframe 1 \(t=2\): the state covariance is not positive definite"):
        f.update(LineScan(2.0))


def test_an_innovation_covariance_that_is_not_positive_definite_is_refused_not_repaired():
    P = np.diag([1e-2, 1e-2, 1e-2, -1.0, 1e-2])   # a landmark variance gone negative
    with pytest.raises(DataError, match="innovation covariance S = H P H\\^T \\+ R is not positive definite"):
        kalman_update(np.zeros(5), P, np.arange(5), np.array([[0.0, 0.0, 0.0, 1.0, 0.0]]), np.zeros(1),
                      np.array([[1e-2]]))


def test_round_off_is_floored_and_the_run_goes_on():
    f = make_backend("ukf")
    R = np.diag([1e-3, 1e-4])
    f.update(LineScan(1.0, (LineObservation.from_segment(Segment(5.0, 0.0, 4.0, 0.0), R),)))
    w, V = np.linalg.eigh(f.P)
    w[0] = -1e-3 * ROUND_OFF * w[-1]             # what a long run of downdates can leave behind
    f.P = (V * w) @ V.T
    f.update(LineScan(2.0))                      # invisible to the per-keyframe O(N) check ...
    f.finish()                                   # ... the full one at the end floors it
    assert np.linalg.eigvalsh(f.P)[0] > 0 and np.allclose(f.P, (V * np.abs(w)) @ V.T, atol=1e-12)


# -- properties of the pieces (hypothesis) -----------------------------------------------------------

def _spd(rng, n, log_cond):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    P = (Q * np.logspace(-log_cond, 0, n)[rng.permutation(n)]) @ Q.T
    return 0.5 * (P + P.T)


def _assert_spd(P):
    assert np.all(np.isfinite(P)) and np.array_equal(P, P.T)
    np.linalg.cholesky(P)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(4, 12), m=st.integers(1, 2), log_cond=st.floats(0, 8),
       r_scale=st.floats(-8, 2))
def test_kalman_update_keeps_the_covariance_symmetric_positive_definite(seed, n, m, log_cond, r_scale):
    rng = np.random.default_rng(seed)
    P = _spd(rng, n, log_cond)
    cols = np.sort(rng.choice(n, size=min(n, 5), replace=False))
    Hc = rng.normal(size=(m, len(cols)))
    R = _spd(rng, m, 2) * 10.0 ** r_scale
    x, nu = rng.normal(size=n), rng.normal(size=m)
    x2, P2, d2 = kalman_update(x, P, cols, Hc, nu, R)
    _assert_spd(P2)
    assert np.all(np.isfinite(x2)) and np.isfinite(d2) and d2 >= 0
    H = np.zeros((m, n))
    H[:, cols] = Hc
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    I_KH = np.eye(n) - K @ H
    joseph = I_KH @ P @ I_KH.T + K @ R @ K.T
    assert np.allclose(P2, joseph, rtol=1e-6, atol=1e-9 * np.abs(P).max())
    assert np.linalg.eigvalsh(P - P2)[0] >= -1e-9 * np.abs(P).max()   # an update only removes uncertainty


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), r=st.integers(1, 6), extra=st.integers(0, 40), spread=st.floats(1e-4, 2.0))
def test_ut_moments_are_a_symmetric_psd_covariance(seed, r, extra, spread):
    rng = np.random.default_rng(seed)
    d = 3
    _, W0m, W0c, Wi, _ = ut_weights(r + extra, None)
    Y0 = rng.uniform(-np.pi, np.pi, d)
    Yp, Ym = Y0 + spread * rng.normal(size=(r, d)), Y0 + spread * rng.normal(size=(r, d))
    mean, cov, _, _ = ut_moments(Y0, Yp.copy(), Ym.copy(), [2], W0m, W0c, Wi)
    assert np.all(np.isfinite(mean)) and -np.pi <= mean[2] <= np.pi
    assert np.allclose(cov, cov.T, atol=1e-15) and np.linalg.eigvalsh(cov)[0] >= -1e-12 * max(1.0, cov.max())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n_landmarks=st.integers(1, 4), log_cond=st.floats(0, 6),
       noise=st.floats(0.0, 3.0))
def test_ukf_update_keeps_the_covariance_symmetric_positive_definite(seed, n_landmarks, log_cond, noise):
    """``P - K P_zz K^T`` (symmetrised) on random well- to ill-conditioned states: symmetric,
    positive definite, finite, never more uncertain."""
    rng = np.random.default_rng(seed)
    n = 3 + 2 * n_landmarks
    f = make_backend("ukf")
    f.x = np.concatenate([[0.0, 0.0, rng.uniform(-np.pi, np.pi)], np.tile([5.0, 0.3], n_landmarks)])
    f.x[3::2] += rng.uniform(0, 5, n_landmarks)
    f.x[4::2] = rng.uniform(-np.pi, np.pi, n_landmarks)
    f.P = _spd(rng, n, log_cond) * 1e-3
    j = int(rng.integers(n_landmarks))
    s = f.slots(j)
    R = np.diag([0.05 ** 2, np.deg2rad(1.0) ** 2])
    z = expected(f.x[:3], f.x[s]) + noise * np.sqrt(np.diag(R)) * rng.normal(size=2)
    z[1] = wrap_angle(z[1])
    P0 = f.P.copy()
    f._update_line(LineObservation(z, R, Segment(z[0], z[1], 1.0, 0.0)), j)
    _assert_spd(f.P)
    assert np.all(np.isfinite(f.x))
    assert np.linalg.eigvalsh(P0 - f.P)[0] >= -1e-9 * np.abs(P0).max()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n=st.integers(2, 12), log_negative=st.floats(-16, 0))
def test_the_eigenvalue_floor_repairs_round_off_only(seed, n, log_negative):
    rng = np.random.default_rng(seed)
    P = _spd(rng, n, 4)
    w, V = np.linalg.eigh(P)
    w[0] = -(10.0 ** log_negative) * w[-1]
    bad = 0.5 * ((V * w) @ V.T + ((V * w) @ V.T).T)
    if 10.0 ** log_negative <= 0.5 * ROUND_OFF:
        fixed = floor_eigenvalues(bad)
        assert np.linalg.eigvalsh(fixed)[0] >= 0.5 * EIG_FLOOR * w[-1] and np.allclose(fixed, bad, atol=1e-8 * w[-1])
    elif 10.0 ** log_negative >= 2 * ROUND_OFF:
        with pytest.raises(DataError, match="not positive definite"):
            floor_eigenvalues(bad)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), n_landmarks=st.integers(0, 5), where=st.integers(0, 100),
       bad=st.sampled_from([np.nan, np.inf, -np.inf]), in_x=st.booleans())
def test_a_non_finite_state_never_passes_the_keyframe_check(seed, n_landmarks, where, bad, in_x):
    rng = np.random.default_rng(seed)
    n = 3 + 2 * n_landmarks
    x, P = rng.normal(size=n), _spd(rng, n, 3)
    if in_x:
        x[where % n] = bad
    else:
        P[where % n, where % n] = bad
    with pytest.raises(DataError, match="non-finite"):
        checked_state(x, P)


def test_score_splits_into_first_and_second_half():
    from linegraph.evaluation.evaluate import score
    from linegraph.recording import Evaluation, Truth

    t = np.arange(10.0)
    truth = Truth(t, np.zeros((10, 3)))
    est = np.zeros((10, 3))
    est[:, 0] = np.where(t < 5, 1.0, 3.0)  # 1 m off before t = 5 s, 3 m from then on
    stats = score(t, est, truth, Evaluation(split_at=5.0)).stats
    assert stats["xy_error_first_half_mean"] == pytest.approx(1.0)
    assert stats["xy_error_second_half_mean"] == pytest.approx(3.0)
    assert stats["xy_error_mean"] == pytest.approx(2.0)
    assert "xy_error_first_half_mean" not in score(t, est, truth, Evaluation()).stats


def test_score_full_fit_removes_the_rotation_a_short_window_leaves():
    from linegraph.evaluation.evaluate import score
    from linegraph.recording import Evaluation, Truth

    t = np.arange(50.0)
    truth = np.column_stack([t, np.zeros(50), np.zeros(50)])  # 1 m/s along x
    a = np.deg2rad(2.0)
    est = truth.copy()
    est[:, 0], est[:, 1] = np.cos(a) * t, np.sin(a) * t      # the same path, turned 2 deg
    est[:3, 1] += [-0.1, 0.0, 0.1]                             # noise that turns the short window
    stats = score(t, est, Truth(t, truth), Evaluation(align_window=2.0)).stats
    assert stats["xy_error_max"] > 1.0                         # the window's fit misses the turn
    assert stats["xy_error_full_fit_max"] < 0.15               # a fit over everything finds it (0.1: the noise)
    assert "xy_error_full_fit_mean" not in score(t, est, Truth(t, truth), Evaluation()).stats


def test_score_whole_fit_is_the_record_and_the_window_fit_the_drift_view():
    from linegraph.evaluation.evaluate import FIT_WHOLE, score
    from linegraph.recording import Evaluation, Truth

    t = np.arange(50.0)
    truth = np.column_stack([t, np.zeros(50), np.zeros(50)])  # 1 m/s along x
    a = np.deg2rad(2.0)
    est = truth.copy()
    est[:, 0], est[:, 1] = np.cos(a) * t, np.sin(a) * t      # the same path, turned 2 deg
    est[:3, 1] += [-0.1, 0.0, 0.1]                             # noise that turns the short window
    sc = score(t, est, Truth(t, truth), Evaluation(align_window=2.0, split_at=25.0, whole_fit=True))
    assert sc.fit == FIT_WHOLE and sc.n_fit == 50 and sc.n_window == 3
    assert sc.stats["xy_error_max"] < 0.15                     # the record: a fit over everything finds the turn
    assert sc.stats["xy_error_window_fit_max"] > 1.0           # the drift view: the window's fit misses it
    assert sc.stats["xy_error_window_fit_second_half_max"] > 1.0
    assert np.degrees(np.arctan2(sc.R[1, 0], sc.R[0, 0])) == pytest.approx(-2.0, abs=0.1)
    assert not any("full_fit" in k for k in sc.stats)          # full_fit only ever beside a window fit
    # the record equals the window-free whole fit: the window changes only what is beside it
    alone = score(t, est, Truth(t, truth), Evaluation(whole_fit=True)).stats
    assert alone["xy_error_mean"] == sc.stats["xy_error_mean"]
    assert not any("window_fit" in k for k in alone)


def test_fit_rotation_sd_is_residual_over_spread():
    from linegraph.evaluation.evaluate import fit_rotation_sd_deg

    g = np.array([[-10.0, 0.0], [10.0, 0.0], [0.0, -10.0], [0.0, 10.0]])
    e = np.array([[0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5]])  # 0.5 m per axis
    sd = fit_rotation_sd_deg(g + e, g, np.ones(4, bool))
    assert sd == pytest.approx(np.degrees(0.5 / np.sqrt(400.0)))
    assert fit_rotation_sd_deg(g, g, np.ones(4, bool)) == 0.0
    assert fit_rotation_sd_deg(g[:1], g[:1], np.ones(1, bool)) == float("inf")
