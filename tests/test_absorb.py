"""``association.absorb``: an unmatched line lying on a mapped face is dropped instead of
starting a near-duplicate landmark; a parallel wall farther off, the face's back and a
collinear wall past a gap still start landmarks of their own."""

import numpy as np
import pytest

from linegraph.estimation.backends import AssociationConfig, BackendConfig
from linegraph.estimation.backends.association import front_normal, mapped_face
from linegraph.estimation.backends.base import BackendObserver
from linegraph.errors import ConfigError
from linegraph.geometry import common_part_offsets
from tests.test_merging import drive_past

FACE = np.array([[0.0, 4.0], [20.0, 4.0]])               # y = 4, seen from y = 0
FRONT = front_normal((0.0, 0.0, 0.0), (4.0, np.pi / 2))  # its normal towards the observer


def test_common_part_offsets():
    tilted = np.array([[5.0, 4.3], [12.0, 3.6]])  # 5.7 deg off the face, crossing it
    assert common_part_offsets(FACE, tilted, np.deg2rad(10)) == pytest.approx([0.3, 0.4])
    assert common_part_offsets(FACE, tilted, np.deg2rad(5)) is None          # beyond the angle
    assert common_part_offsets(FACE, np.array([[25.0, 4.0], [30.0, 4.0]]), np.deg2rad(10)) is None  # a gap
    # only the common part counts: a segment running past the face's end is judged on 15..20
    long = np.array([[15.0, 4.0], [40.0, 6.5]])
    assert common_part_offsets(FACE, long, np.deg2rad(10)) == pytest.approx([0.0, 0.5])


def test_mapped_face_finds_the_face_a_line_lies_on():
    extents, fronts = FACE[None], np.array([FRONT])
    tilted = np.array([[5.0, 4.3], [12.0, 3.6]])
    assert mapped_face(tilted, FRONT, extents, fronts, (10.0, 3.0)) == 0
    assert mapped_face(tilted + [0.0, 6.0], FRONT, extents, fronts, (10.0, 3.0)) is None  # a wall 6 m behind
    assert mapped_face(tilted, FRONT + np.pi, extents, fronts, (10.0, 3.0)) is None      # the face's back
    # of two faces it lies on, the nearer one
    two = np.stack([FACE, FACE + [0.0, 1.0]])
    assert mapped_face(tilted + [0.0, 0.9], FRONT, two, np.array([FRONT, FRONT]), (10.0, 3.0)) == 1
    assert mapped_face(tilted, FRONT, np.zeros((0, 2, 2)), np.zeros(0), (10.0, 3.0)) is None


def _run(walls, absorb, backend, absorb_as="drop", observers=()):
    """30 s of :func:`tests.test_merging.drive_past` with a gate so tight (alpha = 1e-4) that
    almost every sighting fails it."""
    config = BackendConfig(association=AssociationConfig(alpha=1e-4, absorb=absorb, absorb_as=absorb_as))
    return drive_past(walls, config, backend, 30, observers=observers)


class Recorder(BackendObserver):
    """The calls a run makes: ``("line", k, id, obs)`` and ``("absorb", k, id, obs, use)``."""

    def __init__(self):
        self.calls = []

    def on_line(self, k, landmark_id, observation, new):
        self.calls.append(("line", k, landmark_id, observation))

    def on_absorb(self, k, landmark_id, observation, use):
        self.calls.append(("absorb", k, landmark_id, observation, use))


@pytest.mark.parametrize("backend", ["isam2", "ekf"])
def test_absorb_keeps_one_landmark_per_face_and_the_wall_behind(backend):
    # a step in a quay: y = 4 up to x = 12, y = 10 beyond it, 6 m behind (beyond absorb's 3 m)
    walls = [[[-5.0, 4.0], [12.0, 4.0]], [[8.0, 10.0], [30.0, 10.0]]]
    _, loose = _run(walls, None, backend)
    be, est = _run(walls, (10.0, 3.0), backend)
    ys = lambda e: np.array([lm.line[0] * np.sin(lm.line[1]) for lm in e.landmarks])  # noqa: E731
    # the tight gate starts a landmark at almost every sighting; absorbed, a face keeps one or
    # two (a piece seen ahead of the mapped extent has no common part with it, merging's case)
    assert np.sum(np.abs(ys(loose) - 4) < 0.5) > 5 and np.sum(np.abs(ys(loose) - 10) < 0.5) > 5
    assert 1 <= np.sum(np.abs(ys(est) - 4) < 0.5) <= 2 and 1 <= np.sum(np.abs(ys(est) - 10) < 0.5) <= 2
    assert len(est.landmarks) <= 4 and be.n_absorbed > 20


