"""The adaptive sonar-image chain and its CFAR options on simulated MB2250 frames with real
images' artefacts (speckle, falling gain, seabed, ringing, fish, side lobes), at several
intensity scales, and on bad input."""

import numpy as np
import pytest

from linegraph.apps.bench.arenas import load_arena
from linegraph.errors import ConfigError, DataError
from linegraph.frontend.simulate_artefacts import Artefacts, sonar_frame, to_scale
from linegraph.frontend.sonar_image import (ImageChainParams, ca_cfar, ca_cfar_alpha, image_points, image_stats,
                                            os_cfar, os_cfar_alpha)


@pytest.fixture(scope="module")
def arena():
    return load_arena("extraction_arena_1")


def frame(arena, seed=0, pose=0, **art):
    segments, poses = arena
    return sonar_frame(segments, poses[pose], np.random.default_rng(seed), 512, art=Artefacts(**art))


def scores(fr, pts):
    """(share of true wall beams with their point within 2 bins of the hit, false points)."""
    im = fr.image
    amp = 0.65 - 0.01 * np.rad2deg(np.nan_to_num(im.incidence, nan=90.0))
    true = (im.hit_segment >= 0) & (amp > 0.02)
    hit_bin = np.round((np.nan_to_num(im.hit_range, nan=-1e9) - fr.ranges[0]) / 0.01)
    beam, k = pts.beam[pts.peak], pts.bin[pts.peak]
    near = np.abs(k - hit_bin[beam]) <= 2
    got = np.zeros(len(true), dtype=bool)
    got[beam[near]] = True
    return (true & got).sum() / true.sum(), int((~near).sum())


@pytest.mark.parametrize("scale", ["x1", "x255", "x65535", "dB"])
def test_adaptive_chain_finds_wall_points_at_every_scale(arena, scale):
    fr = frame(arena, seed=1)
    p = ImageChainParams(scale="db" if scale == "dB" else "linear")
    pts = image_points(to_scale(fr.intensity, scale), fr.ranges, fr.bearings, p)
    share, false = scores(fr, pts)
    assert share >= 0.90
    assert false <= 15          # of 512 beams


def test_thesis_chain_fails_off_its_scale(arena):
    """The fixed 0.01 threshold assumes a 0..1 image: 8-bit counts put noise above it everywhere."""
    fr = frame(arena, seed=1)
    p = ImageChainParams(detector="thesis", min_range=0.3)
    share, _ = scores(fr, image_points(to_scale(fr.intensity, "x255"), fr.ranges, fr.bearings, p))
    assert share < 0.1


def test_same_points_at_every_gain(arena):
    fr = frame(arena, seed=2)
    ref = image_points(fr.intensity, fr.ranges, fr.bearings)
    for c in (255.0, 65535.0, 1e-3):
        pts = image_points(fr.intensity * c, fr.ranges, fr.bearings)
        np.testing.assert_array_equal(pts.beam, ref.beam)
        np.testing.assert_array_equal(pts.bin, ref.bin)
        np.testing.assert_allclose(pts.intensity, ref.intensity * c, rtol=1e-4, atol=1e-6 * c)
    db = to_scale(fr.intensity, "dB")
    p = ImageChainParams(scale="db")
    a, b = image_points(db, fr.ranges, fr.bearings, p), image_points(db + 40.0, fr.ranges, fr.bearings, p)
    np.testing.assert_array_equal(a.bin, b.bin)


def test_ringing_rows_and_seabed_band_are_found_and_give_no_points(arena):
    fr = frame(arena, seed=3, seabed_level=0.05)
    st = image_stats(fr.intensity, fr.ranges, fr.bearings)
    pts = image_points(fr.intensity, fr.ranges, fr.bearings)
    assert st.ringing[fr.ringing].all() and st.ringing.sum() <= fr.ringing.sum() + 5
    assert st.seabed[fr.seabed].mean() >= 0.7
    near_band = np.convolve(fr.seabed, np.ones(11), mode="same") > 0    # the band +- 5 bins (smoothing, 4-bin bands)
    assert not st.seabed[~near_band].any()
    band = fr.ringing | fr.seabed
    hit_bin = np.round((np.nan_to_num(fr.image.hit_range, nan=-1e9) - fr.ranges[0]) / 0.01)
    stray = band[pts.bin] & (np.abs(pts.bin - hit_bin[pts.beam]) > 10)    # band points that are no wall
    assert stray.sum() <= 10
    thesis = image_points(fr.intensity, fr.ranges, fr.bearings, ImageChainParams(detector="thesis"))
    assert (fr.ringing[thesis.bin]).sum() > 100     # the fixed threshold takes the ringing as returns


