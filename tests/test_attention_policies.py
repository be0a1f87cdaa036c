"""Sensor-pointing policies P1, P2, P3, A1, A2 behind one interface; the bench's scene."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.attention import POLICY_NAMES, PanTiltUnit, PTUConfig, make_policy
from linegraph.errors import ConfigError

D = np.deg2rad
WALL = np.array([[[2.0, -3.0], [2.0, 3.0]]])


def test_p1_looks_along_map_plus_x():
    p = make_policy("P1")
    assert p.next_pan(0.0, (0, 0, 0.0), None, WALL, 0.0) == 0.0
    assert p.next_pan(0.0, (3, 4, np.pi / 2), None, WALL, 0.0) == pytest.approx(-np.pi / 2)
    assert p.next_pan(0.0, (0, 0, -D(30.8)), None, WALL, 0.0) == pytest.approx(D(30))  # to the 2-deg grid
    # heading pi: +X is straight behind, reachable at either limit -- the nearer one is taken
    assert p.next_pan(0.0, (0, 0, np.pi), None, WALL, D(-170)) == -np.pi
    assert p.next_pan(0.0, (0, 0, np.pi), None, WALL, D(170)) == np.pi


def test_p2_looks_along_the_direction_of_motion():
    p = make_policy("P2")
    assert p.next_pan(0.0, (0, 0, 0.0), np.pi / 2, WALL, 0.0) == pytest.approx(np.pi / 2)
    assert p.next_pan(0.0, (0, 0, 0.5), (1.0, 0.0), WALL, 0.0) == pytest.approx(-0.5, abs=D(1))
    # sideways drift: course differs from heading
    assert p.next_pan(0.0, (0, 0, 0.0), (1.0, -1.0), WALL, 0.0) == pytest.approx(-np.pi / 4, abs=D(1.01))
    assert p.next_pan(0.0, (0, 0, 1.0), None, WALL, 0.0) == 0.0       # unknown: forward
    assert p.next_pan(0.0, (0, 0, 1.0), (0.0, 0.0), WALL, 0.0) == 0.0  # standing still: forward
    with pytest.raises(ValueError):
        p.next_pan(0.0, (0, 0, 0.0), (np.nan, 1.0), WALL, 0.0)


def test_p3_sweeps_left_right_at_ten_degrees_per_second():
    p = make_policy("P3")
    pans = np.rad2deg([p.next_pan(t, (0, 0, 0), None, WALL, 0.0) for t in range(0, 37)])
    assert pans[0] == 0 and pans[9] == pytest.approx(90) and pans[18] == pytest.approx(0, abs=1e-9)
    assert pans[27] == pytest.approx(-90) and pans[36] == pytest.approx(0, abs=1e-9)
    assert np.allclose(np.abs(np.diff(pans)), 10.0)
    # unsynchronised: it depends on the clock only, not on pose, map or PTU
    assert p.next_pan(4.0, (5, 5, 2.0), 1.0, np.zeros((0, 2, 2)), D(-90)) == pytest.approx(D(40))


def test_attentive_sweeps_first_then_attends():
    ptu = PanTiltUnit(PTUConfig(pan_rate=D(60)))
    pol = make_policy("A2")
    cmds = []
    for k in range(20):
        cmd = pol.next_pan(float(k), (0, 0, 0), None, WALL, ptu.state)
        ptu.command(cmd)
        ptu.step(1.0)
        cmds.append(cmd)
    assert cmds[0] == np.pi  # sweep to one limit ...
    assert -np.pi in cmds    # ... and on to the other
    first_attentive = cmds.index(-np.pi) + [c == -np.pi for c in cmds[cmds.index(-np.pi):]].index(False)
    assert all(abs(c) <= D(4) for c in cmds[first_attentive:])  # then looks at the wall ahead
    assert abs(ptu.pan) <= D(4)


def test_attentive_without_initial_sweep_and_empty_map():
    pol = make_policy("A1", initial_sweep=False)
    assert abs(pol.next_pan(0.0, (0, 0, 0), None, WALL, 0.0)) <= D(4)
    # nothing known: sweep legs, flipping at the limits
    assert pol.next_pan(1.0, (0, 0, 0), None, np.zeros((0, 2, 2)), 0.5) == np.pi
    assert pol.next_pan(2.0, (0, 0, 0), None, np.zeros((0, 2, 2)), np.pi) == -np.pi
    assert pol.next_pan(3.0, (0, 0, 0), None, np.zeros((0, 2, 2)), 0.0) == -np.pi


def test_policies_are_reproducible():
    rng = np.random.default_rng(2)
    segs = rng.uniform(-4, 4, (8, 2, 2))
    poses = [(0.1 * k, 0.05 * k, 0.1 * k) for k in range(12)]

    def run(pol):
        ptu = PanTiltUnit()
        out = []
        for k, pose in enumerate(poses):
            c = pol.next_pan(float(k), pose, 0.1 * k, segs, ptu.state)
            ptu.command(c)
            ptu.step(1.0)
            out.append(c)
        return out

    for name in POLICY_NAMES:
        pol = make_policy(name, **({"smooth": 3} if name == "A2" else {}))
        a = run(pol)
        pol.reset()
        assert run(pol) == a
        assert run(make_policy(name, **({"smooth": 3} if name == "A2" else {}))) == a


def test_make_policy_rejects_unknown_names():
    with pytest.raises(ConfigError):
        make_policy("P4")
    with pytest.raises(ConfigError):
        make_policy("A2", smooth=0)


def test_bench_main_quick(tmp_path, monkeypatch):
    from linegraph.apps.bench import attention as bench

    # keep the test fast: few repetitions, a short SLAM stream
    real_time_salience, real_time_slam = bench.time_salience, bench.time_slam_step
    monkeypatch.setattr(bench, "time_salience", lambda gs, grid, repeats, seed: real_time_salience(gs, grid, 5, seed))
    monkeypatch.setattr(bench, "time_slam_step", lambda n, seed: real_time_slam(5, seed))
    assert bench.main(SimpleNamespace(quick=True, seed=0, out=str(tmp_path))) == 0
    res = json.loads((tmp_path / "bench_attention.json").read_text())
    assert {(r["grid"], r["spacing_m"]) for r in res["salience"]} == {
        ("square", 1.0), ("spiral", 1.0), ("square", 0.1), ("spiral", 0.1)}
    assert all(r["segments_local"] == 20 for r in res["salience"])
    assert res["slam_step"]["keyframes"] == 5 and res["slam_step"]["median_ms"] > 0
    # the scene is reproducible from the seed
    a = bench.random_scene(np.random.default_rng(1))
    b = bench.random_scene(np.random.default_rng(1))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_initial_turn_lingers_where_two_walls_pin_the_position():
    from linegraph.attention.local_map import pins_position

    corner = np.array([[[3.0, -3.0], [3.0, 3.0]], [[0.5, 1.5], [3.0, 1.5]]])  # x = 3 and y = 1.5, ahead
    parallel = np.array([[[3.0, -3.0], [3.0, 3.0]], [[3.5, -3.0], [3.5, 3.0]]])
    pose, fov = np.zeros(3), D(90)
    assert pins_position(pose, corner, 0.0, fov, 5.0)
    assert not pins_position(pose, parallel, 0.0, fov, 5.0)       # both fix x only
    assert not pins_position(pose, corner, np.pi, fov, 5.0)        # behind the head
    assert not pins_position(pose, corner, 0.0, fov, 1.0)          # beyond the range
    assert not pins_position(pose, corner[:1], 0.0, fov, 5.0)
    # the turn steps a third of the FoV where the view pins the position, and before anything
    # is mapped; elsewhere it commands the far limit (the PTU's rate)
    for segs, first in ((corner, D(30)), (np.zeros((0, 2, 2)), D(30)), (corner[:1], np.pi), (parallel, np.pi)):
        pol = make_policy("A1", fov=fov, max_range=5.0)
        assert pol.next_pan(0.0, pose, None, segs, 0.0) == pytest.approx(first)
    thesis = make_policy("A1", fov=fov, max_range=5.0, linger=None)
    assert thesis.next_pan(0.0, pose, None, corner, 0.0) == np.pi
    with pytest.raises(ConfigError):
        make_policy("A1", linger=0.0)
