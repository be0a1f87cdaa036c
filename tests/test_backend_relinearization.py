"""iSAM2's work per keyframe stays bounded while the trajectory shifts as the map firms up.

A step's latency follows the variables its update relinearises: at the angles' 0.05 threshold
on lengths too, the slow shift of a looping trajectory made dozens of poses relinearise in one
update (hundreds on the 15-minute harbour bag, 150 ms steps). Lengths enter the factors
linearly but for a rotation's lever arm (GraphConfig.relinearize_threshold_length), so their
looser threshold bounds the work without moving the estimate. Machine-independent: counts, not
wall time.
"""

from dataclasses import replace

import numpy as np
import pytest

from linegraph.estimation.backends import make_backend
from linegraph.apps.online import vehicle_backend_config
from linegraph.apps.pipeline import run
from linegraph.sources.sim.scenario import scenario_from_map, simulate
from linegraph.sources.sim.world import map_from_dict

#: the most variables one update may relinearise on the loops below (measured: 7; 76 with
#: lengths at the angles' 0.05)
MAX_RELINEARIZED = 20


@pytest.fixture(scope="module")
def loops():
    """Four laps of an 18 m x 12 m room with an interior wall, a frame every 0.5 s (272 keyframes)."""
    room = [[-3, -5, 15, -5], [15, -5, 15, 7], [15, 7, -3, 7], [-3, 7, -3, -5], [5, 1.5, 8, 1.5]]
    lap = [{"duration": 16.0, "v": 0.6}, {"duration": 6.0, "v": 0.5, "omega": 0.2618},
           {"duration": 6.0, "v": 0.6}, {"duration": 6.0, "v": 0.5, "omega": 0.2618}]
    d = {"name": "loops", "segments": room, "trajectory": {"start": [0.0, 0.0, 0.0], "dt": 0.1, "legs": lap * 4},
         "sensor": {"max_range": 12.0, "fov_deg": 120.0, "sigma_rho": 0.03, "sigma_theta_deg": 0.5, "period": 0.5},
         "noise": {"sigma_v": 0.05, "sigma_vy": 0.05, "sigma_omega_deg": 1.0},
         "compass": {"sigma_deg": 2.0, "period": 1.0}}
    return simulate(scenario_from_map(map_from_dict(d)), seed=1)


def _run(sim, length_threshold=None):
    cfg = vehicle_backend_config()
    if length_threshold is not None:
        cfg = replace(cfg, graph=replace(cfg.graph, relinearize_threshold_length=length_threshold))
    backend = make_backend("isam2", cfg)
    return backend, run(backend, sim.events).estimate


def test_no_update_relinearises_more_than_the_bound(loops):
    backend, _ = _run(loops)
    assert backend.k > 250
    assert 0 < backend.max_relinearized <= MAX_RELINEARIZED


def test_the_angles_threshold_on_lengths_breaks_the_bound(loops):
    # what the bound guards against: the same run with lengths at 0.05 relinearises in bursts
    backend, _ = _run(loops, length_threshold=0.05)
    assert backend.max_relinearized > 3 * MAX_RELINEARIZED


def test_the_looser_length_threshold_keeps_the_estimate(loops):
    # measured: 0.8 mm apart at most; mean error against the truth 0.0483 vs 0.0484 m
    _, est = _run(loops)
    _, tight = _run(loops, length_threshold=0.05)
    assert np.max(np.hypot(*(est.poses[:, :2] - tight.poses[:, :2]).T)) < 0.01
    errors = [np.mean(np.hypot(*(e.poses[1:, :2] - loops.scan_poses[:, :2]).T)) for e in (est, tight)]
    assert errors[0] <= 1.05 * errors[1]
