"""Regression: a long corridor without a compass runs to the end.

A corridor far out in W without a compass: with landmarks kept as W lines a wall kilometres
from the origin has drho/dtheta ~ its distance, the elimination loses every digit and GTSAM
stops with "indeterminant linear system" (here at keyframe 29, five kilometres out; a
corridor run from the origin met it at keyframe 1449). Anchored landmarks keep the system as
well conditioned there as at the origin (docs/METHOD.md §3)."""

import numpy as np
import pytest

from linegraph.estimation.backends import BackendConfig, make_backend
from linegraph.estimation.loop import run
from linegraph.sources.sim.scenario import simulate
from linegraph.sources.sim.survey import SurveyConfig, survey_scenario


@pytest.mark.parametrize("name", ["isam2", "batch"])
def test_long_corridor_without_compass_finishes(name):
    sc = survey_scenario(SurveyConfig(keyframes=120, corridor=True, compass_sigma_deg=None, start_x=5000.0))
    sim = simulate(sc, seed=1)
    result = run(make_backend(name, BackendConfig(), sc.start), sim.events)
    est = result.estimate
    assert len(est.poses) == 121                            # every keyframe, none refused
    err = np.hypot(*(est.poses[1:, :2] - sim.scan_poses[:, :2]).T)
    assert err.max() < 1.0                                  # and a sound answer, not just an answer
    assert len(est.landmarks) >= 30
    for lm in est.landmarks:                                # W lines and covariances out
        assert np.all(np.isfinite(lm.line)) and np.all(np.linalg.eigvalsh(lm.cov) > 0)
