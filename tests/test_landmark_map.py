"""The landmark store: one place for every landmark's line, extent, front, anchor and count."""

import numpy as np
import pytest

from linegraph.estimation.backends import BackendConfig, make_backend
from linegraph.estimation.backends.config import AssociationConfig
from linegraph.estimation.backends.landmarks import INITIAL_CAPACITY, LandmarkMap
from linegraph.geometry import Segment
from linegraph.line_model import to_world
from linegraph.stream import LineObservation

R = np.diag([0.05, 0.02]) ** 2


def _wall(y, x0, x1):
    """The observation from the origin (heading 0) of the wall ``y = const > 0`` between ``x0``
    and ``x1`` (along the line's direction ``t = (-1, 0)`` a point at ``x`` sits at ``-x``)."""
    z = np.array([y, np.pi / 2])
    return LineObservation(z, R, Segment(y, np.pi / 2, x1 - x0, -(x0 + x1) / 2))


def _assert_in_step(store: LandmarkMap):
    assert len(store.lines) == len(store.extents) == len(store.fronts) == len(store)
    for j, lm in enumerate(store.landmarks):
        assert lm.id == j
        assert np.array_equal(store.lines[j], lm.line)
        assert np.array_equal(store.extents[j], lm.endpoints)


def test_arrays_follow_every_write_past_the_initial_capacity():
    store = LandmarkMap(capacity=2)
    pose = np.array([1.0, -2.0, 0.3])
    for i in range(5):
        line = np.array([3.0 + i, 0.1 * i])
        j = store.add(pose, line, np.eye(2), np.array([[0.0, 1.0], [1.0, 1.0]]) * i)
        assert j == i and store.anchor(j) == (1.0, -2.0)
    _assert_in_step(store)
    store.set_line(3, np.array([9.0, 0.5]))
    store.set_lines(np.arange(10.0).reshape(5, 2) + 1.0)
    store.set_extent(1, np.array([[2.0, 2.0], [3.0, 3.0]]))
    _assert_in_step(store)
    assert store.landmarks[0].line is not store.landmarks[1].line
    # the front faces the pose that started the landmark: it stands on the negative side of line 0
    assert store.front(0) == pytest.approx(0.0 + np.pi)
    assert INITIAL_CAPACITY >= 2


def test_observe_and_retire_grow_extents_and_counts():
    store = LandmarkMap()
    pose = np.zeros(3)
    for x0, x1 in ((0.0, 2.0), (4.0, 6.0)):
        store.add(pose, to_world(pose, _wall(5.0, x0, x1).z)[0], np.eye(2), np.array([[x0, 5.0], [x1, 5.0]]))
    store.observe(0, np.array([[-1.0, 5.0], [1.0, 5.0]]))
    assert store.landmarks[0].n_obs == 2
    assert sorted(store.extents[0][:, 0]) == pytest.approx([-1.0, 2.0])
    store.retire(0, 1)
    assert store.retired == {1} and store.landmarks[0].n_obs == 3
    assert sorted(store.extents[0][:, 0]) == pytest.approx([-1.0, 6.0])
    assert [lm.id for lm in store.active()] == [0]
    lines, extents, fronts = store.arrays_of(store.active())
    assert lines.shape == (1, 2) and extents.shape == (1, 2, 2) and fronts.shape == (1,)
    _assert_in_step(store)


def test_a_short_piece_on_a_mapped_face_is_absorbed_and_counted():
    store = LandmarkMap()
    pose = np.zeros(3)
    face = _wall(5.0, -10.0, 10.0)
    store.add(pose, to_world(pose, face.z)[0], np.eye(2), np.array([[-10.0, 5.0], [10.0, 5.0]]))
    on_face, elsewhere = _wall(5.1, 1.0, 2.0), _wall(9.0, 1.0, 2.0)
    kept = store.off_mapped_faces(pose, [on_face, elsewhere], absorb=(10.0, 0.5))
    assert kept == [elsewhere] and store.n_absorbed == 1


def test_tentative_lines_are_confirmed_after_enough_sightings_and_expire_otherwise():
    store = LandmarkMap()
    pose, cov = np.zeros(3), np.eye(3) * 1e-4
    started = []
    start = lambda pending, ends, line: started.append((len(pending), line.copy()))
    obs = _wall(5.0, -1.0, 1.0)
    for k in range(3):
        store.gather_tentative(k, pose, cov, cov, [obs], AssociationConfig(), 3, start)
    assert len(started) == 1 and started[0][0] == 3 and store.tentative == []
    store.gather_tentative(3, pose, cov, cov, [obs], AssociationConfig(), 3, start)
    assert len(store.tentative) == 1
    store.expire_tentative(8, lifetime=5)
    assert len(store.tentative) == 1
    store.expire_tentative(9, lifetime=5)
    assert store.tentative == []


@pytest.mark.parametrize("name", ["isam2", "ekf", "ukf"])
def test_every_line_backend_keeps_its_landmarks_in_the_store(name):
    b = make_backend(name, BackendConfig())
    assert isinstance(b.map, LandmarkMap) and b.landmarks is b.map.landmarks and b.n_absorbed == 0
