"""Map-entropy consistency of a trajectory (linegraph.sources.marina.consistency), on synthetic scans."""

from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.errors import ConfigError, DataError
from linegraph.sources.marina.consistency import place_clouds, trajectory_map_entropy


def _world_walls(rng):
    """Points on three walls of a 60 x 40 m basin, echo band ~0.2 m thick; the basin is turned
    by 25 deg, so the walls do not run along the grid (as on real data)."""
    walls = []
    for a, b in (([0, 0], [60, 0]), ([60, 0], [60, 40]), ([0, 40], [60, 40])):
        s = rng.uniform(0, 1, 3000)[:, None]
        p = np.asarray(a, float) + s * (np.asarray(b, float) - np.asarray(a, float))
        walls.append(p + 0.1 * rng.standard_normal(p.shape))
    c, s = np.cos(np.deg2rad(25.0)), np.sin(np.deg2rad(25.0))
    return np.vstack(walls) @ np.array([[c, s], [-s, c]])


def _stream(rng, n=30):
    """Keyframes along a line through the basin; each scan sees the walls within 40 m."""
    world = _world_walls(rng)
    times = 100.0 + 13.8 * np.arange(1, n + 1)
    poses = np.column_stack([5 + 1.5 * np.arange(n), 20 + 3 * np.sin(0.2 * np.arange(n)), 0.1 * np.arange(n)])
    c, s = np.cos(np.deg2rad(25.0)), np.sin(np.deg2rad(25.0))
    poses[:, :2] = poses[:, :2] @ np.array([[c, s], [-s, c]])
    clouds, ctimes = {}, {}
    for i, (t, (x, y, psi)) in enumerate(zip(times, poses)):
        d = world - [x, y]
        d = d[np.hypot(d[:, 0], d[:, 1]) < 40.0]
        c, s = np.cos(psi), np.sin(psi)
        clouds[i + 7] = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])  # in V
        ctimes[i + 7] = float(t)
    # keyframe 0 is the start (no scan), like a backend's estimate
    est = SimpleNamespace(times=np.concatenate([[100.0], times]), poses=np.vstack([[5, 20, 0], poses]))
    return SimpleNamespace(clouds=clouds, cloud_times=ctimes), est


def test_true_trajectory_is_sharper_than_a_perturbed_one():
    rng = np.random.default_rng(0)
    stream, est = _stream(rng)
    pts = place_clouds(stream, est)
    assert pts.shape[1] == 2 and len(pts) == sum(len(c) for c in stream.clouds.values())
    for cell in (0.5, 0.25):
        h_true = trajectory_map_entropy(stream, est, cell=cell)
        for sigma_xy, sigma_psi in ((0.5, 0.0), (0.0, np.deg2rad(2.0)), (1.0, np.deg2rad(3.0))):
            bad = est.poses.copy()
            bad[:, :2] += sigma_xy * rng.standard_normal((len(bad), 2))
            bad[:, 2] += sigma_psi * rng.standard_normal(len(bad))
            h_bad = trajectory_map_entropy(stream, SimpleNamespace(times=est.times, poses=bad), cell=cell)
            assert h_bad > h_true + 0.05, (cell, sigma_xy, sigma_psi, h_true, h_bad)


def test_rigid_motion_of_the_whole_trajectory_changes_little():
    rng = np.random.default_rng(1)
    stream, est = _stream(rng)
    h = trajectory_map_entropy(stream, est)
    moved = est.poses.copy()
    moved[:, :2] += [0.17, -0.31]
    assert trajectory_map_entropy(stream, SimpleNamespace(times=est.times, poses=moved)) == pytest.approx(h, abs=0.02)


def test_max_range_drops_far_points():
    rng = np.random.default_rng(2)
    stream, est = _stream(rng)
    assert len(place_clouds(stream, est, max_range=20.0)) < len(place_clouds(stream, est))


def test_bad_input_raises_clear_errors():
    rng = np.random.default_rng(3)
    stream, est = _stream(rng, n=5)
    with pytest.raises(ConfigError, match="cell"):
        trajectory_map_entropy(stream, est, cell=0.0)
    with pytest.raises(DataError, match="no keyframe at scan"):
        trajectory_map_entropy(stream, SimpleNamespace(times=est.times[:-1], poses=est.poses[:-1]))
    with pytest.raises(DataError, match="do not match"):
        trajectory_map_entropy(stream, SimpleNamespace(times=est.times, poses=est.poses[:, :2]))
    nan = est.poses.copy()
    nan[2, 0] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        trajectory_map_entropy(stream, SimpleNamespace(times=est.times, poses=nan))
    with pytest.raises(DataError, match="cloud_times"):
        trajectory_map_entropy(SimpleNamespace(clouds=stream.clouds), est)
    bad = SimpleNamespace(clouds={**stream.clouds, 7: np.zeros((4, 3))}, cloud_times=stream.cloud_times)
    with pytest.raises(DataError, match="expected"):
        trajectory_map_entropy(bad, est)


