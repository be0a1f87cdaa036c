"""Salience map (docs/METHOD.md §5): grids, local map, the three weights, IoLR, choose_pan."""

import numpy as np
import pytest

from linegraph.attention import (
    choose_pan,
    circular_mean,
    iolr,
    local_map,
    make_grid,
    quantise_pan,
    salience_maps,
    segment_weights,
    spiral_grid,
    square_grid,
)
from linegraph.errors import ConfigError
from linegraph.geometry import wrap_angle

FOV = np.deg2rad(90.0)
STEP = np.deg2rad(2.0)
# A lone wall 2 m ahead (map frame), 6 m long: seen from the origin at normal incidence.
WALL = np.array([[[2.0, -3.0], [2.0, 3.0]]])


def on_step_grid(pan: float) -> bool:
    return abs(pan / STEP - round(pan / STEP)) < 1e-9 and -np.pi - 1e-12 <= pan <= np.pi + 1e-12


def reference_weights(grid, lmap, fov, max_range):
    """Slow, literal docs/METHOD.md §5.3 (a loop over segments, float64) to check the vectorised kernel."""
    ga = np.zeros(len(grid))
    go = np.zeros(len(grid))
    gd = np.zeros(len(grid))
    g = np.stack([grid.x, grid.y], axis=1)
    for i in range(len(lmap)):
        da = wrap_angle(grid.b - lmap.theta[i])
        ga += np.exp(-0.5 * da**2 / (np.pi / 6) ** 2)
        dc = np.abs(wrap_angle(grid.b - lmap.centre[i]))
        do = np.clip(0.5 * (fov + lmap.span[i]) - dc, 0.0, fov)
        go += np.where(do > 0, np.exp(-0.5 * (do - fov) ** 2 / (fov / 2) ** 2), 0.0)
        p0, p1 = lmap.endpoints[i]
        # ray-segment intersection by solving t u = p0 + s (p1 - p0)
        dd = np.empty(len(grid))
        for j in range(len(grid)):
            u = np.array([np.cos(grid.b[j]), np.sin(grid.b[j])])
            M = np.column_stack([u, p0 - p1])
            hit = False
            if abs(np.linalg.det(M)) > 1e-12:
                t, s = np.linalg.solve(M, p0)
                hit = t > 0 and -1e-12 <= s <= 1 + 1e-12
            if hit:
                dd[j] = abs(grid.r[j] - t)
            else:
                dd[j] = min(np.linalg.norm(g[j] - p0), np.linalg.norm(g[j] - p1))
        gd += np.exp(-0.5 * dd**2 / (max_range / 6) ** 2)
    n = len(lmap)
    return ga / n, go / n, gd / n


# --- grids -----------------------------------------------------------------------------

@pytest.mark.parametrize("gs", [1.0, 0.5, 0.1])
def test_square_grid_from_top_left_corner(gs):
    g = square_grid(4.0, gs)
    assert np.all(g.r <= 4.0 + 1e-9) and np.all(g.r > 0)
    # columns start at x = -r_max, rows at y = +r_max, spacing g_s
    assert np.allclose(np.round((g.x + 4.0) / gs), (g.x + 4.0) / gs)
    assert np.allclose(np.round((4.0 - g.y) / gs), (4.0 - g.y) / gs)
    assert np.all((g.b > -np.pi) & (g.b <= np.pi))
    assert len(g) == pytest.approx(np.pi * 16 / gs**2, rel=0.12)


@pytest.mark.parametrize("gs", [1.0, 0.3, 0.1])
def test_spiral_grid_distinct_ranges_and_spacing(gs):
    g = spiral_grid(4.0, gs)
    assert np.all(np.diff(g.r) > 0)  # every point at a distinct range
    assert g.r.max() <= 4.0 + 1e-9
    arc = np.hypot(np.diff(g.x), np.diff(g.y))
    assert np.all(arc <= gs * (1 + 1e-6)) and np.median(arc) > 0.95 * gs
    # layer spacing: one turn of the spiral later the range has grown by g_s
    phi = 2 * np.pi * g.r / gs
    assert np.allclose(np.cos(phi), np.cos(g.b), atol=1e-6)
    assert len(g) == pytest.approx(np.pi * 16 / gs**2, rel=0.12)


