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

from linegraph.backends import BACKEND_NAMES, Backend, BackendConfig, BackendObserver, FilterConfig, make_backend
from linegraph.errors import ConfigError, DataError
from linegraph.geometry import wrap_angle
from linegraph.pipeline import feed, run
from linegraph.sim.scenario import scenario_from_map, simulate
from linegraph.sim.world import map_from_dict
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
