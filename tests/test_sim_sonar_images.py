"""Simulated FLS frames and MSIS pings: walls where the ray cast puts them, the artefacts where
their parameters put them, REP-103 bearings, the output scales, one seed one image."""

from dataclasses import replace

import numpy as np
import pytest

from linegraph.errors import ConfigError, DataError
from linegraph.frontend.simulate import NO_NOISE, cast_rays
from linegraph.sources.sim.sonar_images import (FlsImageConfig, ImageArtefacts, MsisImageConfig, fls_frame, fls_geometry,
                                        fls_images, iter_fls_images, msis_beams, seabed_profile)
from linegraph.sources.sim.sonar_images import _decaying_max

#: a quay wall 10 m ahead across the fan and a pier along the port side
WALLS = np.array([[[10.0, -20.0], [10.0, 20.0]], [[-5.0, 8.0], [30.0, 8.0]]])
NO_WALLS = np.zeros((0, 2, 2))
#: the artefacts off, but the one a test looks at
QUIET = ImageArtefacts(speckle_looks=0.0, background=0.0, side_lobe_beams=0, seabed_level=0.0, ringing_level=0.0,
                       tvg_falloff_db=0.0, fish_rate=0.0)
FLOAT = FlsImageConfig(scale="float32")


def _hits(cfg, head, walls=WALLS):
    ranges, bearings = fls_geometry(cfg)
    r, _, _ = cast_rays(walls, head[:2], head[2] + bearings, cfg.range_min, cfg.range_max)
    return ranges, bearings, r


def test_brightest_bin_is_the_wall_for_nine_in_ten_hit_beams_with_speckle():
    rng = np.random.default_rng(1)
    good = total = 0
    for yaw in np.linspace(-0.4, 0.4, 8):
        head = np.array([0.0, 0.0, yaw])
        ranges, _, r = _hits(FLOAT, head)
        img = fls_frame(head, WALLS, FLOAT, rng)
        start = np.searchsorted(ranges, FLOAT.artefacts.ringing_range)  # past the near-field ringing
        k = np.argmax(img[start:], axis=0) + start
        hit = np.isfinite(r)
        wall_bin = np.round((r[hit] - ranges[0]) / (ranges[1] - ranges[0]))
        good += int(np.sum(np.abs(k[hit] - wall_bin) <= 2))
        total += int(hit.sum())
    assert total > 1500
    assert good / total >= 0.9


def test_beams_that_hit_nothing_stay_at_background_and_seabed():
    cfg = replace(FLOAT, artefacts=replace(FLOAT.artefacts, fish_rate=0.0))
    rng = np.random.default_rng(2)
    head = np.array([0.0, 0.0, 2.0])  # the pier on the starboard half, open water to port
    ranges, bearings, r = _hits(cfg, head)
    img = fls_frame(head, WALLS, cfg, rng)
    art = cfg.artefacts
    miss = ~np.isfinite(r)
    assert 50 < miss.sum() < 200
    beyond = ranges > art.ringing_range
    level = art.background + seabed_profile(ranges, art, cfg.vertical_beam_deg)[beyond]
    # exponential speckle: above 20x its mean once in ~e^20 = 5e8 bins
    assert np.all(img[beyond][:, miss] < 20.0 * level[:, None])
    # and far below the wall's return on the hit beams
    assert img[beyond][:, miss].max() < 0.5 * img[beyond][:, ~miss].max(axis=0).mean()


def test_seabed_band_rises_peaks_and_falls_where_altitude_and_tilt_put_it():
    art = replace(QUIET, seabed_level=0.05, altitude=3.0, tilt_deg=20.0, seabed_edge_gain=1.0)
    cfg = FlsImageConfig(scale="float32", artefacts=art, returns=NO_NOISE)
    img = fls_frame([0.0, 0.0, 0.0], NO_WALLS, cfg, np.random.default_rng(3))
    ranges, _ = fls_geometry(cfg)
    band = img.mean(axis=1)
    assert np.allclose(img, band[:, None])  # across every beam alike (no taper)
    peak = ranges[np.argmax(band)]
    assert peak == pytest.approx(3.0 / np.sin(np.deg2rad(20.0)), abs=0.05)
    above = ranges[band > 0.5 * band.max()]
    w = cfg.vertical_beam_deg / 2
    assert above[0] == pytest.approx(3.0 / np.sin(np.deg2rad(20.0 + w)), abs=0.05)
    assert above[-1] == pytest.approx(3.0 / np.sin(np.deg2rad(20.0 - w)), abs=0.1)
    assert band[ranges < 3.0].max() == 0.0  # nothing nearer than the bottom


