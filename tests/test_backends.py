"""Factor-graph backends, dead reckoning and association on simulated streams."""

from dataclasses import replace

import numpy as np
import pytest

from linegraph.estimation.backends import make_backend
from linegraph.estimation.backends.association import AssociationConfig, associate
from linegraph.estimation.backends import BackendConfig, GraphConfig
from linegraph.errors import ConfigError, DataError
from linegraph.apps.pipeline import read_tum
from linegraph.geometry import Segment
from linegraph.apps.jobs.simulate import SimulateConfig, run_simulation
from linegraph.apps.pipeline import run
from linegraph.sources.sim.scenario import load_scenario, simulate
from linegraph.stream import Control, Landmark, LineObservation, LineScan


@pytest.fixture(scope="module")
def short_sim():
    sc = load_scenario("loop")
    # first lap only, shortened: a small problem
    sc = replace(sc, repeat=1, legs=sc.legs[:4])
    return simulate(sc, seed=7)


def test_isam2_and_batch_agree_on_small_problem(short_sim):
    a = run(make_backend("isam2"), short_sim.events).estimate
    b = run(make_backend("batch"), short_sim.events).estimate
    assert a.poses.shape == b.poses.shape
    assert len(a.landmarks) == len(b.landmarks)
    assert np.max(np.abs(a.poses[:, :2] - b.poses[:, :2])) < 0.02
    la = np.array([lm.line for lm in a.landmarks])
    lb = np.array([lm.line for lm in b.landmarks])
    assert np.max(np.abs(la - lb)) < 0.02


def test_graph_beats_dead_reckoning_and_maps_walls():
    sc = load_scenario("loop")
    one_lap = simulate(replace(sc, repeat=1), seed=7)
    est = run(make_backend("isam2"), one_lap.events).estimate
    dr = run(make_backend("dr"), one_lap.events).estimate
    gt = one_lap.scan_poses
    e_graph = np.hypot(*(est.poses[1:, :2] - gt[:, :2]).T)
    e_dr = np.hypot(*(dr.poses[:, :2] - gt[:, :2]).T)
    assert e_graph.mean() < 0.75 * e_dr.mean()
    assert e_graph[-1] < 0.25 * e_dr[-1]  # the loop is closed
    # every mapped landmark lies on a true wall: d_h (10 deg = 1 m) below 0.35, which
    # leaves room for the ~1.5 deg rotation of the whole solution that heading drift
    # before the first loop closure leaves (no compass in this scenario)
    walls = [Segment.from_endpoints(*w) for w in one_lap.scenario.map.segments]
    from linegraph.geometry import line_distance

    for lm in est.landmarks:
        best = min(line_distance(lm.line, [w.rho, w.theta], h=np.deg2rad(10)) for w in walls)
        assert best < 0.35
        assert lm.cov.shape == (2, 2) and np.all(np.linalg.eigvalsh(lm.cov) > 0)


def test_loop_isam2_rmse_third_of_dead_reckoning(tmp_path):
    """The loop arena's must-show: over seeds 1-5 with 10% velocity noise, from the TUM files."""
    rmse = {"isam2": [], "dr": []}
    for seed in range(1, 6):
        for backend in ("isam2", "dr"):
            out = tmp_path / f"{backend}_{seed}"
            run_simulation(SimulateConfig(scenario="loop", backend_name=backend, seed=seed), out=out, plot=False)
            t, p = read_tum(out / "trajectory.tum")
            tg, pg = read_tum(out / "ground_truth.tum")
            assert np.array_equal(t, tg)
            rmse[backend].append(np.sqrt(np.mean(np.sum((p[:, :2] - pg[:, :2]) ** 2, axis=1))))
    assert np.mean(rmse["isam2"]) <= np.mean(rmse["dr"]) / 3.0


