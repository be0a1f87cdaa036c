"""Closed loop (linegraph.apps.experiments.closed_loop): reproducibility, the PTU-reached pan is what
the sonar samples, same noise for every configuration, and attention paying off on a corner."""

import json

import numpy as np
import pytest

from linegraph.apps.experiments.active_scenario import OdometryNoise, load_active, odometry_draws
from linegraph.apps.experiments.closed_loop import run_closed_loop
from linegraph.sources.sim.waypoints import legs_from_waypoints
from linegraph.errors import ConfigError
from linegraph.geometry import wrap_angle


def corner_scenario(tmp_path, n_legs=None, bias=0.01, name="corner"):
    """Two walls meeting at the origin; the vehicle holds station 20 s then loops near the corner."""
    start = [1.5, 1.5, 0.0]
    legs = [{"duration": 20.0, "v": 0.0, "omega": 0.0}] + legs_from_waypoints(
        start, [[3, 1.5], [3, 3], [1.5, 3], [1.5, 1.5], [3, 1.5]], 0.1, 0.1)
    d = {"name": name, "segments": [[0, 0, 0, 6], [0, 0, 6, 0]],
         "trajectory": {"start": start, "dt": 0.1, "legs": legs[:n_legs] if n_legs else legs},
         "sensor": {"max_range": 4.0, "fov_deg": 77.0, "min_length": 0.3, "sigma_rho": 0.02,
                    "sigma_theta_deg": 1.0, "period": 2.0},
         "noise": {"sigma_v": bias, "sigma_vy": bias, "sigma_omega_deg": 5 * bias},
         "active": {"odometry": {"bias_sigma": [bias, bias, 5 * bias], "white_sigma": [bias, bias, 5 * bias],
                                 "reported_sigma": [10 * bias, 10 * bias, 50 * bias]},
                    "odometry_period": 0.5, "association": {"max_gap": 5.0}}}
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(d))
    return p


def test_legs_from_waypoints_reach_the_waypoints():
    from linegraph.factors.odometry import motion_model

    start = (0.5, 0.5, 0.3)
    wps = [[3.5, 2.5], [0.5, 2.5], {"loop": 0.3}, [0.5, 0.5]]
    legs = legs_from_waypoints(start, wps, 0.1, 0.1)
    p = np.array(start)
    visited = []
    for leg in legs:
        for _ in range(int(round(leg["duration"] / 0.1))):
            p = motion_model(p, (leg["v"], 0.0, leg["omega"]), 0.1)[0]
        visited.append(p[:2].copy())
    for w in ([3.5, 2.5], [0.5, 2.5], [0.5, 0.5]):
        assert min(np.linalg.norm(np.array(visited) - w, axis=1)) < 1e-6
    with pytest.raises(ConfigError):  # a target inside the turning circle
        legs_from_waypoints((0, 0, 0), [[0.0, 1.0]], 0.5, 0.1, turn_radius=2.0)


def test_same_seed_same_run_and_draws_do_not_depend_on_policy(tmp_path):
    asc = load_active(corner_scenario(tmp_path, n_legs=3))
    a = run_closed_loop(asc, "A2", "ekf", seed=3)
    b = run_closed_loop(asc, "A2", "ekf", seed=3)
    assert np.array_equal(a.est_poses, b.est_poses) and np.array_equal(a.pans_reached, b.pans_reached)
    c = run_closed_loop(asc, "A2", "ekf", seed=4)
    assert not np.array_equal(a.est_poses, c.est_poses)
    # odometry noise is a function of the seed only, and the truth is the same for every policy
    assert np.array_equal(odometry_draws(asc, 3, 50), odometry_draws(asc, 3, 50))
    p1 = run_closed_loop(asc, "P1", "ekf", seed=3)
    assert np.array_equal(p1.true_poses, a.true_poses) and np.array_equal(p1.times, a.times)


def test_sensor_samples_the_pan_the_ptu_reached(tmp_path, monkeypatch):
    import linegraph.apps.experiments.active_world as world

    seen = []
    orig = world.observe_lines

    def spy(pose, walls, cfg, rng, pan=0.0):
        seen.append(pan)
        return orig(pose, walls, cfg, rng, pan=pan)

    monkeypatch.setattr(world, "observe_lines", spy)
    d = json.loads(corner_scenario(tmp_path, n_legs=3).read_text())
    d["active"]["ptu"] = {"pan_rate_deg": 5.0}  # slow: the head lags the commands
    p = tmp_path / "slow.json"
    p.write_text(json.dumps(d))
    asc = load_active(p)
    r = run_closed_loop(asc, "A1", "ekf", seed=0)
    assert np.allclose(seen, r.pans_reached)
    step = np.deg2rad(5.0) * asc.base.sensor_period + 1e-9
    assert np.all(np.abs(np.diff(r.pans_reached)) <= step)  # the rate limit holds between frames
    # the commands ran ahead of the head at least once (otherwise the test shows nothing)
    assert np.any(np.abs(r.pans_commanded[:-1] - r.pans_reached[1:]) > 1e-6)
    # and every reached pan is on the 2-degree grid within the mechanical limits
    assert np.allclose(np.round(r.pans_reached / np.deg2rad(2)), r.pans_reached / np.deg2rad(2))
    assert np.all(np.abs(r.pans_reached) <= np.pi + 1e-12)