def test_seabed_is_shadowed_behind_a_wall():
    art = replace(QUIET, seabed_level=0.05, tilt_deg=20.0)
    cfg = FlsImageConfig(scale="float32", artefacts=art, returns=NO_NOISE)
    img = fls_frame([0.0, 0.0, 0.0], WALLS, cfg, np.random.default_rng(4))
    ranges, bearings, r = _hits(cfg, np.zeros(3))
    j = np.argmin(np.abs(bearings))  # the boresight beam, wall at 10 m
    assert img[(ranges > 7) & (ranges < 9.5), j].min() > 0.01
    assert img[ranges > 10.5, j].max() == 0.0


def test_ringing_fills_the_first_bins_of_every_beam():
    cfg = replace(FLOAT, artefacts=replace(FLOAT.artefacts, seabed_level=0.0, fish_rate=0.0))
    img = fls_frame([0.0, 0.0, 0.0], NO_WALLS, cfg, np.random.default_rng(5))
    ranges, _ = fls_geometry(cfg)
    art = cfg.artefacts
    near = ranges < art.ringing_range
    rows = img[near].mean(axis=1)  # each bright row's mean over the beams
    assert rows == pytest.approx(art.ringing_level * np.exp(-ranges[near] / art.ringing_decay) + art.background,
                                 rel=0.3)
    assert np.all(rows > 5 * art.background)
    assert img[~near].mean() == pytest.approx(art.background, rel=0.05)
    assert np.mean(img[:3].max(axis=0) > 20 * art.background) > 0.98  # across (nearly) every beam


def test_side_lobes_light_an_arc_along_the_wall_range():
    art = replace(QUIET, side_lobe_beams=32)
    cfg = FlsImageConfig(scale="float32", artefacts=art, returns=NO_NOISE)
    head = np.array([0.0, 0.0, 0.0])
    walls = np.array([[[10.0, -0.3], [10.0, 0.3]]])  # a short post: a few central beams
    img = fls_frame(head, walls, cfg, np.random.default_rng(6))
    ranges, bearings, r = _hits(cfg, head, walls)
    hit = np.flatnonzero(np.isfinite(r))
    row = int(np.argmax(img.max(axis=1)))
    peak = img[row, hit].max()
    next_to = img[row, hit[-1] + 1] / peak
    far = img[row, hit[-1] + 32] / peak
    assert 10 ** -2.2 < next_to < 10 ** -1.8  # -20 dB beside the return
    assert 10 ** -3.2 < far < 10 ** -2.8  # -30 dB at the last side-lobe beam
    assert img[row, hit[-1] + 40] == 0.0


def test_a_wall_to_port_shows_at_positive_bearings():
    cfg = replace(FLOAT, artefacts=replace(QUIET, speckle_looks=1.0, background=0.002))
    walls = np.array([[[0.0, 5.0], [10.0, 5.0]]])  # +y: port of a sonar looking along +x
    img = fls_frame([0.0, 0.0, 0.0], walls, cfg, np.random.default_rng(7))
    ranges, bearings = fls_geometry(cfg)
    bright = img.max(axis=0) > 0.05
    assert bright.sum() > 20
    assert np.all(bearings[bright] > 0)


def test_mount_yaw_turns_the_fan():
    cfg = replace(FLOAT, artefacts=QUIET)
    walls = np.array([[[0.0, 5.0], [10.0, 5.0]]])
    # the vehicle looks along -y; the sonar mounted looking 180 deg round sees +y ahead
    imgs, ranges, bearings = fls_images([0.0], [[0.0, 0.0, -np.pi / 2]], (0.0, 0.0, np.pi), walls, cfg,
                                        np.random.default_rng(8))
    col = imgs[0][:, np.argmin(np.abs(bearings))]
    assert ranges[np.argmax(col)] == pytest.approx(5.0, abs=0.03)


def test_msis_ping_sees_the_wall_in_its_head_direction():
    cfg = replace(MsisImageConfig(scale="float32"), artefacts=replace(MsisImageConfig().artefacts, fish_rate=0.0),
                  returns=NO_NOISE)  # speckle on, no ghosts
    walls = np.array([[[-20.0, 6.0], [20.0, 6.0]], [[-4.0, -20.0], [-4.0, 20.0]]])  # 6 m to port, 4 m behind
    bearings = np.array([np.pi / 2, np.pi, -np.pi / 2, 0.0])
    n = len(bearings)
    pings, ranges = msis_beams(np.arange(n) * 0.05, np.zeros((n, 3)), bearings, (0.0, 0.0, 0.0), walls, cfg,
                               np.random.default_rng(9))
    assert pings.shape == (n, 300) and ranges[0] == pytest.approx(0.1) and ranges[-1] == pytest.approx(30.0)
    past = ranges > 1.0
    at = ranges[past][np.argmax(pings[:, past], axis=1)]
    assert at[0] == pytest.approx(6.0, abs=0.15)
    assert at[1] == pytest.approx(4.0, abs=0.15)
    assert pings[2:, past].max() < 0.5 * pings[:2, past].max(axis=1).min()  # starboard and ahead: open water


