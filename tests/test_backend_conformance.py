"""Conformance of every backend to the one interface, on the same small problems.

In the style of parametrised updater tests: each backend (dr, isam2, batch, ekf, ukf) gets the
same event streams and must (1) expose the same interface with consistent beliefs, (2) refuse
the same bad input with the same error types, (3) agree with the batch (full smoothing)
answer within the tolerance stated for it below, (4) report every line it uses to observers,
and (5) reduce to dead reckoning when the sonar sees nothing.
"""

from dataclasses import replace

import numpy as np
import pytest

from linegraph.estimation.backends import BACKEND_NAMES, Backend, BackendConfig, BackendObserver, FilterConfig, make_backend
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle
from linegraph.apps.pipeline import feed, run
from linegraph.sources.sim.scenario import scenario_from_map, simulate
from linegraph.sources.sim.world import map_from_dict
from linegraph.stream import Control, LineScan

LINE_BACKENDS = ("isam2", "batch", "ekf", "ukf")

#: stated agreement with batch on the final pose (m) and on every landmark line (max |d rho| m,
#: |d theta| rad). iSAM2 solves the same graph incrementally; the filters linearise once per
#: update, so they are allowed more. (Measured on these problems: iSAM2 <= 2.4 mm / 0.9 mm,
#: EKF/UKF <= 4.4 mm / 1.3 mm.)
TOLERANCE = {"isam2": (0.005, 0.002), "batch": (0.0, 0.0), "ekf": (0.01, 0.003), "ukf": (0.01, 0.003)}


def small_problem(compass: bool):
    """A 16 m x 10 m room with an interior wall; 24 s of driving with a left turn."""
    room = [[-2, -4, 14, -4], [14, -4, 14, 6], [14, 6, -2, 6], [-2, 6, -2, -4], [5, 1.5, 8, 1.5]]
    legs = [{"duration": 10.0, "v": 0.5}, {"duration": 6.0, "v": 0.5, "omega": 0.2618}, {"duration": 8.0, "v": 0.5}]
    d = {"name": "conformance", "segments": room, "trajectory": {"start": [0.0, 0.0, 0.0], "dt": 0.1, "legs": legs},
         "sensor": {"max_range": 12.0, "fov_deg": 120.0, "sigma_rho": 0.03, "sigma_theta_deg": 0.5, "period": 1.0},
         "noise": {"sigma_v": 0.05, "sigma_vy": 0.05, "sigma_omega_deg": 1.0}}
    if compass:
        d["compass"] = {"sigma_deg": 2.0, "period": 1.0}
    return scenario_from_map(map_from_dict(d))


PROBLEMS = {(c, s): simulate(small_problem(c), seed=s) for c in (False, True) for s in (2, 4)}


@pytest.fixture(scope="module")
def batch_answers():
    return {key: run(make_backend("batch"), sim.events).estimate for key, sim in PROBLEMS.items()}


