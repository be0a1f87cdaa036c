"""Marina calibration pieces: gyro heading, compass lag/deviation, keyframe headings, scan timing."""

from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.geometry import wrap_angle
from linegraph.sources.marina.navigation import (NavConfig, apply_compass_calibration, compass_calibration, dead_reckon,
                                         gyro_heading, navigation_events)
from linegraph.stream import Control, Heading


def _nav(t, psi, omega, v=None):
    v = np.zeros((t.size, 2)) if v is None else v
    return SimpleNamespace(t=t, psi=psi, omega=omega, v=v, v_ok=np.ones(t.size, bool))


def test_gyro_heading_integrates_the_rate_from_the_first_compass_sample():
    t = np.arange(0.0, 60.0, 0.1)
    omega = 0.05 * np.sin(0.2 * t)
    truth = 0.3 + (0.05 / 0.2) * (1 - np.cos(0.2 * t))
    nav = _nav(t, wrap_angle(truth + 0.1), omega)  # compass off by 0.1 rad: only its first sample is used
    np.testing.assert_allclose(gyro_heading(nav) - 0.1, truth, atol=1e-4)
    tr = dead_reckon(nav, heading="gyro")
    np.testing.assert_allclose(tr[:, 2], wrap_angle(truth + 0.1), atol=1e-4)
    with pytest.raises(Exception, match="compass' or 'gyro'"):
        dead_reckon(nav, heading="dvl")


def test_compass_calibration_recovers_lag_and_deviation():
    # truth: a vehicle turning at varying rates; the gyro has a slowly drifting bias error;
    # the compass is 0.9 s late and has a 3-deg first-harmonic deviation
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1800.0, 0.1)
    psi = 2.0 * np.sin(2 * np.pi * t / 400.0) + 0.5 * np.sin(2 * np.pi * t / 37.0)
    a1, b1 = np.deg2rad(-2.3), np.deg2rad(-2.4)
    comp = np.interp(t - 0.9, t, psi)
    comp = comp + a1 * np.sin(comp) + b1 * np.cos(comp) + np.deg2rad(0.3) * rng.standard_normal(t.size)
    gyro = psi + 1e-5 * t  # integrated bias error: absorbed by the drift term
    lag, coef, rms = compass_calibration(t, wrap_angle(comp), gyro, 1, np.round(np.arange(0, 2.01, 0.1), 2), 300.0)
    assert lag == pytest.approx(0.9, abs=0.051)
    np.testing.assert_allclose(coef, [a1, b1], atol=np.deg2rad(0.2))
    assert rms < np.deg2rad(0.5)
    fixed = apply_compass_calibration(t, wrap_angle(comp), lag, coef)
    inner = slice(100, -100)  # the lag shift clamps at the ends
    err = wrap_angle(fixed - psi)[inner]
    assert np.sqrt(np.mean(err ** 2)) < np.deg2rad(0.5)
    assert np.sqrt(np.mean(wrap_angle(comp - psi)[inner] ** 2)) > np.deg2rad(2.0)


def test_one_heading_per_keyframe_at_its_own_time():
    t = np.arange(0.0, 30.0, 0.1)
    psi = wrap_angle(np.pi - 0.2 + 0.02 * t)  # crosses +-pi: interpolation must be circular
    nav = _nav(t, psi, 0.02 + 0 * t)
    ev = navigation_events(nav, NavConfig(), heading_times=[5.05, 13.8, 29.0, 40.0])
    hs = [e for e in ev if isinstance(e, Heading)]
    assert [h.t for h in hs] == [5.05, 13.8, 29.0]  # 40 s is outside the log
    np.testing.assert_allclose([wrap_angle(h.psi - (np.pi - 0.2 + 0.02 * h.t)) for h in hs], 0.0, atol=1e-9)
    assert sum(isinstance(e, Control) for e in ev) == t.size - 1
    assert all(a.t <= b.t for a, b in zip(ev[:-1], ev[1:]))
    ev10 = navigation_events(nav, NavConfig(heading_every=10), heading_times=[5.05])
    assert sum(isinstance(e, Heading) for e in ev10) == 30  # the old 1-Hz stream, no keyframe headings


def test_scan_reference_times_are_the_last_ping_and_sectors_split_the_turn():
    # scan timing recovered from the ping log: every line set is stamped with the time of its
    # last ping -- for a whole turn the ping-table time of the key-frame csv end (0.63-0.66 ms
    # earlier, SOURCE.txt); half turns split the 200 pings at ping 100
    from dataclasses import replace

    from linegraph.sources.datasets import load_bundled, point_times, scan_ping_span
    from linegraph.sources.marina.navigation import navigation_series
    from linegraph.frontend.msis_hough import MsisHoughParams
    from linegraph.sources.marina.scans import ScanConfig, scan_events

    data = load_bundled()
    nav = navigation_series(data.dvl, data.mti, NavConfig())
    track = dead_reckon(nav, heading="gyro")
    tp = point_times(data.scans, data.pings)
    idx = range(20, 24)
    cfg = ScanConfig(lines=MsisHoughParams(max_lines=1))
    ev, clouds = scan_events(data.scans, tp, nav.t, track, cfg, idx)
    first, last = scan_ping_span(data.scans.number[list(idx)])
    np.testing.assert_array_equal([e.t for e in ev], data.pings.time[last])
    lag = data.scans.times.end[list(idx)] - np.array([e.t for e in ev])
    assert lag.min() > 0.6e-3 and lag.max() < 0.7e-3
    ev2, clouds2 = scan_events(data.scans, tp, nav.t, track, replace(cfg, sectors_per_turn=2), idx)
    # first half: pings 1..100 (beams 199..100); its stamp is its last ping with an echo
    for e, n, f in zip(ev2[0::2], data.scans.number[list(idx)], first):
        sl = data.scans.scan(int(n - data.scans.number[0]))
        half = (data.scans.beam[sl] >= 100) & (data.scans.beam[sl] > 0)
        assert e.t == tp[sl][half].max() and e.t <= data.pings.time[f + 99]
    np.testing.assert_array_equal([e.t for e in ev2[1::2]], data.pings.time[last])
    assert sum(len(c) for k, c in clouds2.items() if k[0] == 20) == len(clouds[20])


def test_confirm_lines_keeps_walls_seen_in_the_previous_set():
    from linegraph.geometry import Segment
    from linegraph.sources.marina.scans import confirm_lines
    from linegraph.stream import LineObservation, LineScan

    R = np.diag([0.45 ** 2, np.deg2rad(2.0) ** 2])
    wall = lambda x: LineObservation.from_segment(Segment.from_endpoints([x, -5.0], [x, 5.0]), R)  # noqa: E731
    clutter = LineObservation.from_segment(Segment.from_endpoints([-3.0, 8.0], [3.0, 14.0]), R)
    t = np.array([0.0, 10.0])
    track = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])  # 2 m towards the wall at x = 10
    ev = [LineScan(0.0, (wall(10.0),)), LineScan(10.0, (wall(8.0), clutter))]
    out = confirm_lines(ev, t, track, 9.21)
    assert len(out[0].lines) == 1 and len(out[1].lines) == 1
    assert out[1].lines[0].z[0] == pytest.approx(8.0)
    assert confirm_lines(ev, t, track, 0.0) is ev
