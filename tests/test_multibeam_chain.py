"""The full chain: simulated multibeam image -> points -> lines -> iSAM2."""

from dataclasses import replace

import numpy as np

from linegraph.estimation.backends import make_backend
from linegraph.line_model import residual
from linegraph.geometry import Segment
from linegraph.apps.pipeline import run
from linegraph.sources.sim.multibeam import simulate_multibeam
from linegraph.sources.sim.scenario import load_scenario
from linegraph.stream import LineScan


def test_multibeam_chain_lines_are_true_walls_and_isam2_beats_dr():
    sc = load_scenario("loop")
    sim = simulate_multibeam(replace(sc, repeat=1), seed=2)
    scans = [ev for ev in sim.events if isinstance(ev, LineScan)]
    assert np.mean([len(s.lines) for s in scans]) >= 1.5
    # every extracted line, seen from the true pose, matches some true wall within 10 cm / 2 deg
    walls = [Segment.from_endpoints(*w) for w in sc.map.segments]
    worst = 0.0
    for scan, pose in zip(scans, sim.scan_poses):
        for obs in scan.lines:
            best = min(np.max(np.abs(residual(pose, (w.rho, w.theta), obs.z) / [0.10, np.deg2rad(2)]))
                       for w in walls)
            worst = max(worst, best)
    assert worst < 1.0
    est = run(make_backend("isam2"), sim.events).estimate
    dr = run(make_backend("dr"), sim.events).estimate
    e = np.hypot(*(est.poses[1:, :2] - sim.scan_poses[:, :2]).T)
    e_dr = np.hypot(*(dr.poses[:, :2] - sim.scan_poses[:, :2]).T)
    assert e.mean() < 0.5 * e_dr.mean()