def test_association_keeps_collinear_separate_walls_apart():
    R = np.diag([0.02 ** 2, np.deg2rad(1) ** 2])
    # two collinear walls on y = 5 with a 3 m gap, as landmarks in W
    lm_a = Landmark(0, np.array([5.0, np.pi / 2]), np.diag([1e-4, 1e-5]), np.array([[-10.0, 5.0], [-2.0, 5.0]]))
    lm_b = Landmark(1, np.array([5.0, np.pi / 2]), np.diag([1e-4, 1e-5]), np.array([[1.0, 5.0], [9.0, 5.0]]))
    pose = np.array([4.0, 0.0, 0.0])
    cov = np.diag([1e-3, 1e-3, 1e-4])
    # observed from pose: a piece of the line y=5 at world x in [2, 6] -> vehicle x in [-2, 2]
    seg = Segment.from_endpoints([-2.0, 5.0], [2.0, 5.0])
    obs = LineObservation.from_segment(seg, R)
    assert associate(pose, cov, [lm_a, lm_b], [obs]) == [1]
    # the same line far from both extents is a new landmark
    seg_far = Segment.from_endpoints([20.0, 5.0], [25.0, 5.0])
    assert associate(pose, cov, [lm_a, lm_b], [LineObservation.from_segment(seg_far, R)]) == [None]
    # a line 1 m off fails the gate
    seg_off = Segment.from_endpoints([-2.0, 6.0], [2.0, 6.0])
    assert associate(pose, cov, [lm_a, lm_b], [LineObservation.from_segment(seg_off, R)]) == [None]
    assert associate(pose, cov, [], [obs]) == [None]


def test_association_extent_pregate_reads_only_nearby_walls():
    """Along a quay every collinear wall passes the residual pre-gate; the extent pre-gate on
    the stored lines keeps the far ones from being refreshed or gated (a step costs what is
    near, not the map), and a stored line that lags the fresh one still reaches the exact test."""
    R = np.diag([0.02 ** 2, np.deg2rad(1) ** 2])
    quay = np.array([5.0, np.pi / 2])
    # 50 collinear 8 m walls on y = 5, one every 20 m; the vehicle is at x = 4, by wall 0
    ends = [np.array([[x0, 5.0], [x0 + 8.0, 5.0]]) for x0 in np.arange(0.0, 1000.0, 20.0)]
    lms = [Landmark(i, quay.copy(), np.diag([1e-4, 1e-5]), e) for i, e in enumerate(ends)]
    pose, cov = np.array([4.0, 0.0, 0.0]), np.diag([1e-3, 1e-3, 1e-4])
    obs = LineObservation.from_segment(Segment.from_endpoints([-2.0, 5.0], [2.0, 5.0]), R)
    stored = np.array([lm.line for lm in lms])
    refreshed = []
    fresh = lambda i: refreshed.append(i) or lms[i].line  # noqa: E731
    assert associate(pose, cov, lms, [obs], lines=stored, landmark_line=fresh) == [0]
    assert refreshed == [0]
    # the stored line of wall 0 lags by 0.005 rad: still refreshed, and matched on its fresh line
    stored[0, 1] += 0.005
    refreshed.clear()
    assert associate(pose, cov, lms, [obs], lines=stored, landmark_line=fresh) == [0]
    assert refreshed == [0]