class Recorder(BackendObserver):
    def __init__(self):
        self.lines = []

    def on_line(self, k, landmark_id, observation, new):
        self.lines.append((k, landmark_id, new))


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_interface_and_consistent_beliefs(name):
    sim = PROBLEMS[(True, 2)]
    b = make_backend(name, BackendConfig(), sim.scenario.start)
    assert isinstance(b, Backend) and b.name == name
    for ev in sim.events:
        feed(b, ev)
        if isinstance(ev, LineScan):
            belief, est = b.pose_belief(), b.estimate()
            assert belief.pose.shape == (3,) and belief.cov.shape == (3, 3)
            assert np.array_equal(belief.pose, est.poses[-1])
            assert np.allclose(belief.cov, est.pose_cov, atol=1e-15) and np.allclose(belief.cov, belief.cov.T)
            assert np.all(np.linalg.eigvalsh(belief.cov) > 0)
            assert est.times[-1] == ev.t and np.all(np.diff(est.times) > 0)
            assert est.poses.shape == (len(est.times), 3) and np.all(np.isfinite(est.poses))
    final = b.finish()
    assert len(final.times) >= len(sim.scan_times)
    for lm in final.landmarks:
        assert lm.line.shape == (2,) and lm.line[0] >= 0 and lm.cov.shape == (2, 2)
        assert np.all(np.linalg.eigvalsh(lm.cov) > 0) and lm.n_obs >= 1


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_reading_the_estimate_changes_nothing(name):
    sim = PROBLEMS[(False, 4)]
    quiet = run(make_backend(name), sim.events).estimate
    b = make_backend(name)
    for ev in sim.events:
        feed(b, ev)
        b.estimate()
        b.pose_belief()
    assert np.array_equal(b.finish().poses, quiet.poses)


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_same_errors_on_bad_input(name):
    sim = PROBLEMS[(False, 2)]
    events = list(sim.events)
    k = next(i for i, e in enumerate(events) if isinstance(e, LineScan) and i > 20)
    events[k], events[k - 5] = events[k - 5], events[k]
    with pytest.raises(DataError, match="earlier than"):
        run(make_backend(name), events)
    with pytest.raises(DataError, match="initial_pose"):
        make_backend(name, BackendConfig(), (0.0, np.nan, 0.0))
    with pytest.raises(ConfigError):
        make_backend(name, FilterConfig())
    with pytest.raises(DataError, match="not a stream event"):
        feed(make_backend(name), ("control", 1.0))
    with pytest.raises(DataError):
        feed(make_backend(name), Control(1.0, 0.1, np.array([np.inf, 0.0, 0.0]), np.eye(3)))


def test_unknown_backend_and_bad_settings():
    with pytest.raises(ConfigError, match="unknown backend"):
        make_backend("kalman-magic")
    for bad in ({"initial_sigma": (0.0, 1.0, 1.0)}, {"robust": "tukey"}, {"min_observations": 0}):
        with pytest.raises(ConfigError):
            BackendConfig(**bad)


@pytest.mark.parametrize("name", LINE_BACKENDS)
@pytest.mark.parametrize("key", sorted(PROBLEMS))
def test_agrees_with_the_batch_answer(name, key, batch_answers):
    ref, est = batch_answers[key], run(make_backend(name), PROBLEMS[key].events).estimate
    pose_tol, line_tol = TOLERANCE[name]
    assert np.hypot(*(est.poses[-1, :2] - ref.poses[-1, :2])) <= pose_tol
    assert abs(wrap_angle(est.poses[-1, 2] - ref.poses[-1, 2])) <= max(line_tol, 1e-12)
    assert sorted(lm.id for lm in est.landmarks) == sorted(lm.id for lm in ref.landmarks)
    ref_lines = {lm.id: lm.line for lm in ref.landmarks}
    for lm in est.landmarks:
        d = lm.line - ref_lines[lm.id]
        assert abs(d[0]) <= line_tol and abs(wrap_angle(d[1])) <= line_tol


@pytest.mark.parametrize("name", LINE_BACKENDS)
def test_every_line_used_reaches_the_observers(name):
    sim = PROBLEMS[(True, 4)]
    rec = Recorder()
    b = make_backend(name)
    b.add_observer(rec)
    est = run(b, sim.events).estimate
    n_lines = sum(len(ev.lines) for ev in sim.events if isinstance(ev, LineScan))
    assert len(rec.lines) == n_lines  # every line either updates a landmark or starts one
    created = [j for _, j, new in rec.lines if new]
    assert sorted(created) == list(range(len(created)))
    assert sorted(lm.id for lm in est.landmarks) == created
    assert sum(lm.n_obs for lm in est.landmarks) == n_lines


#: stated agreement with dead reckoning when no line is seen (m): the UKF's mean of the arc
#: motion is not the motion of its mean (second-order shift, 2.2 mm over 24 s here)
DR_TOLERANCE = {"isam2": 1e-3, "batch": 1e-3, "ekf": 1e-9, "ukf": 5e-3}


