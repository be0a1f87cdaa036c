"""The information-driven policy (linegraph.attention.information) on hand-made cases."""

import numpy as np
import pytest

from linegraph.attention.information import (InformationPolicy, information_gain, landmark_information,
                                             pan_candidates, segment_distance)
from linegraph.attention.local_map import visible_lengths
from linegraph.errors import ConfigError, DataError
from linegraph.stream import Landmark


def test_visible_length_of_a_wall_ahead():
    wall = np.array([[[2.0, -1.0], [2.0, 1.0]]])  # 2 m long, 2 m ahead
    L = visible_lengths((0, 0, 0), wall, np.array([0.0, np.pi]), np.deg2rad(90), 4.0, 0.01)
    assert L[0, 0] == pytest.approx(2.0, abs=0.02) and L[1, 0] == 0.0
    # out of range
    assert visible_lengths((0, 0, 0), wall, np.array([0.0]), np.deg2rad(90), 1.5)[0, 0] == 0.0
    assert segment_distance((0, 0, 0), wall)[0] == pytest.approx(2.0)


def test_two_perpendicular_walls_give_more_xy_information_than_one():
    P = np.diag([0.1, 0.1, 0.01])
    lines = np.array([[2.0, 0.0], [2.0, np.pi / 2]])  # x = 2 and y = 2
    info = landmark_information((0, 0, 0), lines, np.zeros((2, 2, 2)), np.diag([0.02 ** 2, np.deg2rad(1) ** 2]))
    g = information_gain(P, info, np.array([[True, False], [False, True], [True, True], [False, False]]))
    assert g[2] > g[0] > 0 and g[2] > g[1] > 0 and g[3] == 0.0
    gf = information_gain(P, info, np.array([[True, True], [False, False]]), criterion="full")
    assert gf[0] > 0 and gf[1] == 0.0
    with pytest.raises(ConfigError):
        information_gain(P, info, np.array([[True, True]]), criterion="trace")
    # an uncertain landmark informs the pose less than a well-known one
    weak = landmark_information((0, 0, 0), lines[:1], np.eye(2)[None] * 1.0, np.diag([0.02 ** 2, 1e-4]))
    assert np.trace(weak[0]) < np.trace(info[0])


def _lm(i, p0, p1):
    from linegraph.geometry import Segment

    s = Segment.from_endpoints(np.array(p0, float), np.array(p1, float))
    return Landmark(i, np.array([s.rho, s.theta]), np.eye(2) * 1e-6, np.array([p0, p1], float))


def test_policy_looks_where_it_reduces_the_larger_uncertainty():
    pol = InformationPolicy(fov=np.deg2rad(77), max_range=4.0, period=2.0, initial_sweep=False)
    # a short wall ahead (x = 3) and one to the left (y = 3): no pan sees both
    lms = [_lm(0, (3, -0.6), (3, 0.6)), _lm(1, (-0.6, 3), (0.6, 3))]
    pan = pol.next_pan_from_estimate(0.0, (0, 0, 0), None, np.diag([0.01, 0.2, 1e-3]), lms, 0.0)
    # y is the uncertain axis: look (far enough) left to see y = 3 and not x = 3; the nearest
    # such pan wins the tie, since any view of the wall gives the same information
    seen = visible_lengths((0, 0, 0), np.stack([lm.endpoints for lm in lms]), np.array([pan]), np.deg2rad(77), 4.0)[0]
    assert pan > np.deg2rad(40) and seen[1] >= 0.3 and seen[0] < 0.3
    pol.reset()
    pan = pol.next_pan_from_estimate(0.0, (0, 0, 0), None, np.diag([0.2, 0.01, 1e-3]), lms, 0.0)
    assert abs(pan) < np.deg2rad(30)  # x uncertain: look ahead at x = 3
    assert pol.last_gains is not None and pol.last_gains.shape == pan_candidates().shape
    # nothing known: the fallback's sweep towards a pan limit
    pol.reset()
    assert abs(pol.next_pan_from_estimate(0.0, (0, 0, 0), None, np.eye(3), [], 0.0)) == pytest.approx(np.pi)
    with pytest.raises(Exception):
        pol.next_pan_from_estimate(0.0, (0, 0, 0), None, np.eye(2), lms, 0.0)


def test_joint_form_equals_marginal_without_correlation_and_discounts_correlated_walls():
    """The joint update of the pose block: the marginal form when landmarks are independent of
    the pose; less gain from a wall mapped from the current (uncertain) pose itself."""
    from linegraph.attention.information import joint_posterior
    from linegraph.line_model import to_world

    pose = np.array([0.5, -0.2, 0.1])
    lines = np.array([[2.0, 0.3], [3.0, 1.9], [1.5, -2.0]])
    P = np.diag([0.04, 0.03, 0.01])
    R = np.diag([0.02 ** 2, np.deg2rad(1.0) ** 2])
    covs = np.array([np.diag([0.01, 0.001])] * 3)
    Sig = np.zeros((9, 9))
    Sig[:3, :3] = P
    for i in range(3):
        Sig[3 + 2 * i:5 + 2 * i, 3 + 2 * i:5 + 2 * i] = covs[i]
    vis = np.array([[1, 0, 0], [1, 1, 0], [1, 1, 1], [0, 0, 0]], bool)
    post = joint_posterior(pose, Sig, lines, R, vis)
    J = np.einsum("cn,nij->cij", vis.astype(float), landmark_information(pose, lines, covs, R))
    assert np.allclose(post, np.linalg.inv(np.linalg.inv(P)[None] + J), atol=1e-12)
    assert np.allclose(post[3], P)  # nothing seen, nothing learnt
    # a wall initialised from this very pose: m = g(x, z), so Sigma_xm = P G_x^T (world coordinates)
    z = np.array([1.2, 0.4])
    m, G_x, G_z = to_world(pose, z)
    Sc = np.zeros((5, 5))
    Sc[:3, :3] = P
    Sc[:3, 3:] = P @ G_x.T
    Sc[3:, :3] = G_x @ P
    Sc[3:, 3:] = G_x @ P @ G_x.T + G_z @ R @ G_z.T
    Su = Sc.copy()
    Su[:3, 3:] = Su[3:, :3] = 0.0
    one = np.array([[True]])
    corr = joint_posterior(pose, Sc, m[None], R, one)[0]
    unc = joint_posterior(pose, Su, m[None], R, one)[0]
    assert np.linalg.det(corr[:2, :2]) > np.linalg.det(unc[:2, :2])  # the correlated wall tells less
    with pytest.raises(DataError):
        joint_posterior(pose, Sig[:5, :5], lines, R, vis)
