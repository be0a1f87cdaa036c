"""The pieces that make an iSAM2 step cost what changed: the keyframe's lines as one factor,
anchored landmarks, the vectorised extent test, the sensor's range pre-filter."""

import gtsam
import numpy as np
import pytest

from linegraph.estimation.backends.association import extent_gap, extent_gaps
from linegraph.errors import DataError
from linegraph.factors.gtsam_factors import KeyframeLinesFactor, LineFactor, _anchored_linearise, line_noise_model
from linegraph.line_model import anchored_covariance, from_anchor, to_anchor
from linegraph.sources.sim.line_sensor import LineSensorConfig, _visible_parts_of, visible_parts
from linegraph.stream import Landmark

ZS = [np.array([3.0, -0.05]), np.array([1.5, 1.6]), np.array([6.0, 1.8]), np.array([3.2, -0.1])]
KEYS = [10, 11, 12, 10]                                   # two lines on landmark 10
RS = [np.diag([0.05 ** 2, 0.01 ** 2]) * (1 + i) + 1e-5 for i in range(4)]
ANCHORS = {10: (40.0, -3.0), 11: (0.0, 0.0), 12: (-25.0, 60.0)}


def values(anchored: bool) -> gtsam.Values:
    """A pose and three landmarks (the same W lines, anchored or not), off the measurements."""
    v = gtsam.Values()
    v.insert(0, gtsam.Pose2(1.0, 2.0, 0.3))
    for key, line in zip((10, 11, 12), ([5.0, 0.2], [3.0, 2.0], [-4.0, -1.0])):
        v.insert(key, to_anchor(ANCHORS[key], line) if anchored else np.array(line))
    return v


@pytest.mark.parametrize("robust", [None, "cauchy", "huber"])
@pytest.mark.parametrize("anchored", [False, True])
def test_one_factor_per_keyframe_gives_the_linear_system_of_one_per_line(robust, anchored):
    v = values(anchored)
    anchors = [ANCHORS[k] for k in KEYS] if anchored else None
    per_line = gtsam.NonlinearFactorGraph()
    for z, key, R in zip(ZS, KEYS, RS):
        per_line.add(LineFactor(0, key, z, line_noise_model(R, robust), anchor=ANCHORS[key] if anchored else None))
    grouped = gtsam.NonlinearFactorGraph()
    grouped.add(KeyframeLinesFactor(0, KEYS, ZS, RS, robust, anchors=anchors))
    A1, b1 = per_line.linearize(v).hessian()
    A2, b2 = grouped.linearize(v).hessian()
    np.testing.assert_allclose(A2, A1, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(b2, b1, rtol=1e-10, atol=1e-8)
    if robust is None:                                    # and the same error (what LM compares)
        assert grouped.error(v) == pytest.approx(per_line.error(v), rel=1e-12)


def test_grouped_factor_refuses_mismatched_input():
    with pytest.raises(DataError, match="one landmark key and covariance per measured line"):
        KeyframeLinesFactor(0, KEYS[:2], ZS, RS)
    with pytest.raises(DataError, match="one anchor per line"):
        KeyframeLinesFactor(0, KEYS, ZS, RS, anchors=[(0.0, 0.0)])
    with pytest.raises(DataError, match="measured"):
        KeyframeLinesFactor(0, [10], [[np.nan, 0.0]], RS[:1])


def test_anchor_round_trip_jacobian_and_covariance():
    a, line = (1234.0, -567.0), np.array([12.0, 0.7])
    la = to_anchor(a, line)
    back, (j01,) = from_anchor(a, la)
    np.testing.assert_allclose(back, line, atol=1e-9)
    eps = 1e-6
    num = (np.array(from_anchor(a, la + [0, eps])[0]) - np.array(from_anchor(a, la - [0, eps])[0])) / (2 * eps)
    np.testing.assert_allclose(num, [j01, 1.0], rtol=1e-6)
    P = np.diag([0.01, 1e-4])
    J = np.array([[1.0, j01], [0.0, 1.0]])
    np.testing.assert_allclose(anchored_covariance(a, la, P), J @ P @ J.T)
    # seen from near its anchor, drho/dtheta of the residual is the distance to the anchor (a few
    # metres), not to W's origin (1.4 km): the conditioning of a landmark at the origin
    _, _, H_far = _anchored_linearise((a[0] + 2.0, a[1] - 1.0, 0.6), tuple(line), None, (3.0, 0.1))
    _, _, H_near = _anchored_linearise((a[0] + 2.0, a[1] - 1.0, 0.6), tuple(la), a, (3.0, 0.1))
    assert abs(H_far[0, 1]) > 1000 and abs(H_near[0, 1]) < 5


def test_vectorised_extent_test_is_the_one_landmark_test():
    rng = np.random.default_rng(4)
    lms = [Landmark(i, np.array([rng.uniform(0, 20), rng.uniform(-np.pi, np.pi)]), np.eye(2),
                    rng.uniform(-10, 10, (2, 2))) for i in range(30)]
    obs = rng.uniform(-10, 10, (2, 2))
    gaps = extent_gaps(np.array([lm.line for lm in lms]), np.array([lm.endpoints for lm in lms]), obs)
    np.testing.assert_allclose(gaps, [extent_gap(lm, obs) for lm in lms], atol=1e-12)


def test_sensor_range_prefilter_changes_nothing():
    rng = np.random.default_rng(2)
    walls = rng.uniform(-40, 40, (300, 2, 2))
    cfg = LineSensorConfig(max_range=12.0, fov=np.deg2rad(130.0))
    for pose in ([0.0, 0.0, 0.3], [10.0, -5.0, 2.0], [-30.0, 25.0, -1.0]):
        fast = visible_parts(pose, walls, cfg)
        full = _visible_parts_of(np.asarray(pose[:2]), pose, walls, cfg)
        assert [i for i, _ in fast] == [i for i, _ in full]
        for (_, a), (_, b) in zip(fast, full):
            np.testing.assert_array_equal(a, b)
