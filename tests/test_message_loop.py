"""The closed loop through messages (linegraph.apps.experiments.message_loop): a simulated vehicle that
speaks only ROS messages to OnlineSlam and obeys its PTU commands flies pier A like the direct loop."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from linegraph.apps.experiments.closed_loop import load_active, run_closed_loop
from linegraph.apps.experiments.message_loop import MessageVehicle, run_message_loop
from linegraph.apps.online.ptu import PtuNotFollowingWarning


@pytest.fixture(scope="module")
def pier_a():
    return load_active("attention_A")


def test_dead_reckoning_through_messages_is_the_direct_loops(pier_a):
    """The DVL, gyro and frame messages give the backend the direct loop's controls: the same
    dead-reckoned track, frame by frame (the gyro's two rates a step boundary make the
    navigation's trapezoid exact)."""
    d = run_closed_loop(pier_a, "DR", "isam2", seed=1)
    m = run_message_loop(pier_a, "DR", "isam2", seed=1)
    assert np.array_equal(m.times, d.times)
    assert np.allclose(m.true_poses, d.true_poses, atol=1e-9)
    assert np.allclose(m.est_poses, d.est_poses, atol=1e-6)


def test_a_forward_draw_through_messages_is_within_tolerance_of_the_direct_one(pier_a):
    """Pier A, FWD, one draw: the online iSAM2 fed by messages (multibeam frames whose lines the
    frontend extracts) is within 0.15 m mean XY error of the direct loop (line sensor), and both
    are far below dead reckoning's."""
    d = run_closed_loop(pier_a, "FWD", "isam2", seed=0)
    m = run_message_loop(pier_a, "FWD", "isam2", seed=0)
    dr = run_closed_loop(pier_a, "DR", "isam2", seed=0)
    assert len(m.times) == len(d.times)
    assert abs(m.xy_errors.mean() - d.xy_errors.mean()) < 0.15
    assert m.xy_errors.mean() < 0.3 * dr.xy_errors.mean()
    assert m.frames_with_lines > 0.8


def test_attentive_commands_stay_within_the_ptu_limits(pier_a):
    """IG through messages: a command after every keyframe from the first frame on, each within
    the PTU's limits and at most its rate, and the head actually turns (the 20-s hold's sweep)."""
    v = MessageVehicle(pier_a, "isam2", seed=0, policy="IG", steps=40)
    r = v.run()
    lo, hi = pier_a.ptu.pan_limits
    pans = np.array([c.pan for c in v.commands])
    assert len(v.commands) >= len(r.times) - 1
    assert np.all(pans >= lo - 1e-12) and np.all(pans <= hi + 1e-12)
    assert all(c.rate <= pier_a.ptu.pan_rate + 1e-12 and c.joint == "pan" for c in v.commands)
    assert np.ptp(r.pans_reached) > np.deg2rad(90.0)


def test_a_ptu_that_ignores_its_commands_still_gives_a_run(pier_a):
    """Live-stream robustness: the head never moves (commands taken, not obeyed); the run goes
    on at pan 0 with commands still issued and a finite estimate at every keyframe."""
    v = MessageVehicle(pier_a, "isam2", seed=0, policy="IG", obey=False, steps=40)
    with pytest.warns(PtuNotFollowingWarning, match="does not follow its commands"):
        r = v.run()
    assert len(r.times) == 40 and np.all(r.pans_reached == 0.0)
    assert len(v.commands) >= 39 and np.any(np.abs([c.pan for c in v.commands]) > 0.1)
    assert np.all(np.isfinite(r.est_poses))
    assert v.slam.ptu.stats()["ptu_not_following"] >= 1


def test_a_ptu_that_follows_is_not_flagged(pier_a):
    v = MessageVehicle(pier_a, "isam2", seed=0, policy="IG", steps=40)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PtuNotFollowingWarning)
        v.run()
    assert v.slam.ptu.stats() == {"ptu_commands": v.slam.ptu.commands, "ptu_not_following": 0}
