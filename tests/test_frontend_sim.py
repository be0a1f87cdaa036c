"""Sensor models, 2D ray casting and image simulation, image processing, 3D ray casting."""

import time

import numpy as np
import pytest

from linegraph.frontend.image import extract_points, polar_to_cartesian
from linegraph.frontend.sensors import MB2250, MSIS_MINIKING, P900_900KHZ, P900_2250KHZ, get_sensor
from linegraph.frontend.simulate import (ImageNoise, cast_rays, line_space_image, simulate_image,
                                         visible_lines)
from linegraph.line_model import to_vehicle

ROOM = np.array([[[0, 0], [10, 0]], [[10, 0], [10, 10]], [[10, 10], [0, 10]], [[0, 10], [0, 0]]], float)


def test_sensor_figures():
    assert (MB2250.n_beams, MB2250.fov_h_deg, MB2250.max_range, MB2250.range_resolution) == (512, 90.0, 10.0, 0.01)
    assert MB2250.n_bins == 1000 and MB2250.max_rate_hz == 40.0
    assert (P900_900KHZ.max_range, P900_900KHZ.range_resolution, P900_900KHZ.n_beams) == (100.0, 0.025, 256)
    assert (P900_2250KHZ.max_range, P900_2250KHZ.range_resolution, P900_2250KHZ.fov_v_deg) == (8.0, 0.01, 20.0)
    assert (MSIS_MINIKING.max_range, MSIS_MINIKING.range_resolution, MSIS_MINIKING.beam_spacing_deg) == (50.0, 0.1, 1.8)
    assert len(MSIS_MINIKING.bearings()) == 200
    b = MB2250.bearings()
    assert b[0] == pytest.approx(-np.pi / 4) and b[-1] == pytest.approx(np.pi / 4)
    # published profile [m_A, b_A, m_s, b_s]: A(0) = 0.65, sigma(0) = 2.17 cm, A(10 deg) = 0.55
    assert MB2250.profile.amplitude(0.0) == pytest.approx(0.65)
    assert MB2250.profile.amplitude(10.0) == pytest.approx(0.55)
    assert MB2250.profile.sigma_m(0.0) == pytest.approx(0.0217)
    assert P900_900KHZ.profile.sigma_m(10.0) == pytest.approx(0.0251)
    assert MB2250.profile.amplitude(80.0) == 0.0
    assert get_sensor("mb2250") is MB2250
    with pytest.raises(ValueError):
        get_sensor("nope")