def test_grid_bad_arguments():
    with pytest.raises(ConfigError):
        make_grid("hexagonal", 4.0, 0.5)
    with pytest.raises(ConfigError):
        make_grid("square", 4.0, 0.0)
    with pytest.raises(ConfigError):
        make_grid("square", -1.0, 0.5)


# --- local map ---------------------------------------------------------------------------

def test_local_map_frames_and_dropping():
    segs = np.array([
        [[2.0, -3.0], [2.0, 3.0]],        # wall 2 m east of the vehicle
        [[10.0, 0.0], [12.0, 0.0]],       # far: dropped
        [[-20.0, 3.0], [20.0, 3.0]],      # both endpoints far, but passes 3 m away: kept
        [[1.0, 1.0], [1.0, 1.0]],         # zero length: dropped
    ])
    lm = local_map((0.0, 0.0, np.pi / 2), segs, 4.0)  # facing +Y of the map
    assert lm.index.tolist() == [0, 2]
    # in the vehicle frame (x forward = map +Y), the east wall is to the right: normal -pi/2
    assert lm.rho[0] == pytest.approx(2.0) and lm.theta[0] == pytest.approx(-np.pi / 2)
    assert lm.span[0] == pytest.approx(2 * np.arctan2(3, 2))
    assert lm.centre[0] == pytest.approx(-np.pi / 2)
    assert lm.rho[1] == pytest.approx(3.0) and lm.theta[1] == pytest.approx(0.0, abs=1e-12)
    assert lm.distance.tolist() == pytest.approx([2.0, 3.0])


# --- weights -----------------------------------------------------------------------------

def test_weights_match_literal_spec_on_random_scene():
    rng = np.random.default_rng(3)
    mid = rng.uniform(-3, 3, (6, 2))
    a = rng.uniform(-np.pi, np.pi, 6)
    half = 0.5 * rng.uniform(0.5, 3, 6)[:, None] * np.stack([np.cos(a), np.sin(a)], 1)
    segs = np.stack([mid - half, mid + half], 1)
    g = make_grid("square", 4.0, 0.4)
    lm = local_map((0.3, -0.2, 0.7), segs, 4.0)
    assert len(lm) == 6
    w = segment_weights(g, lm, FOV, 4.0)
    ga, go, gd = reference_weights(g, lm, FOV, 4.0)
    assert w.incidence == pytest.approx(ga, abs=2e-6)
    assert w.overlap == pytest.approx(go, abs=2e-6)
    assert w.distance == pytest.approx(gd, abs=2e-6)


def test_incidence_highest_at_normal_incidence():
    m = salience_maps((0, 0, 0), WALL, grid_spacing=0.25)
    best = m.grid.b[np.argmax(m.incidence)]
    assert best == pytest.approx(0.0, abs=1e-12)
    assert m.incidence.max() == pytest.approx(1.0, abs=1e-6)
    # it falls off with the angle from the normal, symmetric about it
    on_axis = np.isclose(m.grid.y, 0) & (m.grid.x > 0)
    oblique = np.isclose(np.abs(m.grid.b), np.pi / 4)
    assert m.incidence[on_axis].min() > m.incidence[oblique].max()


def test_overlap_zero_outside_fov_and_peaks_inside():
    m = salience_maps((0, 0, 0), WALL, grid_spacing=0.25)
    span = 2 * np.arctan2(3, 2)
    outside = np.abs(m.grid.b) >= 0.5 * (FOV + span)
    assert outside.any() and np.all(m.overlap[outside] == 0.0)
    inside = np.abs(m.grid.b) < 0.5 * (FOV + span) - 1e-3
    assert np.all(m.overlap[inside] > 0)
    # the wall spans more than the FoV: looking at its middle gives the full overlap F (peak 1)
    assert m.overlap[np.argmin(np.abs(m.grid.b))] == pytest.approx(1.0, abs=1e-6)


def test_overlap_of_a_segment_behind_is_nothing_when_looking_ahead():
    behind = np.array([[[-2.0, -0.5], [-2.0, 0.5]]])
    m = salience_maps((0, 0, 0), behind, grid_spacing=0.25)
    ahead = np.abs(m.grid.b) <= np.pi / 2
    assert np.all(m.overlap[ahead] == 0.0)


