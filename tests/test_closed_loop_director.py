"""The simulated closed loop decides through the library's AttentionDirector (the online API's
path): the refactor left every run as it was. The pinned numbers were measured with the
experiments' own hook before its decision logic moved into linegraph.attention.director."""

from __future__ import annotations

import numpy as np
import pytest

from linegraph.attention.director import AttentionDirector, Motion, make_pointing_policy
from linegraph.attention.policies import Forward
from linegraph.attention.ptu import PTUState
from linegraph.estimation.backends import make_backend
from linegraph.errors import ConfigError, DataError
from linegraph.apps.experiments.closed_loop import load_active, run_closed_loop

#: (configuration, mean XY error m, sum of the pans commanded rad) of pier A, EKF, draw 3
BEFORE = [("IG", 1.022857201181044, -72.8849495632832), ("A2", 0.8542625417740297, -180.25760514597434),
          ("P3", 0.571987705161375, 13.962634015954634), ("P2", 0.3629927580295395, 0.0)]


@pytest.mark.parametrize("config, mean, pans", BEFORE, ids=[b[0] for b in BEFORE])
def test_the_closed_loop_is_unchanged_by_the_refactor(config, mean, pans):
    r = run_closed_loop(load_active("attention_A"), config, "ekf", seed=3)
    assert len(r.times) == 91
    assert float(r.xy_errors.mean()) == mean
    assert float(np.sum(r.pans_commanded)) == pans


def test_lookahead_predicts_the_heading_over_the_motion():
    """P1 looks along the map's +X: turning at 0.3 rad/s for the 1-s interval, the head is
    turned -0.3 rad (on the 2-deg grid: -18 deg) for the heading at the next frame; without
    the motion, or without lookahead, it is turned for the heading now (0)."""
    be = make_backend("dr")
    policy = make_pointing_policy("P1", fov=1.0, max_range=10.0, period=1.0, pan_rate=0.5, resolution=np.deg2rad(2.0))
    turning = Motion(np.array([[0.5, 0.0, 0.3]]), 1.0, np.eye(3) * 1e-4)
    still = PTUState(0.0, 0.0, 0.0, 0.0)
    assert AttentionDirector(policy).next_pan(be, 0.0, still, turning, sampled=False) == pytest.approx(np.deg2rad(-18.0))
    assert AttentionDirector(policy).next_pan(be, 0.0, still, Motion.none(), sampled=False) == 0.0
    assert AttentionDirector(policy, lookahead=False).next_pan(be, 0.0, still, turning, sampled=False) == 0.0


def test_policy_names_and_continuous_policies():
    with pytest.raises(ConfigError, match="unknown pointing policy 'A3'"):
        make_pointing_policy("A3", fov=1.0, max_range=10.0, period=1.0, pan_rate=0.5, resolution=0.03)
    with pytest.raises(DataError, match="not continuous"):
        AttentionDirector(Forward()).pan_at(1.0)
    sweep = AttentionDirector(make_pointing_policy("P3", fov=1.0, max_range=10.0, period=1.0, pan_rate=0.5,
                                                   resolution=np.deg2rad(2.0)))
    assert sweep.continuous and sweep.pan_at(0.0) == 0.0 and sweep.pan_at(3.0) > 0.0


def _plan(start, controls, dt, t0):
    """The poses ``controls`` fly from ``start``, stamped from ``t0`` every ``dt``."""
    from linegraph.factors.odometry import motion_model

    poses = [np.asarray(start, dtype=float)]
    for u in controls:
        poses.append(motion_model(poses[-1], u, dt)[0])
    return t0 + dt * np.arange(len(poses)), np.array(poses)


def test_the_plan_gives_back_its_set_points_in_any_frame():
    """At the plan's stamps the controls are the set-points that made it, whatever frame the
    planner works in (a start pose far off, heading across +-pi)."""
    U = np.array([[0.5, 0.0, 0.0], [0.5, 0.1, 0.3], [0.4, 0.0, -0.6], [0.0, 0.0, 0.2], [0.5, 0.0, 0.0]])
    for start in [(0.0, 0.0, 0.0), (250.0, -40.0, 3.1)]:
        times, poses = _plan(start, U, 0.5, 100.0)
        m = Motion.along_plan(times, poses, 100.5, 1.0, np.eye(3) * 1e-4)
        assert m.dt == pytest.approx(0.5) and m.controls == pytest.approx(U[1:3], abs=1e-9)
        assert m.course_control() == pytest.approx(U[2], abs=1e-9)


def test_a_plan_between_its_stamps_and_past_its_end():
    """Between stamps the window is cut into as many steps as the plan has samples in it; a
    window past the plan's end stops there; a plan that ended, or has not begun, gives None."""
    U = np.tile([0.5, 0.0, 0.2], (4, 1))
    times, poses = _plan((0.0, 0.0, 0.0), U, 0.5, 10.0)
    m = Motion.along_plan(times, poses, 10.25, 1.0, np.eye(3))
    assert len(m.controls) == 2 and m.dt == pytest.approx(0.5)
    assert m.controls[:, 2] == pytest.approx([0.2, 0.2]) and m.controls[:, 0] == pytest.approx([0.5, 0.5], rel=1e-2)
    tail = Motion.along_plan(times, poses, 11.5, 1.0, np.eye(3))
    assert len(tail.controls) == 1 and tail.dt == pytest.approx(0.5)
    assert Motion.along_plan(times, poses, 12.0, 1.0, np.eye(3)) is None  # ended
    assert Motion.along_plan(times, poses, 9.0, 1.0, np.eye(3)) is None  # not yet begun