def test_fish_in_front_of_a_wall_is_removed():
    rng = np.random.default_rng(4)
    ranges = (np.arange(600) + 0.5) * 0.01
    bearings = np.linspace(-0.8, 0.8, 512)
    img = rng.standard_exponential((600, 512)) * 1e-3
    wall = np.round((3.2 / np.cos(bearings) - 0.005) / 0.01).astype(int)   # a straight wall 3.2 m ahead
    rows = wall[None, :] + np.arange(-3, 4)[:, None]
    img[rows, np.arange(512)[None, :]] += 0.2 * np.exp(-((np.arange(-3, 4) / 2.0) ** 2))[:, None]
    R, B = np.meshgrid(ranges, bearings, indexing="ij")
    fish = ((R - 2.5) / 0.12) ** 2 + (R * (B - 0.1) / 0.1) ** 2 <= 1.0   # 0.24 m deep, 0.2 m across
    img[fish] += 0.1
    pts = image_points(img, ranges, bearings)
    a = pts.peak
    in_fish = fish.any(axis=0)
    assert in_fish.sum() >= 10
    assert np.all(np.abs(pts.bin[a] - wall[pts.beam[a]]) <= 2)          # no point on the fish, the wall behind it kept
    assert np.isin(np.flatnonzero(in_fish), pts.beam[a]).all()


def test_side_lobes_along_a_strong_walls_row_give_no_points():
    rng = np.random.default_rng(5)
    ranges = (np.arange(500) + 0.5) * 0.01
    bearings = np.linspace(-0.8, 0.8, 512)
    img = rng.standard_exponential((500, 512)) * 1e-3
    profile = np.exp(-((np.arange(-3, 4) / 2.0) ** 2))[:, None]
    img[297:304, 250:262] += 1.0 * profile                # a strong wall piece at 3 m
    img[297:304, 205:250] += 0.02 * profile               # its side lobes (2 %) along its row, 8 deg
    pts = image_points(img, ranges, bearings)
    assert not np.isin(np.arange(205, 245), pts.beam).any()
    assert np.isin(np.arange(251, 261), pts.beam).all()


@pytest.mark.parametrize("detector", ["ca_cfar", "os_cfar"])
def test_cfar_false_alarm_rate_on_exponential_noise(detector):
    pfa = 1e-3
    noise = np.random.default_rng(6).standard_exponential((1000, 512)).astype(np.float32)
    det = ca_cfar(noise, 16, 4, pfa) if detector == "ca_cfar" else os_cfar(noise, 16, 4, pfa, 0.75, 4)
    rate = det.mean()
    assert pfa / 2 <= rate <= 2 * pfa


def test_cfar_alphas():
    assert ca_cfar_alpha(32, 1e-4) == pytest.approx(32 * (1e-4 ** (-1 / 32) - 1))
    a = os_cfar_alpha(32, 24, 1e-4)
    i = np.arange(24)
    assert np.prod((32 - i) / (32 - i + a)) == pytest.approx(1e-4, rel=1e-6)


@pytest.mark.parametrize("detector", ["ca_cfar", "os_cfar"])
def test_cfar_detects_a_wall_in_exponential_noise(detector):
    rng = np.random.default_rng(7)
    ranges = (np.arange(800) + 0.5) * 0.01
    bearings = np.linspace(-0.8, 0.8, 256)
    hit = (400 + 100 * np.sin(np.linspace(0, 3, 256))).astype(int)   # a curved wall, 3-5 m
    img = rng.standard_exponential((800, 256))
    rows = hit[None, :] + np.arange(-3, 4)[:, None]
    img[rows, np.arange(256)[None, :]] += 40.0 * np.exp(-((np.arange(-3, 4) / 2.0) ** 2))[:, None]
    pts = image_points(img, ranges, bearings, ImageChainParams(detector=detector))
    a = pts.peak
    near = np.abs(pts.bin[a] - hit[pts.beam[a]]) <= 2
    assert near.sum() >= 0.9 * 256 and (~near).sum() <= 5