def test_distance_weight_peaks_on_the_wall():
    m = salience_maps((0, 0, 0), WALL, grid_spacing=0.5)
    on_wall = np.isclose(m.grid.x, 2.0) & (np.abs(m.grid.y) <= 3.0)
    assert on_wall.sum() >= 5
    assert np.allclose(m.distance[on_wall], 1.0, atol=1e-5)
    assert m.distance[~on_wall].max() < 1.0 - 1e-3
    # along the ray to the wall it depends only on the distance to the wall, and falls with it
    ray = np.isclose(m.grid.y, 0) & (m.grid.x > 0)
    d = np.abs(m.grid.x[ray] - 2.0)
    expected = np.exp(-0.5 * d**2 / (4.0 / 6) ** 2)
    assert m.distance[ray] == pytest.approx(expected, abs=1e-5)


def test_s_comb_uses_the_alphas_and_rejects_bad_ones():
    m = salience_maps((0, 0, 0), WALL, grid_spacing=0.5)
    assert m.s_comb == pytest.approx(0.51 * m.overlap + 0.24 * m.incidence + 0.25 * m.distance)
    m2 = salience_maps((0, 0, 0), WALL, grid_spacing=0.5, alpha_a=1.0, alpha_o=0.0, alpha_d=0.0)
    assert m2.s_comb == pytest.approx(m2.incidence)
    with pytest.raises(ConfigError):
        salience_maps((0, 0, 0), WALL, alpha_a=0.5, alpha_o=0.5, alpha_d=0.5)
    with pytest.raises(ConfigError):
        salience_maps((0, 0, 0), WALL, alpha_a=-0.1, alpha_o=0.6, alpha_d=0.5)


# --- IoLR --------------------------------------------------------------------------------

def test_iolr_mechanical_difference_near_full_turn():
    eps = 1e-3
    assert iolr(np.pi, -np.pi + eps) < 1e-3  # exp(-8) ~ 3.4e-4, not 1: the PTU cannot wrap
    assert iolr(np.pi, -np.pi + eps) == pytest.approx(np.exp(-0.5 * (2 * np.pi - eps) ** 2 / (np.pi / 2) ** 2))
    assert iolr(0.3, 0.3) == 1.0
    assert iolr(np.pi / 2, 0.0) == pytest.approx(np.exp(-0.5))


def test_iolr_in_salience_maps_uses_mechanical_pans():
    m = salience_maps((0, 0, 0), WALL, prev_pan=-np.pi + 0.05, grid_spacing=0.25)
    left_back = (m.grid.b > np.deg2rad(160)) & (m.grid.b < np.deg2rad(175))
    assert left_back.any() and np.all(m.s_iolr[left_back] < 1e-3)
    # straight behind (bearing pi) the PTU at -pi + 0.05 looks the same way at -pi: cheap
    back = np.isclose(m.grid.b, np.pi)
    assert back.any() and np.all(m.pan_grid[back] == -np.pi) and np.all(m.s_iolr[back] > 0.99)
    assert m.s_map == pytest.approx(0.9 * m.s_comb + 0.1 * m.s_iolr)
    m1 = salience_maps((0, 0, 0), WALL, prev_pan=-np.pi + 0.05, policy="A1", grid_spacing=0.25)
    assert np.array_equal(m1.s_map, m1.s_comb)


def test_a2_prefers_the_wall_on_the_side_the_head_is_on():
    # two identical walls, left and right: IoLR decides by where the PTU already points
    walls = np.array([[[-2.0, 2.0], [2.0, 2.0]], [[2.0, -2.0], [-2.0, -2.0]]])
    right = choose_pan((0, 0, 0), walls, prev_pan=np.deg2rad(-100), policy="A2")
    left = choose_pan((0, 0, 0), walls, prev_pan=np.deg2rad(100), policy="A2")
    assert right < 0 < left
    assert abs(abs(right) - np.pi / 2) < np.deg2rad(20) and abs(abs(left) - np.pi / 2) < np.deg2rad(20)


# --- choose_pan --------------------------------------------------------------------------