@pytest.mark.parametrize("name", LINE_BACKENDS)
@pytest.mark.parametrize("compass", [False, True])
def test_without_lines_every_backend_is_dead_reckoning(name, compass):
    """With no line seen, the latest pose is dead reckoning's (compass fused); so is the whole
    trajectory, except that a smoother with a compass also corrects the past poses."""
    sim = PROBLEMS[(compass, 2)]
    blind = [replace(ev, lines=()) if isinstance(ev, LineScan) else ev for ev in sim.events]
    dr = run(make_backend("dr"), blind).estimate
    est = run(make_backend(name), blind).estimate
    poses = est.poses[-len(dr.poses):]  # the factor graphs also keep the start pose
    assert not est.landmarks
    compare = slice(-1, None) if compass and name in ("isam2", "batch") else slice(None)
    tol = DR_TOLERANCE[name]
    assert np.max(np.hypot(*(poses[compare, :2] - dr.poses[compare, :2]).T)) < tol
    assert np.max(np.abs(wrap_angle(poses[compare, 2] - dr.poses[compare, 2]))) < max(tol, 1e-6)


@pytest.fixture(scope="module")
def finished():
    """Every backend at the end of the same problem: (backend, its final estimate)."""
    sim = PROBLEMS[(True, 2)]
    out = {}
    for name in BACKEND_NAMES:
        b = make_backend(name)
        out[name] = (b, run(b, sim.events).estimate)
    return out


def _block(J, i):
    return J[3 + 2 * i:5 + 2 * i, 3 + 2 * i:5 + 2 * i]


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_the_joint_covariance_is_the_estimates_in_world_coordinates(name, finished):
    """(3 + 2N)-square, symmetric, positive semi-definite; its pose block is the estimate's
    pose covariance and each landmark block that landmark's covariance in the estimate (the
    filters' are slices of one matrix: equal to round-off; the graphs' one joint marginal
    against separate marginals: within 1e-12 relative)."""
    b, est = finished[name]
    ids = [lm.id for lm in est.landmarks]
    assert (len(ids) >= 3) == (name != "dr")
    J = b.pose_landmark_covariance(ids)
    assert J.shape == (3 + 2 * len(ids),) * 2
    assert np.allclose(J, J.T, rtol=0.0, atol=1e-15) and np.linalg.eigvalsh(J).min() >= 0.0
    assert np.allclose(J[:3, :3], est.pose_cov, rtol=1e-12, atol=0.0)
    for i, lm in enumerate(est.landmarks):
        assert np.allclose(_block(J, i), lm.cov, rtol=1e-12, atol=1e-18)
    if ids:
        assert np.abs(J[:3, 3:]).max() > 1e-6  # the pose-landmark terms the marginals leave out