@pytest.mark.parametrize("bad, match", [
    (dict(intensity=np.zeros((10, 4))), "shape"),
    (dict(intensity=np.where(np.eye(20, 8) > 0, np.nan, 0.0)), "NaN"),
    (dict(ranges=np.r_[1.0, 0.5, np.arange(2, 20)]), "increase"),
    (dict(ranges=np.arange(20.0)), "increase"),
    (dict(bearings=np.r_[0.0, 0.1, 0.05, np.arange(5) + 1.0]), "monotonic"),
    (dict(intensity=np.full((20, 8), 1e30)), "beyond"),
])
def test_bad_input_is_a_one_line_data_error(bad, match):
    args = dict(intensity=np.zeros((20, 8)), ranges=np.arange(20) * 0.1 + 0.1, bearings=np.linspace(-0.5, 0.5, 8))
    args.update(bad)
    with pytest.raises(DataError, match=match) as e:
        image_points(args["intensity"], args["ranges"], args["bearings"])
    assert "\n" not in str(e.value)


def test_bad_settings_are_config_errors():
    with pytest.raises(ConfigError, match="detector"):
        ImageChainParams(detector="median")
    with pytest.raises(ConfigError, match="pfa"):
        ImageChainParams(pfa=0.0)


@pytest.mark.parametrize("detector", ["adaptive", "ca_cfar", "os_cfar", "thesis"])
def test_an_image_without_returns_gives_no_points(detector):
    ranges, bearings = np.arange(300) * 0.01 + 0.1, np.linspace(-0.7, 0.7, 64)
    p = ImageChainParams(detector=detector)
    assert len(image_points(np.zeros((300, 64)), ranges, bearings, p)) == 0
    assert len(image_points(np.full((300, 64), 7.0), ranges, bearings, p)) == 0
    assert len(image_points(np.zeros((300, 0)), ranges, np.zeros(0), p)) == 0


@pytest.mark.parametrize("n_beams", [1, 4, 16])
@pytest.mark.parametrize("detector", ["adaptive", "ca_cfar"])
def test_a_wall_filling_a_narrow_fan_is_no_seabed_band(n_beams, detector):
    """With few beams a wall fills whole rows: it must not pass for a band bright across the fan."""
    rng = np.random.default_rng(8)
    ranges = (np.arange(1000) + 0.5) * 0.01
    img = rng.standard_exponential((1000, n_beams)) * 1e-3
    img[495:506] += 0.2 * np.exp(-((np.arange(-5, 6) / 2.5) ** 2))[:, None]
    bearings = np.linspace(-0.1, 0.1, n_beams) if n_beams > 1 else np.zeros(1)
    pts = image_points(img, ranges, bearings, ImageChainParams(detector=detector))
    np.testing.assert_array_equal(pts.beam[pts.peak], np.arange(n_beams))
    assert np.all(np.abs(pts.bin[pts.peak] - 500) <= 2)


def _blobs_on_the_whole_image(det, ranges, bearings, p):
    """The plain blob filter: OpenCV's component statistics over the whole image."""
    import cv2

    _, labels, stats, _ = cv2.connectedComponentsWithStats(det.view(np.uint8), connectivity=8)
    top, beams, area = stats[1:, cv2.CC_STAT_TOP], stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_AREA]
    dbear = abs(bearings[-1] - bearings[0]) / (len(bearings) - 1)
    width = beams * dbear * ranges[top]
    dr = (ranges[-1] - ranges[0]) / (len(ranges) - 1)
    depth = area * dr / beams
    blob = (width < p.blob_size) | ((width < p.blob_max_width) & (depth > p.blob_depth))
    return det & ~np.isin(labels, 1 + np.flatnonzero(blob))


@pytest.mark.parametrize("seed", range(6))
def test_blob_removal_on_the_rows_with_detections_equals_the_whole_image(seed):
    from linegraph.frontend.sonar_image import remove_blobs

    rng = np.random.default_rng(seed)
    bins, beams = 300, 128
    det = rng.random((bins, beams)) < 0.01                         # speckle: single pixels and pairs
    for _ in range(12):                                            # walls (long, thin) and fish (compact, deep)
        r, b = rng.integers(0, bins - 20), rng.integers(0, beams - 40)
        if rng.random() < 0.5:
            det[r:r + 2, b:b + rng.integers(5, 40)] = True
        else:
            det[r:r + rng.integers(5, 20), b:b + rng.integers(2, 8)] = True
    det[rng.integers(0, bins, 40)] = False                         # empty rows, some single, parting runs
    det[0, :30] = det[-1, -30:] = True                             # components on the first and last rows
    ranges, bearings = 0.3 + 0.01 * np.arange(bins), np.linspace(-0.8, 0.8, beams)
    p = ImageChainParams(blob_size=0.05, blob_depth=0.045)           # off the depths of whole rows
    plain = _blobs_on_the_whole_image(det.copy(), ranges, bearings, p)
    fast = remove_blobs(det.copy(), ranges, bearings, p)
    assert 0 < fast.sum() < det.sum()                              # some pixels kept, some blobs removed
    np.testing.assert_array_equal(fast, plain)


