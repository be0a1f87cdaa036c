"""Landmark merging (linegraph.estimation.backends.merging) and joint-compatibility association (JCBB) on
constructed cases. Merging: a wall that an over-tight
association gate splits into many landmarks becomes one; two parallel walls 2 m apart stay two;
collinear walls with a gap beyond the gap rule stay two; and the test statistic itself."""

import numpy as np
import pytest

from linegraph.estimation.backends import AssociationConfig, BackendConfig, GraphConfig, make_backend
from linegraph.estimation.backends.merging import (EQUALITY_SHARE, branch_difference, equality_sigma, merge_candidates,
                                        merge_statistic)
from linegraph.sources.sim.line_sensor import LineSensorConfig, observe_lines
from linegraph.stream import Control, Landmark, LineScan


def _run(walls, merge_alpha, backend="isam2", steps=40, seed=0):
    """:func:`drive_past` with association's gate made so tight (alpha = 1e-4) that almost
    every sighting starts a landmark of its own, and merging at ``merge_alpha``."""
    cfg = BackendConfig(association=AssociationConfig(alpha=1e-4),
                        graph=GraphConfig(merge_alpha=merge_alpha, relinearize_skip=1))
    return drive_past(walls, cfg, backend, steps, seed)


def drive_past(walls, config: BackendConfig, backend: str = "isam2", steps: int = 40, seed: int = 0,
               observers=()):
    """A vehicle driving along x at 0.5 m/s past ``walls``, one frame a second, estimated by
    ``backend`` with ``config`` and watched by ``observers``: ``(backend, its estimate)``."""
    rng = np.random.default_rng(seed)
    be = make_backend(backend, config, (0.0, 0.0, 0.0))
    for observer in observers:
        be.add_observer(observer)
    sensor = LineSensorConfig(max_range=15.0, fov=np.deg2rad(170), sigma_rho=0.02, sigma_theta=np.deg2rad(0.5))
    Q = np.diag([0.01 ** 2, 0.01 ** 2, 0.002 ** 2])
    for k in range(1, steps + 1):
        be.predict(Control(float(k), 1.0, np.array([0.5, 0.0, 0.0]), Q))
        obs, _ = observe_lines((0.5 * k, 0.0, 0.0), np.asarray(walls, float), sensor, rng)
        be.update(LineScan(float(k), tuple(obs)))
    return be, be.finish()


WALL = [[[-5.0, 4.0], [30.0, 4.0]]]


@pytest.mark.parametrize("backend", ["isam2", "batch"])
def test_a_wall_split_by_a_tight_gate_becomes_one_landmark(backend):
    _, split = _run(WALL, None, backend)
    be, merged = _run(WALL, 0.999, backend)
    assert len(split.landmarks) > 5  # the tight gate makes many
    assert len(merged.landmarks) == 1 and be.merges
    (lm,) = merged.landmarks
    assert lm.line == pytest.approx([4.0, np.pi / 2], abs=0.02)
    assert lm.segment().length > 25.0  # the union of every piece's extent


def test_two_parallel_walls_2m_apart_stay_two():
    # a step in a quay: y = 4 up to x = 12, y = 6 beyond it (its start hidden behind the first)
    be, est = _run([[[-5.0, 4.0], [12.0, 4.0]], [[8.0, 6.0], [30.0, 6.0]]], 0.999)
    ys = sorted(round(float(lm.line[0] * np.sin(lm.line[1])), 1) for lm in est.landmarks)
    assert ys == [4.0, 6.0]


def test_collinear_walls_with_a_gap_beyond_the_rule_stay_two():
    # a 4-m gap along the line, beyond association.max_gap (1 m)
    _, est = _run([[[-5.0, 4.0], [8.0, 4.0]], [[12.0, 4.0], [30.0, 4.0]]], 0.999)
    assert len(est.landmarks) == 2
    ends = sorted(sorted(lm.segment().endpoints()[:, 0]) for lm in est.landmarks)
    assert ends[0][1] < 9.0 and ends[1][0] > 11.0


def test_the_statistic_uses_the_joint_covariance_and_the_branch():
    a = np.array([4.0, np.pi / 2])
    b = np.array([-4.1, -np.pi / 2])  # the same line written in the other branch, 0.1 m off
    d, flip = branch_difference(a, b)
    assert flip and d == pytest.approx([-0.1, 0.0], abs=1e-12)
    C = np.diag([0.01, 1e-4, 0.01, 1e-4])
    d2, _ = merge_statistic(a, b, C)
    assert d2 == pytest.approx(0.01 / 0.02)
    # positively correlated estimates (seen from the same poses) make the same gap less likely
    C[0, 2] = C[2, 0] = -0.009  # b stored flipped: rho_b = -rho, so a positive correlation is negative here
    assert merge_statistic(a, b, C)[0] > 5 * d2


def test_candidates_respect_the_gap_rule():
    def lm(i, x0, x1):
        return Landmark(i, np.array([4.0, np.pi / 2]), np.eye(2) * 1e-4, np.array([[x0, 4.0], [x1, 4.0]]))

    lms = [lm(0, 0, 5), lm(1, 5.5, 9), lm(2, 11, 14)]
    pairs = merge_candidates([1], lms, [True] * 3, 3.0, 0.5, max_gap=1.0)
    assert pairs == [(0, 1)]  # 0.5 m gap: a candidate; 2 m gap to landmark 2: not
    assert merge_candidates([1], lms, [False, True, True], 3.0, 0.5, 1.0) == []  # retired ones never


