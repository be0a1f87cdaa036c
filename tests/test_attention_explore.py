"""The attentive policies on new ground (issue 14: pier C) and the association audit."""

import numpy as np
import pytest

from linegraph.attention import make_policy
from linegraph.errors import ConfigError
from linegraph.experiments.association_audit import AssociationAudit, collinear_pairs
from linegraph.experiments.closed_loop import load_active, run_closed_loop

D = np.deg2rad
# pier C in small: a quay along y = 0 mapped behind the vehicle, which runs +X at y = 3
QUAY = np.array([[[0.0, 0.0], [10.0, 0.0]], [[10.0, 0.0], [10.0, -1.0]], [[11.0, -1.0], [11.0, 0.0]]])


def _fly(policy, xs, y, psi, course):
    """Feed the policy a straight track; return the last pan (the PTU at the commanded pan)."""
    pan = 0.0
    for x in xs:
        pan = policy.next_pan(0.0, (x, y, psi), course, QUAY, pan)
    return pan


@pytest.mark.parametrize("name", ["A1", "A2"])
def test_first_pass_looks_ahead_not_back_at_the_walls_just_mapped(name):
    thesis = make_policy(name, initial_sweep=False, fov=D(90), max_range=5.0)
    ours = make_policy(name, initial_sweep=False, explore=True, fov=D(90), max_range=5.0)
    xs = np.arange(0.0, 10.5, 0.5)
    # C's failure mode: the thesis's head turns to the mapped quay beside and behind
    assert abs(_fly(thesis, xs, 3.0, 0.0, 0.0)) > D(60)
    assert _fly(ours, xs, 3.0, 0.0, 0.0) == 0.0 and ours.guarded


def test_revisit_attends_as_the_thesis_does():
    ours = make_policy("A2", initial_sweep=False, explore=True, fov=D(90), max_range=5.0)
    thesis = make_policy("A2", initial_sweep=False, fov=D(90), max_range=5.0)
    _fly(ours, np.arange(0.0, 10.5, 0.5), 3.0, 0.0, 0.0)
    # back along the same lane: the way ahead was driven before
    back = [ours.next_pan(0.0, (8.0, 3.0, np.pi), np.pi, QUAY, 0.0), ours.guarded]
    assert back == [thesis.next_pan(0.0, (8.0, 3.0, np.pi), np.pi, QUAY, 0.0), False]
    assert ours.on_new_ground(np.array([8.0, 3.0, np.pi]), np.pi) is False
    # a lane 6 m off the first one is new ground (revisit radius r_max / 2 = 2.5 m)
    assert ours.on_new_ground(np.array([8.0, 9.0, np.pi]), np.pi) is True
    with pytest.raises(ConfigError):
        make_policy("A2", revisit_radius=0.0)


def test_pier_c_outbound_leg_is_flown_looking_ahead():
    # one draw of pier C: after the initial sweep A2 with explore looks ahead on the way out
    # (the thesis's A2 looked back at the quay, pans -104 to -150 deg, docs/ATTENTION.md)
    asc = load_active("attention_C")
    r = run_closed_loop(asc, "A2", "ukf", seed=0, explore=True)
    out = (r.times > 30.0) & (r.true_poses[:, 0] < 37.0) & (np.abs(r.true_poses[:, 2]) < D(5))
    assert out.sum() > 40 and np.all(np.abs(r.pans_reached[out]) <= D(4))
    thesis = run_closed_loop(asc, "A2", "ukf", seed=0)
    assert np.median(np.abs(thesis.pans_reached[out])) > D(60)


def test_association_audit_counts_right_collinear_and_wrong():
    walls = np.array([[[0, 0], [5, 0]], [[6, 0], [11, 0]], [[0, -1], [5, -1]]], dtype=float)
    same = collinear_pairs(walls)
    assert same[0, 1] and same[1, 0] and not same[0, 2] and same.diagonal().all()
    truth = {}
    audit = AssociationAudit(walls, lambda o: truth.get(o))
    obs = [object() for _ in range(5)]
    for o, w in zip(obs, [0, 0, 1, 2, 2]):
        truth[o] = w
    audit.on_line(0, 7, obs[0], True)   # creates landmark 7 from wall 0
    audit.on_line(1, 7, obs[1], False)  # wall 0 again: right
    audit.on_line(2, 7, obs[2], False)  # wall 1, on wall 0's line: collinear
    audit.on_line(3, 7, obs[3], False)  # wall 2, 1 m off: wrong
    audit.on_line(3, 8, obs[4], True)   # wall 2 gets its own landmark too
    audit.on_line(4, 9, object(), True)  # not the world's observation: not counted
    assert audit.summary() == {"right": 1, "collinear": 1, "wrong": 1, "landmarks": 2, "duplicates": 0}
    assert audit.events == [(3, 2, 0)]