@pytest.mark.parametrize("beams", [64, 100, 128, 257, 512, 1000, 1024])
def test_sidelobe_floor_per_block_equals_its_nearest_neighbour_stretch(beams):
    import cv2

    from linegraph.frontend.sonar_image import _sidelobe_floor

    rng = np.random.default_rng(beams)
    sm = rng.exponential(size=(50, beams)).astype(np.float32)
    near, widths = _sidelobe_floor(sm, np.linspace(-0.8, 0.8, beams), ImageChainParams(sidelobe_deg=3.0))
    assert widths.sum() == beams and near.shape[1] == len(widths) > 1
    stretched = cv2.resize(near, (beams, sm.shape[0]), interpolation=cv2.INTER_NEAREST)
    np.testing.assert_array_equal(np.repeat(near, widths, axis=1), stretched)


def test_multilook_averages_fine_bins_in_power_and_leaves_coarse_ones():
    from linegraph.frontend.sonar_image import multilook

    rng = np.random.default_rng(5)
    ranges = np.arange(1, 1501) * 0.02                  # 2-cm bins: groups of 2 make 4 cm
    img = rng.exponential(1.0, (1500, 8))
    out, rr = multilook(img, ranges)
    assert out.shape == (750, 8) and np.allclose(out, img.reshape(750, 2, 8).mean(axis=1))
    assert np.allclose(rr, ranges.reshape(750, 2).mean(axis=1))
    db = 10 * np.log10(img) - 40.0                      # the same image in dB below full scale
    out_db, _ = multilook(db, ranges, ImageChainParams(scale="db"))
    rel = 10 ** ((out_db - out_db.max()) / 10)
    assert np.allclose(rel, out / out.max())            # a power average in its own unit
    coarse = np.arange(1, 501) * 0.06
    same, rr6 = multilook(img[:500], coarse)
    assert same is img[:500] or np.array_equal(same, img[:500])
    assert np.array_equal(rr6, coarse)
    off, _ = multilook(img, ranges, ImageChainParams(range_cell=0.0))
    assert off.shape == img.shape


def test_a_finely_binned_frame_keeps_its_peaks_on_the_walls_after_multilook():
    from linegraph.frontend.simulate import cast_rays
    from linegraph.frontend.sonar_image import multilook
    from linegraph.sources.sim.sonar_images import FlsImageConfig, fls_frame, fls_geometry

    walls = np.array([[[8.0, -12.0], [8.0, 12.0]], [[2.0, 6.0], [14.0, 6.0]]])
    cfg = FlsImageConfig(beams=256, fov_deg=130.0, bins=1500, range_max=30.0)
    ranges, bearings = fls_geometry(cfg)
    rng = np.random.default_rng(0)
    head = np.array([0.0, 0.0, 0.0])
    hit, _, _ = cast_rays(walls.reshape(-1, 4), head[:2], bearings, 0.0, 30.0)

    img, rr = multilook(fls_frame(head, walls, cfg, rng).astype(float), ranges)
    assert img.shape[0] == 750                           # 2-cm bins averaged in pairs
    pts = image_points(img, rr, bearings)
    b, r = pts.beam[pts.peak], rr[pts.bin[pts.peak]]
    on = np.abs(r - hit[b]) < 0.3
    assert on.sum() >= 0.85 * np.isfinite(hit).sum() and np.mean(~on) <= 0.15


def test_region_sizes_follow_coarse_range_bins_and_leave_fine_ones():
    from linegraph.frontend.sonar_image import for_bins

    p = ImageChainParams()
    assert for_bins(p, np.arange(1, 501) * 0.06) is p              # the bins the sizes were set for
    assert for_bins(p, np.arange(1, 1001) * 0.03) is p             # finer: unchanged
    coarse = for_bins(p, np.arange(1, 301) * 0.10)                 # 10-cm bins: a wall's echo is a bin or two
    assert coarse.blob_depth == pytest.approx(0.25) and coarse.min_region_bins == 1