def test_the_equality_is_tight_against_the_evidence_and_never_singular():
    C = np.diag([0.4 ** 2, 0.03 ** 2, 0.2 ** 2, 0.05 ** 2])
    # a share of the better-known landmark's sigma, per component
    assert np.allclose(equality_sigma(C), EQUALITY_SHARE * np.array([0.2, 0.03]))
    # the wall's own spread wins when it is larger; a degenerate covariance keeps a floor
    assert np.allclose(equality_sigma(C, (0.5, 0.01)), [0.5, 0.01])
    assert np.all(equality_sigma(np.zeros((4, 4))) > 0)


# -- joint compatibility (association.method = "jcbb") ----------------------------------------

from linegraph.estimation.backends.association import associate, chi2_even_quantile, jcbb  # noqa: E402
from linegraph.geometry import Segment  # noqa: E402
from linegraph.stream import LineObservation  # noqa: E402


def test_chi2_even_quantile_matches_the_closed_forms():
    assert chi2_even_quantile(0.99, 2) == pytest.approx(-2 * np.log(0.01), rel=1e-9)
    assert chi2_even_quantile(0.95, 4) == pytest.approx(9.487729, rel=1e-6)
    assert chi2_even_quantile(0.99, 10) == pytest.approx(23.209251, rel=1e-6)


def _obs(rho, theta, sigma=0.05):
    seg = Segment(rho, theta, 4.0, 0.0)
    return LineObservation.from_segment(seg, np.diag([sigma ** 2, np.deg2rad(1.0) ** 2]))


def test_jcbb_takes_the_pairing_a_shared_pose_error_explains():
    """Two parallel walls 1 m apart (y = 3 and y = 4) and a wall x = 5, seen from the origin by a
    vehicle that believes it is at y = 0.6 (its covariance allows it). Nearest neighbour pairs
    both wall lines with the wall y = 4 (the line at 3 m is 0.4 m from its prediction 3.4, 0.6 m
    from the other's 2.4); jointly only y = 3 -> 3, 4 -> 4 explains both by one pose error."""
    lms = [Landmark(0, np.array([3.0, np.pi / 2]), np.eye(2) * 1e-6, np.array([[-5.0, 3.0], [5.0, 3.0]])),
           Landmark(1, np.array([4.0, np.pi / 2]), np.eye(2) * 1e-6, np.array([[-5.0, 4.0], [5.0, 4.0]])),
           Landmark(2, np.array([5.0, 0.0]), np.eye(2) * 1e-6, np.array([[5.0, -5.0], [5.0, 5.0]]))]
    pose = np.array([0.0, 0.6, 0.0])  # the truth is (0, 0, 0)
    P = np.diag([0.01 ** 2, 0.4 ** 2, 1e-6])
    obs = [_obs(3.0, np.pi / 2), _obs(4.0, np.pi / 2), _obs(5.0, 0.0)]  # seen from the true pose
    cfg = AssociationConfig(alpha=0.99, max_gap=20.0)
    assert jcbb(pose, P, lms, obs, cfg) == [0, 1, 2]
    nn = associate(pose, P, lms, obs, cfg)
    assert nn[:2] == [1, 1]  # the individually nearest: one wall twice
    assert associate(pose, P, lms, obs, AssociationConfig(alpha=0.99, max_gap=20.0, method="jcbb")) == [0, 1, 2]


def test_jcbb_leaves_a_line_unpaired_rather_than_break_joint_compatibility():
    """Walls y = 3 and y = 8 seen at 2.5 and 8.5 m: each alone fits a 0.5-m pose error (the pose
    is uncertain by 0.3 m), together they demand opposite shifts of the one pose."""
    lms = [Landmark(0, np.array([3.0, np.pi / 2]), np.eye(2) * 1e-6, np.array([[-5.0, 3.0], [5.0, 3.0]])),
           Landmark(1, np.array([8.0, np.pi / 2]), np.eye(2) * 1e-6, np.array([[-5.0, 8.0], [5.0, 8.0]]))]
    P = np.diag([0.3 ** 2, 0.3 ** 2, 1e-6])
    obs = [_obs(2.5, np.pi / 2), _obs(8.5, np.pi / 2)]
    cfg = AssociationConfig(alpha=0.99, max_gap=20.0)
    assert associate(np.zeros(3), P, lms, obs, cfg) == [0, 1]  # individually both pass
    out = jcbb(np.zeros(3), P, lms, obs, cfg)
    assert out.count(None) == 1


def test_strict_merging_runs_the_whole_marina_log():
    """A fixed 1 mm / 1 mrad equality made iSAM2's elimination fail on the marina ("indeterminant
    linear system" at keyframe 182 once association was sided); sized by the landmarks' own
    sigmas (equality_sigma) the whole log runs, and merges are made."""
    from dataclasses import replace

    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina

    cfg = MarinaJobConfig()
    cfg = replace(cfg, backend=replace(cfg.backend, graph=replace(cfg.backend.graph, merge_alpha=0.999)))
    job = run_marina(cfg, plot=False, progress=False)
    assert job.metrics["keyframes"] == 218 and job.metrics["xy_error_mean"] < 2.5
