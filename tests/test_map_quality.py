"""Map quality without ground truth (linegraph.estimation.mapping.quality): near-duplicate pairs, their
split by facing, echo support; and a landmark's front in map.json."""

import numpy as np

from linegraph.estimation.mapping.quality import duplicate_pairs, duplicate_pairs_same_face, echo_support, map_quality
from linegraph.stream import Estimate, Landmark

WALL = np.array([[0.0, 0.0], [20.0, 0.0]])


def _shifted(seg, dy, dx=0.0):
    return seg + np.array([dx, dy])


def test_one_wall_twice_is_a_pair_and_separate_walls_are_not():
    # the same wall fitted 1 m apart, overlapping: one pair at 10 deg / 3 m
    assert duplicate_pairs(np.stack([WALL, _shifted(WALL, 1.0, 5.0)])) == 1
    # parallel walls 5 m apart: none at 3 m, one at 15 deg / 5 m
    assert duplicate_pairs(np.stack([WALL, _shifted(WALL, 4.9)])) == 0
    assert duplicate_pairs(np.stack([WALL, _shifted(WALL, 4.9)]), 15.0, 5.0) == 1
    # collinear walls with a gap along the line: no common part, no pair
    assert duplicate_pairs(np.stack([WALL, _shifted(WALL, 0.0, 25.0)])) == 0
    # 20 deg apart: not the same wall at 10 deg
    turned = np.array([[0.0, 0.0], [20.0 * np.cos(0.35), 20.0 * np.sin(0.35)]])
    assert duplicate_pairs(np.stack([WALL, turned])) == 0


def test_two_faces_of_a_pontoon_are_not_a_same_face_duplicate():
    segs = np.stack([WALL, _shifted(WALL, 2.0)])  # a 2 m pontoon's two edges
    facing_out = np.array([-np.pi / 2, np.pi / 2])  # seen from south and from north
    assert duplicate_pairs(segs) == 1
    assert duplicate_pairs_same_face(segs, facing_out) == 0
    # one face mapped twice (both seen from the south), and an unknown front: same face
    assert duplicate_pairs_same_face(segs, np.array([-np.pi / 2, -np.pi / 2 + 2 * np.pi])) == 1
    assert duplicate_pairs_same_face(segs, np.array([-np.pi / 2, np.nan])) == 1
    q = map_quality(segs, fronts=facing_out)
    assert q["duplicate_pairs_10deg_3m"] == 1 and q["duplicate_pairs_10deg_3m_same_face"] == 0


def test_echo_support_is_the_share_of_the_segment_on_echoes():
    on = np.c_[np.linspace(0, 20, 81), np.zeros(81)]
    assert echo_support(WALL[None], on) == 1.0
    assert echo_support(WALL[None], on + [0.0, 2.0]) == 0.0
    half = on[on[:, 0] <= 10.0]
    assert 0.45 < echo_support(WALL[None], half) < 0.56


def test_landmark_front_goes_into_the_map_and_the_estimate():
    lm = Landmark(3, np.array([0.0, np.pi / 2]), np.eye(2) * 1e-2, WALL.copy(), 4, front=-np.pi / 2)
    assert lm.to_dict()["front"] == round(-np.pi / 2, 9)
    assert "front" not in Landmark(4, np.array([0.0, np.pi / 2]), np.eye(2) * 1e-2, WALL.copy()).to_dict()
    est = Estimate(np.zeros(1), np.zeros((1, 3)), np.eye(3), [lm, Landmark(4, lm.line, lm.cov, WALL.copy())])
    assert np.array_equal(est.landmark_fronts(), [-np.pi / 2, np.nan], equal_nan=True)


def test_a_non_finite_front_is_refused():
    import pytest

    from linegraph.errors import DataError

    for bad in (np.nan, np.inf, 1e9):
        with pytest.raises(DataError, match="front"):
            Landmark(0, np.array([0.0, np.pi / 2]), np.eye(2) * 1e-2, WALL.copy(), front=bad)