def test_dr_and_passive_configs(tmp_path):
    asc = load_active(corner_scenario(tmp_path, n_legs=3))
    dr = run_closed_loop(asc, "DR", "ukf", seed=1)
    assert dr.backend == "dr" and dr.frames_with_lines == 0.0 and np.all(dr.pans_reached == 0)
    p2 = run_closed_loop(asc, "FWD", "ukf", seed=1)
    assert np.all(p2.pans_reached == 0) and p2.frames_with_lines > 0
    # the 360-deg reference sees both walls in every frame, more than any pointing policy
    omni = run_closed_loop(asc, "OMNI", "ukf", seed=1)
    assert np.all(omni.pans_reached == 0) and omni.frames_with_lines == 1.0
    assert np.all([len(set(w)) == 2 for w in omni.wall_ids]) and omni.n_lines.sum() > p2.n_lines.sum()
    with pytest.raises(ConfigError):
        run_closed_loop(asc, "XX", "ukf", seed=1)


def test_quick_corner_run_a2_beats_p1(tmp_path):
    """P1 stares along +X and sees only the y = 0 wall; A2 finds the corner and pins x too."""
    asc = load_active(corner_scenario(tmp_path))
    e = {c: np.mean([run_closed_loop(asc, c, "ukf", seed=s).xy_errors.mean() for s in range(4)]) for c in ("P1", "A2")}
    assert e["A2"] < e["P1"]


def test_odometry_noise_q():
    o = OdometryNoise(reported_sigma=(0.1, 0.2, 0.3))
    assert np.allclose(np.diag(o.Q), [0.01, 0.04, 0.09])


def test_multibeam_sonar_in_the_loop(tmp_path, monkeypatch):
    """``sonar: multibeam``: every frame is a simulated MB2250 image at the reached pan, turned
    into lines by the frontend; the lines come from the walls in view and correct the drift."""
    import linegraph.apps.experiments.active_world as fs

    d = json.loads(corner_scenario(tmp_path).read_text())
    d["active"]["sonar"] = "multibeam"
    p = tmp_path / "corner_mb.json"
    p.write_text(json.dumps(d))
    asc = load_active(p)
    assert asc.sonar == "multibeam"
    from linegraph.apps.experiments.active_world import multibeam_model

    m = multibeam_model(asc)
    assert m.fov_h_deg == pytest.approx(77.0) and m.max_range == 4.0
    poses = []
    orig = fs.simulate_image

    def spy(walls, pose, sensor, rng, **kw):
        poses.append(np.asarray(pose, float))
        return orig(walls, pose, sensor, rng, **kw)

    monkeypatch.setattr(fs, "simulate_image", spy)
    r = run_closed_loop(asc, "A2", "ukf", seed=2)
    assert len(poses) == len(r.times)
    # the image is taken from the true pose turned by the pan the PTU reached
    head = np.array([pp[2] for pp in poses])
    assert np.allclose(wrap_angle(head - r.true_poses[:, 2] - r.pans_reached), 0.0, atol=1e-9)
    # the initial turn faces open water for a few frames (it lingers on the corner, so it
    # turns longer than the PTU's rate would: 0.90 of the frames have lines, FWD's 0.80)
    assert r.frames_with_lines > 0.85
    ids = np.concatenate([np.asarray(w, int) for w in r.wall_ids])
    assert set(ids.tolist()) <= {0, 1} and len(ids) > len(r.times)  # lines of the two walls, often both
    dr = run_closed_loop(asc, "DR", "ukf", seed=2)
    fwd = run_closed_loop(asc, "FWD", "ukf", seed=2)
    assert r.xy_errors.mean() < min(0.6 * dr.xy_errors.mean(), fwd.xy_errors.mean())  # 0.097 m: DR 0.178, FWD 0.141


def test_unknown_sonar_is_refused(tmp_path):
    d = json.loads(corner_scenario(tmp_path, n_legs=3).read_text())
    d["active"]["sonar"] = "laser"
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(ConfigError, match="sonar"):
        load_active(p)


def test_wall_of_a_line_behind_a_360_degree_head():
    """The wall behind an extracted line is read from the beams inside the line's extent, also
    when that extent straddles the head's +-pi bearing (a line straight behind)."""
    from types import SimpleNamespace

    from linegraph.apps.experiments.active_world import _wall_of
    from linegraph.geometry import Segment
    from linegraph.stream import LineObservation

    bearings = np.linspace(-np.pi, np.pi, 361)
    hit = np.where(np.abs(bearings) > 2.8, 1, 0)  # wall 1 straight behind, wall 0 everywhere else
    image = SimpleNamespace(bearings=bearings, hit_segment=hit)
    behind = Segment.from_endpoints([-3.0, 0.8], [-3.0, -0.8])  # bearings about +-165 deg
    obs = LineObservation(np.array([behind.rho, behind.theta]), np.eye(2) * 1e-4, behind)
    assert _wall_of(obs, (0.0, 0.0, 0.0), image) == 1
    ahead = Segment.from_endpoints([3.0, -0.8], [3.0, 0.8])
    assert _wall_of(LineObservation(np.array([ahead.rho, ahead.theta]), np.eye(2) * 1e-4, ahead),
                    (0.0, 0.0, 0.0), image) == 0
