"""GM-PHD mapper: each step on hand-made mixtures, then a mapping run on known poses."""

import numpy as np
import pytest

from linegraph.errors import ConfigError, DataError
from linegraph.geometry import Segment, line_distance, wrap_angle
from linegraph.estimation.mapping.phd import (GaussianMixture, GMPHDMapper, PHDConfig, cap, detection_probability, extract, merge,
                                   predict, prune, update)
from linegraph.sources.sim.line_sensor import LineSensorConfig, observe_lines

C = np.diag([0.01, 1e-3])


def gm(weights, means, covs=None):
    n = len(weights)
    return GaussianMixture(np.array(weights, float), np.array(means, float), np.array(covs if covs is not None else [C] * n))


def test_prune_drops_light_components_without_renormalising():
    g = prune(gm([1e-6, 0.5, 2e-5, 1e-5], [[1, 0], [2, 0], [3, 0], [4, 0]]), 1e-5)
    assert np.allclose(g.weights, [0.5, 2e-5, 1e-5])
    assert np.allclose(g.means[:, 0], [2, 3, 4])


def test_merge_combines_close_components_only():
    g = merge(gm([0.6, 0.3, 0.8], [[5.0, 0.10], [5.05, 0.11], [9.0, 1.0]]), 4.0)
    assert len(g) == 2
    assert g.expected_count == pytest.approx(1.7)
    i = int(np.argmin(np.abs(g.means[:, 0] - 5)))
    assert g.weights[i] == pytest.approx(0.9)
    assert np.allclose(g.means[i], (0.6 * np.array([5.0, 0.10]) + 0.3 * np.array([5.05, 0.11])) / 0.9, atol=1e-6)
    # spread of the means enters the merged covariance
    assert g.covs[i][0, 0] > C[0, 0]


def test_merge_across_pi_and_across_the_two_forms_of_a_line():
    # the same line near the origin written both ways, and angles on both sides of +/-pi
    a = [0.05, np.pi - 0.01]
    b = [-0.04, 0.0 - 0.005]          # = (0.04, pi - 0.005): the same line, other form
    c = [0.06, -np.pi + 0.01]
    g = merge(gm([0.5, 0.4, 0.3], [a, b, c]), 4.0)
    assert len(g) == 1
    assert g.means[0, 0] >= 0
    assert abs(wrap_angle(g.means[0, 1] - np.pi)) < 0.02
    assert np.all(np.linalg.eigvalsh(g.covs[0]) > 0)


def test_cap_keeps_the_heaviest():
    w = rng_w = np.random.default_rng(0).uniform(0, 1, 150)
    g = cap(gm(w, np.c_[np.arange(150.0), np.zeros(150)]), 100)
    assert len(g) == 100
    assert np.allclose(np.sort(g.weights)[::-1], np.sort(rng_w)[::-1][:100])
    with pytest.raises(ConfigError):
        cap(g, 0)


def test_extract_above_half():
    lines = extract(gm([0.2, 0.51, 1.3, 0.5], [[1, 0], [2, 0], [3, 0], [4, 0]]), 0.5)
    assert [round(x.weight, 2) for x in lines] == [1.3, 0.51]
    assert lines[0].line[0] == 3


def test_predict_applies_survival():
    g = predict(gm([1.0, 0.5], [[1, 0], [2, 0]]), PHDConfig())
    assert np.allclose(g.weights, [0.97, 0.485])


def test_update_detected_component_is_a_kalman_update():
    cfg = PHDConfig(clutter_rate=0.0)
    prior = gm([1.0], [[5.0, 0.3]])
    z = np.array([[5.2, 0.32]])
    R = np.array([np.diag([0.01, 1e-3])])
    post, births = update(prior, z, R, np.array([0.99]), cfg)
    assert len(post) == 2
    assert post.weights[0] == pytest.approx(0.01)                 # missed: (1 - p_D) w
    assert post.weights[1] == pytest.approx(1.0, abs=1e-6)        # no clutter: all of it
    K = C @ np.linalg.inv(C + R[0])
    assert np.allclose(post.means[1], [5.0, 0.3] + K @ (z[0] - [5.0, 0.3]))
    assert np.allclose(post.covs[1], (np.eye(2) - K) @ C)
    assert births.expected_count < 1e-6                           # explained: no birth


def test_update_in_the_other_form_and_births_of_new_lines():
    cfg = PHDConfig(clutter_rate=1.0)
    prior = gm([1.0], [[0.1, 0.5]])
    # the same line measured in its other form, and an unrelated line
    z = np.array([[-0.12, 0.5 + np.pi - 0.01], [7.0, 2.0]])
    R = np.array([np.diag([0.01, 1e-3])] * 2)
    post, births = update(prior, z, R, np.array([0.99]), cfg)
    det = post.subset(np.arange(1, 3))                            # comps for measurement 0 and 1
    assert det.weights[0] > 0.9 and det.weights[1] < 1e-6
    assert line_distance(det.means[0], [0.11, 0.5 - 0.005], h=np.deg2rad(10)) < 0.05
    # the explained measurement leaves almost nothing to birth, the new line a full birth
    assert births.weights.max() == pytest.approx(cfg.birth_weight, rel=1e-3)
    new = births.subset(np.argmax(births.weights))
    assert np.allclose(new.means[0], [7.0, 2.0])
    assert births.weights.min() < 1e-3 * cfg.birth_weight or len(births) == 1
    assert np.all(births.means[:, 0] >= 0)


