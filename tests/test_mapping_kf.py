"""KF mapper on known poses."""

import numpy as np
import pytest

from linegraph.errors import DataError
from linegraph.geometry import Segment, line_distance
from linegraph.line_model import to_vehicle
from linegraph.estimation.mapping.kf import KFMapper, kf_line_update
from linegraph.stream import LineObservation


def test_kf_line_update_is_the_identity_kalman_update():
    P = np.diag([0.04, 0.01])
    R = np.diag([0.01, 0.0025])
    m, Pn = kf_line_update(np.array([5.0, 0.2]), P, np.array([5.1, 0.25]), R)
    K = P @ np.linalg.inv(P + R)
    assert np.allclose(m, [5.0, 0.2] + K @ [0.1, 0.05])
    assert np.allclose(Pn, (np.eye(2) - K) @ P)
    # the same measurement in the other form gives the same result
    m2, P2 = kf_line_update(np.array([5.0, 0.2]), P, np.array([-5.1, 0.25 + np.pi]), R)
    assert np.allclose(m2, m) and np.allclose(P2, Pn)


def test_kf_mapper_converges_to_the_true_line():
    rng = np.random.default_rng(2)
    wall = Segment.from_endpoints([-5.0, 4.0], [15.0, 4.5])
    R = np.diag([0.1 ** 2, np.deg2rad(2) ** 2])
    mapper = KFMapper()
    errors = []
    for k in range(200):
        pose = np.array([0.05 * k, 0.0, 0.02 * k])
        z_true, _, _ = to_vehicle(pose, [wall.rho, wall.theta])
        z = z_true + rng.normal(0, np.sqrt(np.diag(R)))
        # the extent is irrelevant here
        obs = LineObservation(z, R, Segment(abs(z[0]), z[1], 4.0, 0.0).canonical())
        mapper.step(pose, [obs])
        errors.append(line_distance(mapper.landmarks[0].line, [wall.rho, wall.theta], h=np.deg2rad(10)))
    assert len(mapper.map()) == 1
    lm = mapper.map()[0]
    assert lm.n_obs == 200
    assert errors[-1] < 0.05 and errors[-1] < errors[0]
    # covariance shrinks like 1/n
    assert lm.cov[0, 0] < 5 * R[0, 0] / 200


def test_kf_mapper_keeps_separate_walls_and_rejects_bad_pose():
    R = np.diag([0.02 ** 2, np.deg2rad(1) ** 2])
    mapper = KFMapper()
    a = LineObservation.from_segment(Segment.from_endpoints([5, -2], [5, 2]), R)
    b = LineObservation.from_segment(Segment.from_endpoints([-2, 3], [2, 3]), R)
    assert mapper.step(np.zeros(3), [a, b]) == [0, 1]
    assert mapper.step(np.zeros(3), [b, a]) == [1, 0]
    assert len(mapper.lines()) == 2
    with pytest.raises(DataError):
        mapper.step(np.array([np.nan, 0, 0]), [a])