def test_ray_cast_range_and_incidence_equal_geometry():
    wall = np.array([[[5.0, -20.0], [5.0, 20.0]]])
    angles = np.linspace(-1.0, 1.0, 41)
    r, idx, beta = cast_rays(wall, (0.0, 0.0), angles)
    np.testing.assert_allclose(r, 5.0 / np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(beta, np.abs(angles), atol=1e-9)
    assert np.all(idx == 0)


def test_ray_cast_from_a_pose_matches_the_line_in_the_sonar_frame():
    pose = np.array([5.0, 4.0, 0.4])
    im = simulate_image(ROOM, pose)
    ok = np.isfinite(im.hit_range)
    assert ok.all()
    for k in np.unique(im.hit_segment):
        sel = im.hit_segment == k
        a, b = ROOM[k]
        th = np.arctan2(-(b - a)[0], (b - a)[1])
        rho = a @ np.array([np.cos(th), np.sin(th)])
        z, _, _ = to_vehicle(pose, (rho, th))
        # hit point r (cos b, sin b) lies on the sonar-frame line
        resid = im.hit_range[sel] * np.cos(im.bearings[sel] - z[1]) - z[0]
        np.testing.assert_allclose(resid, 0.0, atol=1e-9)
        np.testing.assert_allclose(np.cos(im.incidence[sel]), np.abs(np.cos(im.bearings[sel] - z[1])), atol=1e-9)


def test_ray_cast_occlusion_and_misses():
    segs = np.array([[[5.0, -1.0], [5.0, 1.0]], [[3.0, -0.1], [3.0, 0.1]]])
    r, idx, _ = cast_rays(segs, (0.0, 0.0), np.array([0.0, 0.1, 1.0]))
    assert r[0] == pytest.approx(3.0) and idx[0] == 1            # nearer segment occludes
    assert r[1] == pytest.approx(5.0 / np.cos(0.1)) and idx[1] == 0
    assert np.isnan(r[2]) and idx[2] == -1
    r, idx, beta = cast_rays(np.zeros((0, 2, 2)), (0, 0), np.zeros(3))
    assert np.all(np.isnan(r)) and np.all(idx == -1)


def test_ray_casting_512_beams_is_fast():
    rng = np.random.default_rng(0)
    segs = np.concatenate([ROOM, rng.uniform(0, 10, (26, 2, 2))])     # 30 segments like an arena
    b = MB2250.bearings()
    cast_rays(segs, (5, 5), b)
    times = []
    for _ in range(30):
        t0 = time.perf_counter()
        cast_rays(segs, (5, 5), 0.3 + b, 0.3, 10.0)
        times.append(time.perf_counter() - t0)
    # measured ~0.3 ms on the 2-core dev box; 2 ms leaves room for a loaded machine
    assert np.median(times) < 2e-3


def test_clean_image_peaks_at_the_hit_range_with_the_profile_amplitude():
    pose = (3.0, 4.0, 0.2)
    im = simulate_image(ROOM, pose)
    rows = np.flatnonzero(np.isfinite(im.hit_range))
    peak = im.ranges[np.argmax(im.intensity[rows], axis=1)]
    assert np.all(np.abs(peak - im.hit_range[rows]) <= 0.0051)
    amp = MB2250.profile.amplitude(np.rad2deg(im.incidence[rows]))
    # the maximum bin sits at most half a bin (5 mm) off the peak: exp(-(0.005/0.0217)^2) > 0.94
    top = im.intensity[rows].max(axis=1)
    assert np.all(top <= amp + 1e-6) and np.all(top >= 0.94 * amp - 1e-6)
    # grazing returns (beta beyond ~65 deg) are dark
    far = rows[np.rad2deg(im.incidence[rows]) > 66]
    assert np.all(im.intensity[far].max(axis=1, initial=0) < 1e-6)


def test_noise_is_reproducible_and_needs_an_rng():
    a = simulate_image(ROOM, (5, 5, 0.0), rng=np.random.default_rng(1))
    b = simulate_image(ROOM, (5, 5, 0.0), rng=np.random.default_rng(1))
    c = simulate_image(ROOM, (5, 5, 0.0), rng=np.random.default_rng(2))
    np.testing.assert_array_equal(a.intensity, b.intensity)
    assert not np.array_equal(a.intensity, c.intensity)
    with pytest.raises(ValueError, match="rng"):
        simulate_image(ROOM, (5, 5, 0.0), noise=ImageNoise())
    with pytest.raises(ValueError, match="pose"):
        simulate_image(ROOM, (5, np.nan, 0.0))


def test_ghosts_appear_behind_the_first_return_and_are_removed():
    noise = ImageNoise(0.0, 0.0, 0.0, 0.0, 0.0, (1, 1), 1.0, 50.0, (600, 600), (0.5, 0.5), (0.5, 0.5))
    im = simulate_image(ROOM, (5, 5, 0.0), rng=np.random.default_rng(3), noise=noise)
    rows = np.flatnonzero(np.isfinite(im.hit_range))
    behind = np.searchsorted(im.ranges, im.hit_range[rows] + 0.5)
    ok = behind < len(im.ranges) - 1
    assert np.mean(im.intensity[rows[ok], behind[ok]] > 0.1) > 0.9   # a ghost peak 0.5 m behind
    pts = extract_points(im.intensity, im.bearings, im.ranges, 0.01, 0.3)
    # every kept point is within the first return's peak region (no ghost survives)
    hit = im.hit_range[pts.beam]
    assert np.all(np.abs(pts.range - hit) < 0.1)


def test_dropouts_darken_patches_of_a_wall():
    noise = ImageNoise(0.0, 0.0, 0.0, 0.0, 20.0, (10, 10), 0.0, 0.0, (1, 1), (0, 0), (0, 0))
    im = simulate_image(ROOM, (5, 5, 0.0), rng=np.random.default_rng(4), noise=noise)
    dark = im.intensity.max(axis=1) < 1e-6
    assert 10 <= dark.sum() <= 400 and not dark.all()


def test_image_categories():
    b = MB2250.bearings()[:20]
    r = MB2250.ranges()
    img = np.zeros((20, len(r)), dtype=np.float32)
    k = np.arange(len(r))
    img += 0.5 * np.exp(-((k - 300) / 3.0) ** 2)                   # first return at bin 300 (3.005 m)
    img += 0.4 * np.exp(-((k - 600) / 3.0) ** 2)                   # ghost at bin 600
    img[:, 100] = 0.9                                              # a one-bin-thin bright arc in every beam
    img[5, 100] = 0.9
    img[10, 50] = 1.0                                              # an isolated salt pixel
    img_one = img.copy()
    img_one[:, 100] = 0.0
    img_one[10, 100] = 0.9                                         # isolated speckle before the wall
    pts = extract_points(img_one, b, r, 0.01, 0.3)
    a_b, a_r, a_w = pts.category("a")
    assert a_w is None and len(a_b) == 20                           # one point per beam
    np.testing.assert_allclose(a_r, r[300], atol=1e-12)             # at the peak; speckle and ghost gone
    b_b, b_r, b_w = pts.category("b")
    assert b_w is None and len(b_r) > 5 * 20
    assert b_r.min() > 2.9 and b_r.max() < 3.1                      # only the first region
    c_b, c_r, c_w = pts.category("c")
    np.testing.assert_array_equal(c_r, b_r)
    assert c_w.max() == pytest.approx(c_w[pts.peak].max()) and np.all(c_w > 0.01)
    with pytest.raises(ValueError):
        pts.category("d")
    # a one-bin-thin bright arc across all beams is removed by the 3x3 median (a real wall
    # return is several bins long in range), so the wall at 3 m stays the first return
    pts2 = extract_points(img, b, r, 0.01, 0.3)
    np.testing.assert_allclose(pts2.category("a")[1], r[300])
    assert extract_points(img, b, r, 0.01, 0.3, median=False).category("a")[1].max() < 1.1
    # min_range masks the near field
    pts3 = extract_points(img, b, r, 0.01, 1.5)
    np.testing.assert_allclose(pts3.category("a")[1], r[300])


def test_polar_to_cartesian_places_a_return():
    b = MB2250.bearings()
    r = MB2250.ranges()
    img = np.zeros((len(b), len(r)), dtype=np.uint8)
    i, k = 300, 500
    img[i - 1:i + 2, k - 1:k + 2] = 255
    cart, (x0, y0) = polar_to_cartesian(img, b, r, pixel=0.02)
    v, u = np.nonzero(cart)
    x = x0 + (u.mean() + 0.5) * 0.02
    y = y0 + (v.mean() + 0.5) * 0.02
    assert x == pytest.approx(r[k] * np.cos(b[i]), abs=0.02)
    assert y == pytest.approx(r[k] * np.sin(b[i]), abs=0.02)


def test_line_space_image_counts_sampled_lines():
    b, r = MB2250.bearings(), MB2250.ranges()
    mask = np.zeros(len(b), bool)
    mask[200:300] = True
    img, samples = line_space_image((4.0, 0.1), np.diag([0.03 ** 2, np.deg2rad(0.5) ** 2]), b, r,
                                    np.random.default_rng(5), n=100, beam_mask=mask)
    assert samples.shape == (100, 2)
    assert img[~mask].sum() == 0
    np.testing.assert_array_equal(img[mask].sum(axis=1), 100)        # every line crosses every beam once
    assert img.max() <= 100
    assert abs(samples[:, 0].std() - 0.03) < 0.01


def test_visible_lines_are_the_hit_walls_in_the_sonar_frame():
    pose = np.array([2.0, 2.0, 0.785])
    im = simulate_image(ROOM, pose)
    vis = visible_lines(im, ROOM, pose)
    assert {v.index for v in vis} == {1, 2}                          # looking at the far corner
    for v in vis:
        assert v.segment.rho == pytest.approx(8.0, abs=1e-9)         # 8 m to both far walls
        assert v.n_beams >= 10 and v.segment.length > 1.0


# ---- 3D --------------------------------------------------------------------------------------

def test_3d_raycaster_matches_2d_on_an_extruded_map():
    pytest.importorskip("open3d")
    from linegraph.frontend.simulate3d import extrude_segments, simulate_image_3d

    walls = np.concatenate([ROOM, [[[6.0, 4.0], [7.0, 6.0]]]])
    pose = (3.0, 4.0, 0.3)
    im2 = simulate_image(walls, pose)
    im3 = simulate_image_3d(extrude_segments(walls, -6.0, 0.5), (3.0, 4.0, -2.0, 0.3))
    np.testing.assert_allclose(im3.hit_range, im2.hit_range, atol=1e-4)      # float32 scene
    np.testing.assert_allclose(im3.incidence, im2.incidence, atol=1e-4)
    np.testing.assert_array_equal(im3.hit_segment, im2.hit_segment)
    np.testing.assert_allclose(im3.intensity, im2.intensity, atol=2e-3)
    # pan adds to the heading exactly like a 2D heading change
    im3p = simulate_image_3d(extrude_segments(walls), (3.0, 4.0, -2.0, 0.0), pan=0.3)
    np.testing.assert_allclose(im3p.hit_range, im2.hit_range, atol=1e-4)


def test_3d_tilt_sees_the_floor_and_cross_beams():
    pytest.importorskip("open3d")
    from linegraph.frontend.simulate3d import box, cross_beam, simulate_image_3d

    floor = box((5.0, 0.0, -5.5), (40.0, 40.0, 1.0))                 # top face at z = -5
    tilt = np.deg2rad(45.0)
    im = simulate_image_3d(floor, (0.0, 0.0, 0.0, 0.0), tilt=tilt, n_vertical=1)
    mid = len(im.bearings) // 2
    assert im.hit_range[mid] == pytest.approx(5.0 / np.sin(tilt), abs=1e-3)
    assert im.incidence[mid] == pytest.approx(np.pi / 4, abs=1e-3)     # 45 deg onto a horizontal face
    level = simulate_image_3d(floor, (0.0, 0.0, 0.0, 0.0), tilt=0.0, n_vertical=1)
    assert np.all(np.isnan(level.hit_range))                           # a level sonar misses the floor
    # a cross beam at 3 m depth, 4 m ahead, seen only when tilted down towards it
    beam = cross_beam((4.0, -3.0), (4.0, 3.0), z=-3.0, height=0.4, width=0.4)
    down = simulate_image_3d(beam, (0.0, 0.0, 0.0, 0.0), tilt=np.arctan2(3.0, 3.8), n_vertical=1)
    assert np.isfinite(down.hit_range[mid]) and down.hit_segment[mid] == -3
    assert np.all(np.isnan(simulate_image_3d(beam, (0.0, 0.0, 0.0, 0.0), n_vertical=1).hit_range))


def test_3d_pillars_and_vertical_beam_width():
    pytest.importorskip("open3d")
    from linegraph.frontend.sensors import P900_2250KHZ
    from linegraph.frontend.simulate3d import pillar, simulate_image_3d

    pile = pillar(5.0, 0.0, 0.5)
    im = simulate_image_3d(pile, (0.0, 0.0, -2.0, 0.0), sensor=P900_2250KHZ)   # 20 deg vertical: 20 rays
    mid = len(im.bearings) // 2
    assert im.hit_range[mid] == pytest.approx(4.5, abs=0.01) and im.hit_segment[mid] == -2
    assert im.intensity[mid].max() > 0.1


def test_beam_width_rays_spread_a_grazing_return_over_its_footprint():
    """With ``beam_rays`` > 1 a beam has its 1-deg width: at grazing incidence its return covers
    the footprint's range interval (~ r w tan(beta)), at normal incidence it stays thin."""
    from linegraph.frontend.simulate import simulate_image

    wall = np.array([[[3.0, -20.0], [3.0, 20.0]]])
    bearing = np.array([0.0])

    def width(psi, rays):
        img = simulate_image(wall, (0.0, 0.0, psi), MB2250, None, bearings=bearing, beam_rays=rays)
        row = img.intensity[0]
        return np.count_nonzero(row > 0.2 * row.max()) * MB2250.range_resolution

    normal_1, normal_9 = width(0.0, 1), width(0.0, 9)
    grazing_1, grazing_9 = width(np.deg2rad(55.0), 1), width(np.deg2rad(55.0), 9)
    assert normal_9 == pytest.approx(normal_1, abs=0.011)  # nothing to spread at normal incidence
    r, w = 3.0 / np.cos(np.deg2rad(55.0)), np.deg2rad(MB2250.beam_width_h_deg)
    assert grazing_9 - grazing_1 > 0.5 * r * w * np.tan(np.deg2rad(55.0))
    # one ray reproduces the default image exactly; bad counts are refused
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(1)
    a = simulate_image(wall, (0.0, 0.0, 0.3), MB2250, rng_a)
    b = simulate_image(wall, (0.0, 0.0, 0.3), MB2250, rng_b, beam_rays=1)
    assert np.array_equal(a.intensity, b.intensity)
    for bad in (0, 2.5, -1):
        with pytest.raises(ValueError, match="beam_rays"):
            simulate_image(wall, (0.0, 0.0, 0.0), MB2250, None, beam_rays=bad)
    # the noisy multi-ray image is reproducible and keeps the central ray's ground truth
    c = simulate_image(wall, (0.0, 0.0, 0.3), MB2250, np.random.default_rng(4), beam_rays=5)
    d = simulate_image(wall, (0.0, 0.0, 0.3), MB2250, np.random.default_rng(4), beam_rays=5)
    assert np.array_equal(c.intensity, d.intensity) and np.array_equal(c.hit_range, a.hit_range, equal_nan=True)
