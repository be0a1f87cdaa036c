"""The attentive policies on new ground (pier C) and the association audit."""

import numpy as np
import pytest

from linegraph.attention import make_policy
from linegraph.errors import ConfigError
from linegraph.apps.experiments.association_audit import AssociationAudit, collinear_pairs
from linegraph.apps.experiments.closed_loop import load_active, run_closed_loop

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


# -- the information-driven policy on new ground (the default attentive policy) ------------------

def _landmark(i, p0, p1, var=1e-6):
    from linegraph.geometry import Segment
    from linegraph.stream import Landmark

    s = Segment.from_endpoints(np.array(p0, float), np.array(p1, float))
    return Landmark(i, np.array([s.rho, s.theta]), np.eye(2) * var, np.array([p0, p1], float))


def _fly_ig(explore, xs):
    """IG along y = 3 past a quay mapped along y = 0 (C in small); the PTU reaches each command."""
    from linegraph.attention.information import InformationPolicy

    pol = InformationPolicy(fov=D(90), max_range=5.0, period=1.0, initial_sweep=False, explore=explore)
    quay = [_landmark(0, (0, 0), (10, 0))]
    pans, pan, last = [], D(-120), None
    for x in xs:
        pan = pol.next_pan_from_estimate(0.0, (x, 3.0, 0.0), 0.0, np.diag([0.05, 0.05, 1e-3]), quay, pan,
                                         frame_pose=last)
        last = (x, 3.0, 0.0)
        pans.append(pan)
    return np.array(pans)


def test_ig_on_new_ground_turns_from_the_mapped_quay_to_the_way_ahead():
    xs = np.arange(0.0, 10.5, 1.0)
    # without the value of unseen space, the head stays on the quay behind (C's failure mode)
    assert np.all(_fly_ig(False, xs) < D(-100))
    # with it, the head comes round to the way ahead, where both sides are still unseen
    ours = _fly_ig(True, xs)
    assert np.all(np.abs(ours[3:]) < D(60)) and ours.max() > 0


def test_coverage_counts_what_was_seen_and_weights_what_stays_in_reach():
    from linegraph.attention.coverage import Coverage, wedge_points

    cov = Coverage(D(90), 5.0, 0.5)
    pans = np.array([0.0, np.pi / 2, np.pi])
    assert np.allclose(cov.unseen_fraction((0, 0, 0), pans), 1.0)
    # standing still every point stays in reach: the plain unseen fraction
    assert np.allclose(cov.unseen_in_reach((0, 0, 0), pans, None), 1.0)
    # moving along +x: ahead stays in reach longest, behind leaves it
    w = cov.unseen_in_reach((0, 0, 0), pans, 0.0)
    assert w[0] > w[1] > w[2] > 0
    cov.add((0, 0, 0), 0.0)
    f = cov.unseen_fraction((0, 0, 0), np.array([0.0, np.pi / 4, np.pi / 2, np.pi]))
    assert f[0] == 0.0 and f[3] == 1.0 and f[2] > 0.9  # the abeam wedge only touches the one ahead
    assert 0.35 < f[1] < 0.65  # the wedge at 45 deg shares half of it
    # about one template point per cell of the wedge's area
    assert len(wedge_points(D(90), 5.0, 0.5)) == pytest.approx(np.pi * 25 / 4 / 0.25, rel=0.1)


def test_walls_the_association_could_confuse_are_flagged_ambiguous():
    from linegraph.attention.information import ALIAS_GATE, ambiguous

    # the two x-parallel faces of a 0.8-m pillar, seen from 3 m south; and a wall far along the line
    faces = [_landmark(0, (4.6, 3.0), (5.4, 3.0)), _landmark(1, (4.6, 3.8), (5.4, 3.8)),
             _landmark(2, (12.0, 3.0), (13.0, 3.0))]
    lines = np.array([lm.line for lm in faces])
    covs = np.array([lm.cov for lm in faces])
    ends = np.array([lm.endpoints for lm in faces])
    R = np.diag([0.02 ** 2, D(1) ** 2])
    drifted = ambiguous((5.0, 0.0, 0.0), np.diag([0.3 ** 2, 0.3 ** 2, 1e-3]), lines, covs, ends, R, ALIAS_GATE, 1.0)
    assert drifted.tolist() == [True, True, False]  # the far wall is 6.6 m along the line: no overlap
    sure = ambiguous((5.0, 0.0, 0.0), np.diag([0.05 ** 2, 0.05 ** 2, 1e-4]), lines, covs, ends, R, ALIAS_GATE, 1.0)
    assert not sure.any()
    assert ALIAS_GATE == pytest.approx(9.21034, abs=1e-5)


def test_isam2_gives_the_joint_pose_landmark_covariance_in_world_coordinates():
    asc = load_active("attention_A")
    from linegraph.attention.policies import Forward
    from linegraph.attention.ptu import PanTiltUnit
    from linegraph.apps.experiments.active_world import ActiveWorld
    from linegraph.apps.experiments.attention_hook import AttentionHook
    from linegraph.apps.experiments.closed_loop import _loop_backend
    from linegraph.apps.pipeline import run

    be = _loop_backend(asc, "FWD", "isam2", None)
    world = ActiveWorld(asc, 0, PanTiltUnit(asc.ptu, pan=0.0), sensing=True)
    run(be, world.events(), hooks=[AttentionHook(Forward(), world)])
    est = be.estimate()
    ids = [lm.id for lm in est.landmarks[:3]]
    J = be.pose_landmark_covariance(ids)
    assert J.shape == (9, 9) and np.allclose(J, J.T) and np.all(np.linalg.eigvalsh(J) > 0)
    assert np.allclose(J[:3, :3], est.pose_cov, atol=1e-12)  # the world-frame pose marginal
    # each landmark block is the W covariance the estimate reports (anchored lines moved to W)
    for i, lm in enumerate(est.landmarks[:3]):
        assert np.allclose(J[3 + 2 * i:5 + 2 * i, 3 + 2 * i:5 + 2 * i], lm.cov, rtol=1e-9, atol=1e-14)
    assert np.abs(J[:3, 3:]).max() > 1e-6  # the cross terms the marginal form leaves out


def test_pier_c_ig_maps_the_pillars_on_the_way_out_and_beats_the_thesis():
    # one draw of pier C, iSAM2: the default attentive policy (IG) against the thesis's A2
    asc = load_active("attention_C")
    ig = run_closed_loop(asc, "IG", "isam2", seed=1)
    a2 = run_closed_loop(asc, "A2", "isam2", seed=1)
    out = (ig.times > 30.0) & (ig.true_poses[:, 0] < 37.0) & (np.abs(ig.true_poses[:, 2]) < D(5))
    # outbound, A2 looks right at the quay; IG also looks left, where the pillars are
    assert np.mean(ig.pans_reached[out] > D(10)) > 0.25 and np.mean(a2.pans_reached[out] > D(10)) < 0.05
    assert ig.xy_errors.mean() < 0.5 * a2.xy_errors.mean()