@pytest.mark.parametrize("name", LINE_BACKENDS)
def test_the_joint_covariance_follows_the_order_of_the_ids(name, finished):
    b, est = finished[name]
    ids = [lm.id for lm in est.landmarks]
    J = b.pose_landmark_covariance(ids)
    order = np.random.default_rng(5).permutation(len(ids))
    Jp = b.pose_landmark_covariance([ids[i] for i in order])
    rows = np.concatenate([np.arange(3), (3 + 2 * order[:, None] + np.arange(2)).ravel()])
    assert np.allclose(Jp, J[np.ix_(rows, rows)], rtol=1e-12, atol=1e-18)
    sub = b.pose_landmark_covariance(ids[1:2])  # a subset is the same blocks
    assert np.allclose(sub, J[np.ix_([0, 1, 2, 5, 6], [0, 1, 2, 5, 6])], rtol=1e-12, atol=1e-18)
    assert np.allclose(b.pose_landmark_covariance([]), est.pose_cov, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("name", BACKEND_NAMES)
def test_an_unknown_landmark_id_is_refused_by_name(name, finished):
    b, est = finished[name]
    ids = [lm.id for lm in est.landmarks]
    unknown = max(ids, default=-1) + 1
    with pytest.raises(DataError, match=f"{name}: pose_landmark_covariance: no landmark {unknown} in the estimate"):
        b.pose_landmark_covariance(ids[:1] + [unknown])
    with pytest.raises(DataError, match="no landmark -1"):
        b.pose_landmark_covariance([-1])
    with pytest.raises(DataError, match="takes landmark ids"):
        b.pose_landmark_covariance([1.5])
    if ids:
        with pytest.raises(DataError, match=f"landmark {ids[0]} given twice"):
            b.pose_landmark_covariance([ids[0], ids[0]])


#: stated agreement of batch's joint covariance with iSAM2's on the same problem: every entry
#: within 0.05 of sqrt(C_ii C_jj) (correlations within 0.05) and every variance within 1 %.
#: iSAM2 keeps the linearisation points its relinearisation threshold left; batch relinearises
#: all at its optimum. (Measured on the four small problems: <= 0.024 and <= 0.16 %.)
JOINT_TOLERANCE = (0.05, 0.01)


@pytest.mark.parametrize("key", sorted(PROBLEMS))
def test_batch_joint_covariance_agrees_with_isam2s(key):
    joints = {}
    for name in ("isam2", "batch"):
        b = make_backend(name)
        est = run(b, PROBLEMS[key].events).estimate
        ids = [lm.id for lm in est.landmarks]
        joints[name] = b.pose_landmark_covariance(ids)
    Ji, Jb = joints["isam2"], joints["batch"]
    scale = np.sqrt(np.outer(np.diag(Ji), np.diag(Ji)))
    assert np.abs(Jb - Ji).max(initial=0.0) > 0.0  # two solvers, not one answer read twice
    assert np.all(np.abs(Jb - Ji) <= JOINT_TOLERANCE[0] * scale)
    assert np.all(np.abs(np.diag(Jb) / np.diag(Ji) - 1.0) <= JOINT_TOLERANCE[1])


def test_batch_gives_the_joint_covariance_only_right_after_a_solve():
    """Between solves batch's latest pose has only the odometry's predicted covariance: no
    joint marginal (None); right after a solve, the joint marginal of that solve."""
    sim = PROBLEMS[(False, 2)]
    b = make_backend("batch", BackendConfig(graph=replace(BackendConfig().graph, batch_every=5)))
    seen = {True: 0, False: 0}
    for ev in sim.events:
        feed(b, ev)
        if isinstance(ev, LineScan):
            est = b.estimate()
            ids = [lm.id for lm in est.landmarks]
            J = b.pose_landmark_covariance(ids)
            solved = b.k % 5 == 0
            seen[solved] += 1
            assert (J is not None) == solved
            if solved:
                assert np.allclose(J[:3, :3], est.pose_cov, rtol=1e-12, atol=0.0)
                for i, lm in enumerate(est.landmarks):  # mid-run too, the estimate's are the marginals
                    assert np.allclose(_block(J, i), lm.cov, rtol=1e-12, atol=1e-18)
    assert seen[True] >= 3 and seen[False] >= 10


def test_batch_mid_run_landmark_covariances_are_no_placeholder():
    """Between solves each landmark's covariance is its marginal at the last solve, or the
    documented stand-in for one made since: never the identity a new landmark starts with."""
    b = make_backend("batch", BackendConfig(graph=replace(BackendConfig().graph, batch_every=5)))
    covs = []
    for ev in PROBLEMS[(False, 2)].events:
        feed(b, ev)
        if isinstance(ev, LineScan):
            covs += [lm.cov for lm in b.estimate().landmarks]
    assert covs and not any(np.allclose(c, np.eye(2)) for c in covs)
    assert max(float(c[0, 0]) for c in covs) <= 0.5 ** 2 + 1e-12
