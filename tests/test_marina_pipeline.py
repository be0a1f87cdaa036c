"""Marina pipeline pieces: navigation stream, motion compensation, alignment, a smoke run."""

from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.evaluation.evaluate import align_first_window
from linegraph.sources.marina.navigation import NavConfig, dead_reckon, navigation_events, navigation_series
from linegraph.frontend.msis_hough import MsisHoughParams
from linegraph.geometry import compensate
from linegraph.sources.marina.scans import ScanConfig, head_to_vehicle, scan_lines
from linegraph.stream import Control, Heading


def _tiny_logs():
    t = np.arange(0.0, 20.0, 0.1)
    yaw_cw = np.deg2rad(90.0) * np.ones_like(t)  # compass: facing east
    mti = SimpleNamespace(time=t, yaw=yaw_cw - np.deg2rad(25.0), gyro=np.column_stack([0 * t, 0 * t, 0.01 + 0 * t]))
    tv = np.arange(0.0, 20.0, 0.5)
    n = tv.size
    bottom = np.tile([0.2, 0.0, 0.0], (n, 1))
    bvalid = np.ones(n, bool)
    bvalid[5:8] = False  # bottom lost: water track takes over
    bottom[~bvalid] = np.nan
    water = np.tile([0.2, 0.0, 0.0], (n, 1))
    wvalid = np.ones(n, bool)
    wvalid[6] = False  # neither: dropped
    water[~wvalid] = np.nan
    dvl = SimpleNamespace(time=tv, bottom_velocity=bottom, bottom_valid=bvalid, water_velocity=water,
                          water_valid=wvalid, heading=yaw_cw[::5][:n])
    return dvl, mti


def test_navigation_stream_from_tiny_logs():
    dvl, mti = _tiny_logs()
    nav = navigation_series(dvl, mti, NavConfig())
    assert nav.n_bottom == 37 and nav.n_water == 2 and nav.n_dropped == 1
    assert np.rad2deg(nav.mti_offset) == pytest.approx(25.0, abs=1e-6)
    assert nav.gyro_bias == pytest.approx(0.01)
    assert np.allclose(nav.omega, 0.0) and np.allclose(nav.psi, 0.0, atol=1e-9)  # east = psi 0 in W
    ev = navigation_events(nav, NavConfig(heading_every=10))
    assert sum(isinstance(e, Control) for e in ev) == len(nav.t) - 1
    assert sum(isinstance(e, Heading) for e in ev) == 20
    track = dead_reckon(nav)
    # after the last DVL sample (19.5 s) nothing is bridged: velocity 0, so 0.2 m/s x 19.5 s
    assert track[-1, 0] == pytest.approx(0.2 * 19.5, abs=1e-6)
    assert abs(track[-1, 1]) < 1e-9


def test_motion_compensation_recovers_a_wall():
    # vehicle drives +x at 1 m/s while the head turns; wall x = 20 in V at the reference time (t = 10)
    cfg = ScanConfig(sense=1.0, zero_deg=0.0)
    t = np.linspace(0.0, 10.0, 200)
    poses = np.column_stack([t - 10.0, 0 * t, 0 * t])  # pose at ping time, relative to the reference
    ang = np.linspace(-np.pi / 3, np.pi / 3, 200)
    r = (20.0 - poses[:, 0]) / np.cos(ang)  # range that hits x = 20 from each pose
    pts = []
    for dr in np.linspace(-0.2, 0.2, 5):  # a few range bins per beam, like the thresholded echo
        q = head_to_vehicle(ang, r + dr, cfg)
        pts.append(compensate(q, poses, np.zeros(3)))
    pts = np.vstack(pts)
    assert np.allclose(np.median(pts[:, 0]), 20.0, atol=0.05)
    raw = np.vstack([head_to_vehicle(ang, r, cfg)])
    assert np.ptp(raw[:, 0]) > 5.0  # without compensation the wall is smeared over metres
    lines = scan_lines(pts, MsisHoughParams(max_range=60.0))
    assert lines, "no line found"
    z = lines[0].z
    assert z[0] == pytest.approx(20.0, abs=0.1) and abs(z[1]) < np.deg2rad(1.0)
    assert np.all(np.linalg.eigvalsh(lines[0].R) > 0)


def test_alignment_uses_the_first_300_s_only():
    t = np.arange(0.0, 1000.0, 10.0)
    gt = np.column_stack([t * 0.1, np.zeros_like(t), np.zeros_like(t)])
    th = np.deg2rad(30.0)
    Rm = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    est = gt.copy()
    est[:, :2] = gt[:, :2] @ Rm.T + [5.0, -3.0]
    est[t > 300, 1] += 0.01 * (t[t > 300] - 300)  # drift after the window must survive alignment
    aligned, R, tr = align_first_window(t, est, t, gt, 300.0)
    early = t <= 300
    assert np.allclose(aligned[early, :2], gt[early, :2], atol=1e-9)
    assert np.hypot(*(aligned[-1, :2] - gt[-1, :2])) == pytest.approx(6.9, abs=1e-6)


def test_smoke_run_on_a_slice_of_the_bundled_data(tmp_path):
    from linegraph.apps.jobs.marina import run_marina

    m = run_marina(out=tmp_path, plot=False, progress=False, scan_indices=range(12, 40)).metrics
    for f in ("trajectory.tum", "trajectory_aligned.tum", "ground_truth.tum", "metrics.json", "map.json"):
        assert (tmp_path / f).exists()
    assert m["keyframes"] >= 20 and np.isfinite(m["xy_error_mean"])
    assert m["xy_error_mean"] < 10.0
