"""The filter-slam scenario (docs/METHOD.md §6): its shape, and the filters on it (seed 1)."""

import numpy as np
import pytest

from linegraph.estimation.backends import BackendConfig, FilterConfig, make_backend
from linegraph.line_model import configuration
from linegraph.apps.pipeline import run
from linegraph.evaluation.evaluate import xy_errors
from linegraph.sources.sim.scenario import load_scenario, simulate
from linegraph.stream import LineScan


@pytest.fixture(scope="module")
def sim():
    return simulate(load_scenario("filter_slam"), seed=1)


def test_scenario_matches_the_description(sim):
    sc = sim.scenario
    xmin, ymin, xmax, ymax = sc.map.bounds()
    assert (xmax - xmin) * (ymax - ymin) == pytest.approx(224.0, rel=0.02)
    # interior walls: segments with no endpoint on the bounding box
    on_box = lambda p: min(abs(p[0] - xmin), abs(p[0] - xmax), abs(p[1] - ymin), abs(p[1] - ymax)) < 1e-6
    assert any(not on_box(s[0]) and not on_box(s[1]) for s in sc.map.segments)
    rates = np.abs([np.rad2deg(leg.omega) for leg in sc.legs])
    assert rates.min() == pytest.approx(0.5) and rates.max() == pytest.approx(8.0)
    assert all(leg.v == 0.5 for leg in sc.legs)
    assert np.allclose(sc.sigma_u, [0.05, 0.05, np.deg2rad(1.15)])
    assert sc.sensor.max_range == 10.0 and sc.sensor.fov == pytest.approx(np.pi / 2)
    assert np.allclose(sim.gt_poses[-1], sim.gt_poses[0], atol=1e-6)       # back at the start


def test_scenario_passes_through_sign_flip_configurations(sim):
    walls = sim.scenario.map.as_segments()
    scans = [e for e in sim.events if isinstance(e, LineScan)]
    counts = np.zeros(5, int)
    for pose, scan, ids in zip(sim.scan_poses, scans, sim.scan_walls):
        for obs, w in zip(scan.lines, ids):
            counts[configuration(pose, (walls[w].rho, walls[w].theta), obs.z)] += 1
    assert counts[2:].sum() > 0.1 * counts.sum()


def test_filters_under_half_of_dead_reckoning_and_single_model_worse(sim):
    err = {}
    for label, name, kw in [("dr", "dr", {}), ("ekf", "ekf", {}), ("ukf", "ukf", {}),
                            ("ekf_single", "ekf", {"config": BackendConfig(filter=FilterConfig(observation_model="single"))})]:
        est = run(make_backend(name, **kw), sim.events).estimate
        err[label] = xy_errors(est.times, est.poses, sim.gt_times, sim.gt_poses).mean()
    assert err["ekf"] < 0.5 * err["dr"] and err["ukf"] < 0.5 * err["dr"]
    assert err["ekf_single"] > 2.0 * err["ekf"]