def test_marina_metrics_carry_the_map_entropy_and_the_scale(tmp_path):
    import json
    from dataclasses import replace

    from linegraph.estimation.backends import GraphConfig
    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina

    base = MarinaJobConfig()
    cfg = replace(base, backend=replace(base.backend, graph=GraphConfig(odometry_scale_sigma=0.02)))
    m = run_marina(cfg, out=tmp_path, plot=False, progress=False, scan_indices=range(12, 30)).metrics
    assert np.isfinite(m["map_entropy"]) and m["map_entropy"] > 0
    assert abs(m["odometry_scale"] - 1.0) < 0.2
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["map_entropy"] == pytest.approx(m["map_entropy"])
    assert json.loads((tmp_path / "config.json").read_text())["backend"]["graph"]["odometry_scale_sigma"] == 0.02
    d = run_marina(replace(base, backend_name="dr"), plot=False, progress=False, scan_indices=range(12, 30)).metrics
    assert np.isfinite(d["map_entropy"]) and "odometry_scale" not in d


def test_thick_echo_band_gives_one_line_not_a_twin():
    """A wall whose echo band is 3 m thick (the MSIS's wide beams) is one line when each line
    removes the band around it (``consume``); with only the fitting band removed, the rest of
    the echo comes back as a parallel twin behind it."""
    from linegraph.frontend.msis_hough import MsisHoughParams
    from linegraph.sources.marina.scans import scan_lines

    rng = np.random.default_rng(0)
    along = rng.uniform(-15.0, 15.0, 6000)
    depth = 10.0 + rng.uniform(0.0, 3.0, 6000) ** 2 / 3.0  # dense at the face, thinning behind it
    pts = np.column_stack([depth, along])
    twins = scan_lines(pts, MsisHoughParams(consume=None, min_length=6.0))
    one = scan_lines(pts, MsisHoughParams(consume=4.0, min_length=6.0))
    assert len(twins) >= 2 and all(abs(np.cos(ln.z[1])) > 0.99 for ln in twins)
    assert len(one) == 1 and abs(one[0].z[1]) < np.deg2rad(2.0) and 10.0 < one[0].z[0] < 11.0
    # the twin count reads the same from a stream of line sets
    from linegraph.sources.marina.consistency import echo_twins
    from linegraph.stream import LineScan

    share, drho = echo_twins(SimpleNamespace(events=[LineScan(1.0, tuple(twins)), LineScan(2.0, tuple(one))]))
    assert share == pytest.approx(len(twins) / (len(twins) + 1)) and np.all((drho > 0) & (drho < 4.5))
    with pytest.raises(DataError):
        echo_twins(SimpleNamespace(events=[LineScan(1.0, ())]))


def test_scan_to_scan_nis_follows_chi2_for_consistent_covariances():
    """Three walls seen from a vehicle that moves between line sets; lines drawn with their
    stated covariance give a NIS distributed as chi2(2) truncated at the gate (mean 1.90)."""
    from linegraph.geometry import Segment
    from linegraph.line_model import to_vehicle
    from linegraph.sources.marina.consistency import scan_to_scan_nis
    from linegraph.stream import LineObservation, LineScan

    rng = np.random.default_rng(3)
    R = np.diag([0.2 ** 2, np.deg2rad(2.0) ** 2])
    walls = [np.array([30.0, 0.0]), np.array([25.0, 2.1]), np.array([28.0, -2.0])]
    t = np.arange(200) * 14.0
    track = np.column_stack([0.3 * np.sin(t / 200), 0.2 * t / 100, 0.05 * np.sin(t / 300)])
    events = []
    for tk, pose in zip(t, track):
        lines = []
        for m in walls:
            z, _, _ = to_vehicle(pose, m)
            zn = z + rng.multivariate_normal(np.zeros(2), R)
            foot = zn[0] * np.array([np.cos(zn[1]), np.sin(zn[1])])
            tang = np.array([-np.sin(zn[1]), np.cos(zn[1])])
            seg = Segment.from_endpoints(foot - 5 * tang, foot + 5 * tang)
            lines.append(LineObservation(np.array([seg.rho, seg.theta]), R, seg))
        events.append(LineScan(float(tk), tuple(lines)))
    stream = SimpleNamespace(events=events, track_t=t, track=track)
    nis = scan_to_scan_nis(stream)
    assert nis.size > 0.95 * 199 * 3
    assert 1.7 < nis.mean() < 2.1 and 1.2 < np.median(nis) < 1.6  # truncated chi2(2): 1.90, 1.37
    with pytest.raises(DataError):
        scan_to_scan_nis(SimpleNamespace(events=events[:1], track_t=t, track=track))