def test_detection_probability_field_of_view():
    cfg = PHDConfig(max_range=10.0, fov=np.deg2rad(90))
    means = np.array([[5.0, 0.0], [5.0, np.pi], [20.0, 0.0], [3.0, np.pi / 2]])
    # ahead, behind, too far, to the left (its chord within range reaches the FoV)
    pd = detection_probability(means, (0.0, 0.0, 0.0), cfg)
    assert pd[0] == 0.99 and pd[1] == 0.0 and pd[2] == 0.0 and pd[3] == 0.99


def test_mixture_validation():
    with pytest.raises(DataError):
        GaussianMixture(np.ones(2), np.zeros((3, 2)), np.zeros((2, 2, 2)))
    with pytest.raises(ConfigError):
        PHDConfig(p_detection=1.5)


def five_walls():
    """A closed 5-sided room around the origin."""
    pts = np.array([[-6, -5], [10, -5], [12, 4], [2, 10], [-7, 5]], float)
    return np.stack([np.stack([pts[i], pts[(i + 1) % 5]]) for i in range(5)])


@pytest.mark.parametrize("noise,clutter", [((0.05, np.deg2rad(1.0)), 0), ((0.15, np.deg2rad(2.0)), 2)])
def test_phd_maps_a_five_wall_room_on_known_poses(noise, clutter):
    rng = np.random.default_rng(5)
    walls = five_walls()
    sensor = LineSensorConfig(max_range=12.0, fov=np.deg2rad(360.0 - 1e-6), sigma_rho=noise[0], sigma_theta=noise[1])
    mapper = GMPHDMapper(PHDConfig(clutter_rate=max(clutter, 0.1), max_range=12.0, fov=2 * np.pi))
    pose = np.array([0.0, 0.0, 0.0])
    for k in range(40):
        pose = pose + np.r_[rng.normal(0, 0.3, 2), rng.normal(0, 0.3)]
        obs, _ = observe_lines(pose, walls, sensor, rng)
        for _ in range(rng.poisson(clutter)):   # clutter: random short lines
            seg = Segment(rng.uniform(0.5, 12), rng.uniform(-np.pi, np.pi), 1.0, rng.uniform(-3, 3))
            from linegraph.stream import LineObservation

            obs.append(LineObservation.from_segment(seg, sensor.R))
        mapper.step(pose, obs)
    truth = [Segment.from_endpoints(*w) for w in walls]
    found = 0
    for w in truth:
        d = [line_distance(l, [w.rho, w.theta], h=np.deg2rad(10)) for l in mapper.lines()]
        found += bool(d) and min(d) < 0.3
    assert found >= 4
    assert len(mapper.lines()) <= 7
    assert len(mapper.mixture) <= 100


def test_predict_fov_survival_keeps_the_weight_out_of_view():
    cfg = PHDConfig(survival="fov")
    g = predict(gm([1.0, 0.5], [[1, 0], [2, 0]]), cfg, np.array([0.99, 0.0]))
    assert np.allclose(g.weights, [0.97, 0.5])
    with pytest.raises(ConfigError, match="p_D"):
        predict(gm([1.0], [[1, 0]]), cfg)


@pytest.mark.parametrize("field,value", [("detection", "sonar"), ("survival", "nowhere"), ("min_visible_length", -1.0)])
def test_phd_config_refuses_unknown_models(field, value):
    with pytest.raises(ConfigError, match=field):
        PHDConfig(**{field: value})


def _two_walls_ahead(cfg):
    """A mapper holding walls x = 3 and x = 5, both extracted, the sensor at the origin facing +x."""
    mapper = GMPHDMapper(cfg)
    mapper.mixture = gm([1.0, 1.0], [[3.0, 0.0], [5.0, 0.0]])
    mapper.step((0.0, 0.0, 0.0), [])
    return mapper.mixture.weights[np.argsort(mapper.mixture.means[:, 0])]


def test_mapper_detection_and_survival_models():
    # footprint: both lines cross the sector, neither is seen, both lose (1 - p_D) and p_S
    assert np.allclose(_two_walls_ahead(PHDConfig()), [0.97 * 0.01, 0.97 * 0.01])
    # occlusion: x = 5 is hidden behind x = 3, so it is not expected and keeps p_S of its weight
    assert np.allclose(_two_walls_ahead(PHDConfig(detection="occlusion")), [0.97 * 0.01, 0.97])
    # and with p_S only in view it keeps all of it
    assert np.allclose(_two_walls_ahead(PHDConfig(detection="occlusion", survival="fov")), [0.97 * 0.01, 1.0])


def test_mapper_fov_survival_leaves_a_line_behind_unchanged():
    for survival, kept in (("everywhere", 0.97 ** 3), ("fov", 1.0)):
        mapper = GMPHDMapper(PHDConfig(survival=survival))
        mapper.mixture = gm([1.0], [[5.0, np.pi]])             # x = -5, behind the sensor
        for _ in range(3):
            mapper.step((0.0, 0.0, 0.0), [])
        assert mapper.mixture.weights[0] == pytest.approx(kept)


def test_detection_fn_replaces_the_configured_model():
    mapper = GMPHDMapper(PHDConfig(detection="occlusion"), detection_fn=lambda pose, means: np.zeros(len(means)))
    mapper.mixture = gm([1.0], [[3.0, 0.0]])
    mapper.step((0.0, 0.0, 0.0), [])
    assert mapper.mixture.weights[0] == pytest.approx(0.97)
