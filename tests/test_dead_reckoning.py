import numpy as np
import pytest

from linegraph.estimation.backends import make_backend
from linegraph.stream import Control, Heading, LineScan


def test_dead_reckoning_integrates_and_fuses_compass():
    dr = make_backend("dr")
    Q = np.diag([1e-4, 1e-4, 1e-4])
    for k in range(1, 11):
        dr.predict(Control(0.1 * k, 0.1, np.array([1.0, 0.0, 0.0]), Q))
    dr.heading(Heading(1.0, 0.2, 0.01))
    dr.update(LineScan(1.0, ()))
    est = dr.finish()
    assert est.poses[-1, 0] == pytest.approx(1.0, abs=1e-9)
    # the compass pulls psi toward 0.2 by the Kalman gain P/(P + sigma^2)
    P = 1e-4 + 10 * 1e-4 * 0.1 ** 2  # initial 1e-4 plus the yaw-rate noise over 10 steps
    assert est.poses[-1, 2] == pytest.approx(0.2 * P / (P + 1e-4), rel=0.05)
    assert np.all(np.linalg.eigvalsh(est.pose_cov) > 0)