@pytest.mark.parametrize("bearing_deg", [0, 60, -120, 178, 90])
@pytest.mark.parametrize("psi", [0.0, 1.0, -2.5])
@pytest.mark.parametrize("policy", ["A1", "A2"])
def test_choose_pan_looks_toward_a_lone_wall(bearing_deg, psi, policy):
    # a 4 m wall 2.5 m from the vehicle, perpendicular to the vehicle-frame bearing
    b = np.deg2rad(bearing_deg)
    n, t = np.array([np.cos(b), np.sin(b)]), np.array([-np.sin(b), np.cos(b)])
    seg_v = np.stack([2.5 * n - 2 * t, 2.5 * n + 2 * t])
    pose = np.array([1.0, -2.0, psi])
    c, s = np.cos(psi), np.sin(psi)
    seg_w = seg_v @ np.array([[c, s], [-s, c]]) + pose[:2]  # vehicle -> map frame
    pan = choose_pan(pose, seg_w[None], prev_pan=b if policy == "A2" else 0.0, policy=policy)
    assert on_step_grid(pan)
    assert abs(wrap_angle(pan - b)) <= np.deg2rad(12)


def test_choose_pan_output_on_the_step_grid_for_random_scenes():
    rng = np.random.default_rng(11)
    for i in range(20):
        segs = rng.uniform(-4, 4, (rng.integers(1, 10), 2, 2))
        pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi))
        prev = quantise_pan(rng.uniform(-np.pi, np.pi))
        for grid in ("square", "spiral"):
            pan = choose_pan(pose, segs, prev, grid=grid, grid_spacing=0.3)
            assert on_step_grid(pan)


def test_empty_map_gives_the_next_sweep_leg():
    empty = np.zeros((0, 2, 2))
    assert choose_pan((0, 0, 0), empty) == np.pi
    assert choose_pan((0, 0, 0), empty, prev_pan=np.pi) == -np.pi
    assert choose_pan((0, 0, 0), empty, prev_pan=-np.pi) == np.pi
    assert choose_pan((0, 0, 0), empty, sweep_dir=-1) == -np.pi
    far = np.array([[[50.0, 0.0], [50.0, 5.0]]])
    assert choose_pan((0, 0, 0), far, prev_pan=0.4) == np.pi
    assert choose_pan((0, 0, 0), []) == np.pi


def test_nan_input_raises_value_error():
    with pytest.raises(ValueError):
        choose_pan((0, np.nan, 0), WALL)
    bad = WALL.copy()
    bad[0, 1, 0] = np.nan
    with pytest.raises(ValueError):
        choose_pan((0, 0, 0), bad)
    with pytest.raises(ValueError):
        choose_pan((0, 0, 0), WALL, prev_pan=np.inf)
    with pytest.raises(ValueError):
        choose_pan((0, 0, 0), np.zeros((3, 2)))
    with pytest.raises(ValueError):
        choose_pan((0, 0, 0), WALL, policy="P1")


def test_temporal_smoothing_is_a_circular_mean_in_the_map_frame():
    assert abs(wrap_angle(circular_mean(np.deg2rad([179.0, -179.0])) - np.pi)) < 1e-9
    # winner at map direction 0; history at +40 deg -> smoothed over the two: +20 deg
    pan = choose_pan((0, 0, 0), WALL, policy="A1", history=[np.deg2rad(40)], smooth=2)
    assert pan == pytest.approx(np.deg2rad(20), abs=1e-9)
    # the history is in the map frame: a vehicle turned by +30 deg sees it at +10 - 30 / 2
    psi = np.deg2rad(30)
    pan = choose_pan((0, 0, psi), WALL, policy="A1", history=[np.deg2rad(40)], smooth=2)
    assert abs(pan - np.deg2rad(-10)) <= np.deg2rad(3)
    with pytest.raises(ConfigError):
        choose_pan((0, 0, 0), WALL, smooth=0)


def test_choose_pan_is_reproducible_and_pure():
    rng = np.random.default_rng(5)
    segs = rng.uniform(-4, 4, (12, 2, 2))
    before = segs.copy()
    a = [choose_pan((0.1, 0.2, 0.3), segs, p, grid_spacing=0.1) for p in (0.0, 1.0, -2.0)]
    b = [choose_pan((0.1, 0.2, 0.3), segs, p, grid_spacing=0.1) for p in (0.0, 1.0, -2.0)]
    assert a == b
    assert np.array_equal(segs, before)