def test_sided_association_keeps_a_pillars_far_face_apart():
    """Pier C's failure in small: a 0.8 m pillar's south face is mapped from the south; from
    the north, with a drifted pose, the unmapped north face passes the gate of the south face's
    landmark. Unsided association takes it for that landmark; sided, the vehicle stands behind
    the south face, so the line starts a landmark of its own."""
    from linegraph.estimation.backends.association import behind_faces, front_normal

    R = np.diag([0.05 ** 2, np.deg2rad(2) ** 2])
    south = np.array([0.0, np.pi / 2])                     # the line y = 0, mapped from y = -5
    front = front_normal((0.0, -5.0, 0.0), south)
    lm = Landmark(0, south, np.diag([0.05 ** 2, 1e-4]), np.array([[-0.4, 0.0], [0.4, 0.0]]))
    # from the north (true y = 5): the north face y = 0.8, seen 4.2 m ahead; the estimate has
    # drifted 0.8 m north and is uncertain by 0.5 m, so the line lands on y = 0
    pose, cov = np.array([0.0, 4.2 + 0.8 - 0.8, -np.pi / 2]), np.diag([0.25, 0.25, 1e-3])
    obs = LineObservation.from_segment(Segment.from_endpoints([4.2, -0.4], [4.2, 0.4]), R)
    unsided, sided = AssociationConfig(max_gap=1.0, sided=False), AssociationConfig(max_gap=1.0, sided=True)
    assert associate(pose, cov, [lm], [obs], unsided, fronts=np.array([front])) == [0]
    assert associate(pose, cov, [lm], [obs], sided, fronts=np.array([front])) == [None]
    # from the south the same face is still found, sided or not
    pose_s = np.array([0.0, -4.2, np.pi / 2])
    assert associate(pose_s, cov, [lm], [obs], sided, fronts=np.array([front])) == [0]
    # the test does not depend on the line's form, and an unknown front is never behind
    flipped = np.array([[-south[0], south[1] + np.pi]])
    assert behind_faces(pose, flipped, np.array([front]), 0.5).tolist() == [True]
    assert behind_faces(pose, flipped, np.array([np.nan]), 0.5).tolist() == [False]


def test_gate_probability_changes_threshold():
    assert AssociationConfig(alpha=0.99).threshold > AssociationConfig(alpha=0.95).threshold


def test_out_of_order_timestamps_raise():
    Q = np.eye(3) * 1e-4
    events = [Control(1.0, 0.1, np.array([0.1, 0, 0]), Q), Control(0.5, 0.1, np.array([0.1, 0, 0]), Q)]
    with pytest.raises(DataError, match="earlier"):
        run(make_backend("dr"), events)


def test_bad_events_raise():
    with pytest.raises(DataError):
        Control(0.0, 0.1, np.array([np.nan, 0, 0]), np.eye(3))
    with pytest.raises(DataError):
        LineObservation(np.array([1.0, 0.0]), np.zeros((2, 2)), Segment(1.0, 0.0, 1.0, 0.0))


def test_unknown_backend():
    with pytest.raises(ConfigError):
        make_backend("kalman-magic")


def test_empty_scans_and_no_motion_are_fine():
    b = make_backend("isam2")
    b.update(LineScan(0.0, ()))
    b.update(LineScan(1.0, ()))
    est = b.finish()
    assert est.poses.shape == (1, 3) and np.allclose(est.poses, 0)


def test_robust_kernels_run(short_sim):
    for robust in ("huber", "cauchy"):
        est = run(make_backend("isam2", BackendConfig(robust=robust)), short_sim.events).estimate
        err = np.hypot(*(est.poses[1:, :2] - short_sim.scan_poses[:, :2]).T)
        assert err.mean() < 0.5


def test_confirmation_keeps_one_off_lines_out_of_the_graph():
    """confirm_observations=2: a line seen once (clutter) never becomes a landmark; a wall
    seen in two keyframes does, with both sightings as factors."""
    R = np.diag([0.02 ** 2, np.deg2rad(1) ** 2])
    Q = np.eye(3) * 1e-6
    wall = LineObservation.from_segment(Segment.from_endpoints([5.0, -2.0], [5.0, 2.0]), R)
    clutter = LineObservation.from_segment(Segment.from_endpoints([2.0, 3.0], [3.0, 4.0]), R)
    b = make_backend("isam2", BackendConfig(graph=GraphConfig(confirm_observations=2)))
    b.update(LineScan(0.0, (wall, clutter)))
    assert b.landmarks == [] and b.n_line_factors == 0
    b.predict(Control(1.0, 1.0, np.array([0.0, 0.0, 0.0]), Q))
    b.update(LineScan(1.0, (wall,)))
    assert len(b.landmarks) == 1 and b.landmarks[0].n_obs == 2 and b.n_line_factors == 2
    for k in range(2, 9):  # the clutter's tentative landmark expires unseen
        b.predict(Control(float(k), 1.0, np.array([0.0, 0.0, 0.0]), Q))
        b.update(LineScan(float(k), ()))
    assert b.map.tentative == []
    assert np.allclose(b.finish().landmarks[0].line, [5.0, 0.0], atol=1e-6)