@pytest.mark.parametrize("backend", ["isam2", "ekf"])
def test_an_absorbed_line_becomes_an_observation_of_its_face(backend):
    walls = [[[-5.0, 4.0], [12.0, 4.0]], [[8.0, 10.0], [30.0, 10.0]]]
    dropped_be, dropped = _run(walls, (10.0, 3.0), backend)
    be, est = _run(walls, (10.0, 3.0), backend, absorb_as="observation")
    ys = np.array([lm.line[0] * np.sin(lm.line[1]) for lm in est.landmarks])
    # still one or two landmarks per face, and as many lines found on a face as when dropped
    assert 1 <= np.sum(np.abs(ys - 4) < 0.5) <= 2 and 1 <= np.sum(np.abs(ys - 10) < 0.5) <= 2
    assert len(est.landmarks) <= 4 and be.n_absorbed > 20
    # every absorbed line is counted on its face: the map holds the observations dropping lost
    n_obs = lambda e: sum(lm.n_obs for lm in e.landmarks)  # noqa: E731
    assert n_obs(est) >= n_obs(dropped) + be.n_absorbed - 2
    if backend == "isam2":  # and each one is a line factor: every line of the run is in the graph
        assert be.n_line_factors == dropped_be.n_line_factors + dropped_be.n_absorbed
    # the face keeps within its wall: the extra observations do not pull it off
    for lm in est.landmarks:
        y = lm.line[0] * np.sin(lm.line[1])
        assert min(abs(y - 4), abs(y - 10)) < 0.1


@pytest.mark.parametrize("backend", ["isam2", "ekf"])
@pytest.mark.parametrize("use", ["drop", "observation", "extent"])
def test_the_observer_hears_every_absorbed_line_and_its_use(backend, use):
    walls = [[[-5.0, 4.0], [12.0, 4.0]], [[8.0, 10.0], [30.0, 10.0]]]
    rec = Recorder()
    be, _ = _run(walls, (10.0, 3.0), backend, absorb_as=use, observers=[rec])
    absorbed = [c for c in rec.calls if c[0] == "absorb"]
    assert len(absorbed) == be.n_absorbed > 20 and {c[4] for c in absorbed} == {use}
    # an observation is heard as a line of the same face; the other uses constrain nothing
    made_lines = {(c[1], c[2], id(c[3])) for c in rec.calls if c[0] == "line"}
    heard = [(c[1], c[2], id(c[3])) in made_lines for c in absorbed]
    assert all(heard) if use == "observation" else not any(heard)


@pytest.mark.parametrize("backend", ["isam2", "ekf"])
def test_an_absorbed_line_grows_its_face_and_constrains_nothing(backend):
    walls = [[[-5.0, 4.0], [12.0, 4.0]], [[8.0, 10.0], [30.0, 10.0]]]
    dropped_be, dropped = _run(walls, (10.0, 3.0), backend)
    be, est = _run(walls, (10.0, 3.0), backend, absorb_as="extent")
    assert be.n_absorbed > 20 and len(est.landmarks) <= 4
    # the same constraints as dropping, so the same counts...
    assert sorted(lm.n_obs for lm in est.landmarks) == sorted(lm.n_obs for lm in dropped.landmarks)
    if backend == "isam2":
        assert be.n_line_factors == dropped_be.n_line_factors
    # ...but the faces reach as far as the pieces found on them (the far wall, seen mostly in
    # pieces that fail the tight gate, is 1.1 m long when they are dropped, 13.4 m here)
    length = lambda e: sum(lm.segment().length for lm in e.landmarks)  # noqa: E731
    assert length(est) > length(dropped) + 5.0
    for lm in est.landmarks:
        y = lm.line[0] * np.sin(lm.line[1])
        assert min(abs(y - 4), abs(y - 10)) < 0.1


def test_absorb_is_validated():
    for bad in [(0.0, 3.0), (10.0, 0.0), (90.0, 3.0), (10.0, np.inf), (10.0,)]:
        with pytest.raises(ConfigError):
            AssociationConfig(absorb=bad)
    with pytest.raises(ConfigError, match="absorb_as"):
        AssociationConfig(absorb_as="keep")