def test_scales_write_the_same_image():
    head = np.array([0.0, 0.0, 0.1])
    out = {}
    for scale in ("uint8", "uint16", "float32", "db"):
        cfg = FlsImageConfig(scale=scale)
        out[scale] = fls_frame(head, WALLS, cfg, np.random.default_rng(10))
    assert out["uint8"].dtype == np.uint8 and out["uint16"].dtype == np.uint16
    assert out["float32"].dtype == np.float32 and out["db"].dtype == np.float32
    lin = out["float32"]
    assert np.array_equal(out["uint8"], np.rint(np.clip(lin * 255, 0, 255)).astype(np.uint8))
    assert np.allclose(out["uint16"], np.clip(lin * 65535, 0, 65535), atol=0.51)
    assert np.allclose(out["db"], 10 * np.log10(np.maximum(lin, 1e-6)), atol=1e-4)
    gained = fls_frame(head, WALLS, FlsImageConfig(scale="uint16", full_scale=4095.0), np.random.default_rng(10))
    assert gained.max() <= 4095 and gained.max() > 4000


def test_one_seed_one_survey_and_the_generator_matches():
    t = np.arange(3) * 0.2
    poses = np.column_stack([t, np.zeros(3), np.zeros(3)])
    a, ranges, bearings = fls_images(t, poses, (0.4, 0.0, 0.0), WALLS, FlsImageConfig(), np.random.default_rng(11))
    b = np.stack(list(iter_fls_images(t, poses, (0.4, 0.0, 0.0), WALLS, FlsImageConfig(), np.random.default_rng(11))))
    c, _, _ = fls_images(t, poses, (0.4, 0.0, 0.0), WALLS, FlsImageConfig(), np.random.default_rng(12))
    assert a.shape == (3, 1000, 256) and ranges.shape == (1000,) and bearings.shape == (256,)
    assert np.all(np.diff(ranges) > 0) and ranges[0] > 0
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    hb = np.deg2rad(1.8) * np.arange(3)
    p1, _ = msis_beams(t, poses, hb, (0.4, 0.0, 0.0), WALLS, MsisImageConfig(), np.random.default_rng(11))
    p2, _ = msis_beams(t, poses, hb, (0.4, 0.0, 0.0), WALLS, MsisImageConfig(), np.random.default_rng(11))
    assert np.array_equal(p1, p2)


def test_fish_swim_in_open_water_only():
    art = replace(QUIET, fish_rate=40.0)
    cfg = FlsImageConfig(scale="float32", artefacts=art, returns=NO_NOISE)
    head = np.zeros(3)
    img = fls_frame(head, WALLS, cfg, np.random.default_rng(13))
    ranges, _, r = _hits(cfg, head)
    behind = ranges[:, None] > r[None, :] + 0.05
    assert np.count_nonzero(img[~behind] > 0.05) > 100  # blobs in front of the walls
    walls_only = fls_frame(head, WALLS, replace(cfg, artefacts=QUIET), np.random.default_rng(13))
    assert np.array_equal(img[behind], walls_only[behind])  # none behind a wall


def test_bad_inputs_are_one_line_errors():
    with pytest.raises(DataError, match="poses"):
        fls_images([0.0, 1.0], np.zeros((3, 3)), (0, 0, 0), WALLS, FlsImageConfig(), np.random.default_rng(0))
    with pytest.raises(DataError, match="walls"):
        next(iter_fls_images([0.0], np.zeros((1, 3)), (0, 0, 0), np.full((1, 2, 2), np.nan), FlsImageConfig(),
                             np.random.default_rng(0)))
    with pytest.raises(DataError, match="head_bearings"):
        msis_beams([0.0], np.zeros((1, 3)), [0.0, 1.0], (0, 0, 0), WALLS, MsisImageConfig(), np.random.default_rng(0))
    with pytest.raises(ConfigError, match="rng"):
        fls_images([0.0], np.zeros((1, 3)), (0, 0, 0), WALLS)
    with pytest.raises(ConfigError, match="scale"):
        FlsImageConfig(scale="int8")
    with pytest.raises(ConfigError, match="side_lobe_db"):
        ImageArtefacts(side_lobe_db=(5.0, -30.0))
    with pytest.raises(ConfigError, match="beams"):
        FlsImageConfig(beams=1)


def test_side_lobe_doubling_matches_the_beam_by_beam_maximum():
    rng = np.random.default_rng(14)
    for n in (1, 2, 3, 7, 8, 13, 32, 49):
        x = (rng.random((4, 50)) * (rng.random((4, 50)) < 0.2)).astype(np.float32)
        want = np.zeros_like(x)
        for d in range(1, n + 1):
            want[:, d:] = np.maximum(want[:, d:], 0.01 * 0.9 ** (d - 1) * x[:, :-d])
        assert np.allclose(_decaying_max(x, n, 0.01, 0.9), want, rtol=1e-5, atol=0.0)