def test_heading_is_carried_to_the_keyframe_time():
    """A compass sample taken mid-interval is moved to the keyframe by the integrated yaw."""
    b = make_backend("isam2", BackendConfig(initial_sigma=(1e-3, 1e-3, 1.0)))
    Q = np.diag([1e-8, 1e-8, 1e-8])
    b.predict(Control(1.0, 1.0, np.array([0.0, 0.0, 0.1]), Q))
    from linegraph.stream import Heading

    b.heading(Heading(1.0, 0.3, 1e-3))           # psi = 0.3 at t = 1 s
    b.predict(Control(2.0, 1.0, np.array([0.0, 0.0, 0.1]), Q))  # then 0.1 rad more
    b.update(LineScan(2.0, ()))
    assert b.finish().poses[-1, 2] == pytest.approx(0.4, abs=1e-3)


def test_odometry_scale_is_estimated_from_the_lines():
    """Odometry that under-reads speed by 5% (a DVL scale error): the graph recovers s ~ 1/0.95."""
    sc = load_scenario("loop")
    sim = simulate(replace(sc, repeat=1), seed=3)
    events = [Control(ev.t, ev.dt, ev.u * np.array([0.95, 0.95, 1.0]), ev.Q) if isinstance(ev, Control) else ev
              for ev in sim.events]
    b = make_backend("isam2", BackendConfig(graph=GraphConfig(odometry_scale_sigma=0.1)))
    est = run(b, events).estimate
    assert est.odometry_scale == pytest.approx(1 / 0.95, abs=0.01)
    plain = run(make_backend("isam2"), events).estimate
    err = lambda e: np.hypot(*(e.poses[1:, :2] - sim.scan_poses[:, :2]).T).mean()
    assert err(est) < err(plain)


def _degenerate_run(name, Q, R):
    b = make_backend(name)
    wall = LineObservation.from_segment(Segment.from_endpoints([5.0, -3.0], [5.0, 3.0]), np.diag([1e-3, 1e-4]))
    other = LineObservation.from_segment(Segment.from_endpoints([4.0, -1.0], [4.0, 1.0]), R)
    for k in range(1, 30):
        b.predict(Control(0.1 * k, 0.1, np.array([0.3, 0.0, 0.05]), Q))
        if k % 5 == 0:
            b.update(LineScan(0.1 * k, (other, wall)))
    return b.finish()


@pytest.mark.parametrize("name", ["isam2", "batch"])
def test_zero_odometry_noise_is_solvable(name):
    est = _degenerate_run(name, np.zeros((3, 3)), np.diag([1e-3, 1e-4]))
    assert np.all(np.isfinite(est.poses))


@pytest.mark.parametrize("name", ["isam2", "batch"])
def test_near_singular_line_covariance_is_a_clear_error(name):
    # refused where it enters (the LineObservation's sigma floor), before any factor exists
    with pytest.raises(DataError, match="over-confident|singular"):
        _degenerate_run(name, np.zeros((3, 3)), np.diag([1e-30, 1e-30]))


@pytest.mark.parametrize("backend", ["isam2", "batch", "ekf", "ukf"])
def test_estimates_carry_each_landmarks_front(short_sim, backend):
    """Every line backend reports the side each face was first seen from (sided association):
    the front normal points from the face towards the vehicle where it passed the face (the
    keyframe nearest the segment's middle; the infinite line runs on behind the vehicle), to
    within the association's sided margin (a short wall passed near its line's extension)."""
    est = run(make_backend(backend), short_sim.events).estimate
    fronts = est.landmark_fronts()
    assert len(fronts) and np.all(np.isfinite(fronts))
    for lm, phi in zip(est.landmarks, fronts):
        rho, theta = lm.line
        nearest = est.poses[np.argmin(np.hypot(*(est.poses[:, :2] - lm.segment().endpoints().mean(0)).T))]
        offset = np.sign(np.cos(theta - phi)) * (nearest[0] * np.cos(theta) + nearest[1] * np.sin(theta) - rho)
        assert offset > -AssociationConfig().sided_margin
