"""The line-world simulator: maps, visibility, the line sensor, scenarios."""

import json

import numpy as np
import pytest

from linegraph.line_model import residual
from linegraph.sources.sim.line_sensor import LineSensorConfig, observe_lines, visible_parts
from linegraph.sources.sim.scenario import load_scenario, simulate
from linegraph.sources.sim.world import LineMap, MapFormatError, available_maps, load_map, map_from_dict


def test_fov_range_and_occlusion():
    walls = np.array([
        [[5.0, -5.0], [5.0, 5.0]],   # wall ahead, x = 5
        [[3.0, -1.0], [3.0, 1.0]],   # a short wall in front of it: shadows y in [-5/3, 5/3] on x = 5
        [[-5.0, -5.0], [-5.0, 5.0]],  # behind the sensor: outside the FoV
        [[20.0, -5.0], [20.0, 5.0]],  # too far
    ])
    cfg = LineSensorConfig(max_range=10.0, fov=np.deg2rad(120), min_length=0.3, sample_step=0.01)
    parts = visible_parts((0.0, 0.0, 0.0), walls, cfg)
    by_wall = {}
    for w, ends in parts:
        by_wall.setdefault(w, []).append(ends)
    assert set(by_wall) == {0, 1}
    # the far wall is split by the shadow of the near one
    assert len(by_wall[0]) == 2
    inner = sorted(abs(float(y)) for e in by_wall[0] for y in e[:, 1])[:2]
    assert inner == pytest.approx([5 / 3, 5 / 3], abs=0.03)


def test_noise_free_observations_are_exact_and_in_vehicle_frame():
    walls = np.array([[[4.0, -3.0], [4.0, 3.0]], [[-2.0, 2.5], [6.0, 2.5]]])
    # "noise free" at the events' sigma floor (linegraph.limits.SIGMA_MIN; below it a
    # covariance is refused as over-confident)
    cfg = LineSensorConfig(max_range=10.0, fov=np.deg2rad(170), sigma_rho=1e-7, sigma_theta=1e-7,
                           mount=(0.3, 0.1, 0.2))
    pose = np.array([0.5, -0.2, 0.1])
    obs, ids = observe_lines(pose, walls, cfg, np.random.default_rng(0))
    assert sorted(set(ids)) == [0, 1]
    from linegraph.geometry import Segment

    for o, w in zip(obs, ids):
        true = Segment.from_endpoints(*walls[w])
        e = residual(pose, (true.rho, true.theta), o.z)
        assert np.max(np.abs(e)) < 1e-6
        assert o.z[0] >= 0


def test_simulation_reproducible_and_time_ordered():
    sc = load_scenario("loop")
    a, b = simulate(sc, seed=5), simulate(sc, seed=5)
    c = simulate(sc, seed=6)
    za = [o.z for ev in a.events if hasattr(ev, "lines") for o in ev.lines]
    zb = [o.z for ev in b.events if hasattr(ev, "lines") for o in ev.lines]
    zc = [o.z for ev in c.events if hasattr(ev, "lines") for o in ev.lines]
    assert np.array_equal(np.array(za), np.array(zb))
    assert not np.array_equal(np.array(za[:10]), np.array(zc[:10]))
    t = [ev.t for ev in a.events]
    assert all(t2 >= t1 for t1, t2 in zip(t, t[1:]))


def test_loop_returns_to_start_and_sees_walls():
    sc = load_scenario("loop")
    sim = simulate(sc, seed=1)
    assert np.hypot(*sim.gt_poses[-1, :2]) < 0.2
    seen = [len(w) for w in sim.scan_walls]
    assert np.mean(seen) >= 1.5 and min(seen) >= 1
    assert "loop" in available_maps()


def test_map_format_errors(tmp_path):
    with pytest.raises(MapFormatError):
        load_map("definitely-not-a-map")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(MapFormatError):
        load_map(bad)
    with pytest.raises(MapFormatError):
        map_from_dict({"segments": [[0, 0, 1]]})
    with pytest.raises(MapFormatError):
        map_from_dict({"segments": [[0, 0, 0, 0]]})
    with pytest.raises(MapFormatError):
        map_from_dict({"segments": [[0, 0, float("nan"), 1]]})
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"name": "g", "segments": [[0, 0, 1, 0]]}))
    m = load_map(good)
    assert isinstance(m, LineMap) and len(m) == 1
    with pytest.raises(Exception, match="trajectory"):
        from linegraph.sources.sim.scenario import scenario_from_map

        scenario_from_map(m)
