"""Robust (M-estimator) line updates in the EKF/UKF: outliers pull the state less."""

import numpy as np
import pytest

from linegraph.estimation.backends import BackendConfig, make_backend
from linegraph.errors import ConfigError
from linegraph.geometry import Segment
from linegraph.robust import robust_weight
from linegraph.stream import LineObservation, LineScan


def test_robust_weights():
    assert robust_weight(1.0, "huber") == 1.0
    assert robust_weight(16.0, "huber") == pytest.approx(1.345 / 4.0)
    assert robust_weight(0.0, "cauchy") == 1.0
    assert robust_weight(2.385 ** 2, "cauchy") == pytest.approx(0.5)
    assert robust_weight(np.inf, "cauchy") < 1e-3
    with pytest.raises(ConfigError):
        robust_weight(1.0, "tukey")


@pytest.mark.parametrize("name", ["ekf", "ukf"])
def test_outlier_moves_the_robust_filter_less(name):
    R = np.diag([0.05 ** 2, np.deg2rad(1.0) ** 2])
    wall = LineObservation.from_segment(Segment.from_endpoints([4.0, -2.0], [4.0, 2.0]), R)
    # 3 sigma-of-S off in rho: inside the 99 % gate with these covariances, but an outlier
    off = LineObservation.from_segment(Segment.from_endpoints([4.25, -2.0], [4.25, 2.0]), R)
    shifts = {}
    for robust in (None, "cauchy"):
        f = make_backend(name, BackendConfig(robust=robust, initial_sigma=(0.05, 0.05, 0.01)))
        f.update(LineScan(0.0, (wall,)))
        x0 = f.x[3:5].copy()
        f.update(LineScan(1.0, (off,)))
        assert len(f.landmarks) == 1  # associated, not a new landmark
        shifts[robust] = abs(f.x[3] - x0[0])  # the landmark's rho
    assert shifts["cauchy"] < 0.6 * shifts[None]
