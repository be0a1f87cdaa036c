"""The extraction and uncertainty benchmarks (quick mode), their arenas, and the frontend figure."""

import json
from argparse import Namespace

import numpy as np
import pytest

from linegraph.apps.bench import extraction, uncertainty
from linegraph.apps.bench.arenas import ARENAS, load_arena, make_arena


def test_extraction_match_counts_found_lines():
    from linegraph.frontend.simulate import VisibleLine
    from linegraph.geometry import Segment

    truth = [VisibleLine(0, Segment(4.0, 0.2, 2.0, 0.0), 50)]
    tally = extraction.Tally()
    extraction.match([Segment(4.05, 0.21, 1.0, 0.5), Segment(9.0, 1.0, 1.0, 0.0)], truth, tally)
    assert (tally.found, tally.visible, tally.segments) == (1, 1, 2)
    assert tally.d_rho[0] == pytest.approx(0.05)
    tally2 = extraction.Tally()
    extraction.match([Segment(4.0, 0.2, 1.0, 5.0)], truth, tally2)       # right line, wrong place
    assert tally2.found == 0


def test_arena_files_are_what_the_generator_makes():
    # the benchmarks read the shipped scenario files through sim.world.load_map; they must be
    # the generator's output (rounded as written), so regenerating changes nothing
    for k, name in enumerate(ARENAS, start=1):
        segments, poses = load_arena(name)
        made = make_arena(k)
        np.testing.assert_array_equal(segments.reshape(-1, 4), made["segments"])
        np.testing.assert_array_equal(poses, made["sonar_poses"])
        assert len(poses) == 1000


def test_extraction_benchmark_quick(tmp_path, capsys):
    assert extraction.main(Namespace(quick=True, seed=0, out=str(tmp_path))) == 0
    text = capsys.readouterr().out
    assert "Split & merge c" in text and "targets, plain call" in text and "targets, thesis" in text
    assert "cv2.HoughLinesP, image chain" in text
    res = json.loads((tmp_path / "bench_extraction.json").read_text())
    sm = res["rows"]["split_merge c"]
    assert sm["visible"] > 50 and sm["pct_found"] > 80 and sm["rmse_dh_cm"] < 10
    # the plain call on one point per beam finds most lines too (it is a fair baseline, not a
    # broken one), and the row printed as cv2.HoughLinesP is that call
    plain, chain = res["rows"]["cv2.HoughLinesP"], res["rows"]["cv2.HoughLinesP, image chain"]
    assert plain["visible"] == sm["visible"] and plain["pct_found"] > 80
    assert plain["ms_per_frame"] < chain["ms_per_frame"]       # no remap, no thick mask
    assert res["config"]["repeats"] >= 3 and res["config"]["raster_ms_per_frame"] > 0
    # the one-off start of the compiled kernels is reported apart from the per-frame times
    assert res["config"]["first_calls_ms"] > 0 and res["config"]["jit"] in ("compiled", "loaded from cache")
    assert f"(numba kernels {res['config']['jit']})" in text
    ratio = plain["ms_per_frame"] / sm["ms_per_frame"]
    assert f"{ratio:.2f}x faster than the plain cv2.HoughLinesP call" in text
    for name, row in res["rows"].items():
        assert row["frames"] == res["config"]["frames"], name
        assert np.isfinite(row["fps"]) and row["ms_per_frame"] > 0, name


def test_raster_points_one_pixel_per_point():
    from linegraph.apps.bench.extraction import raster_points

    b = np.array([0.0, 0.0, np.pi / 2, 0.1])
    r = np.array([0.05, 0.055, 0.03, 50.0])          # the first two share a pixel, the last is off the grid
    img = raster_points(b, r, (0.0, -0.1), (10, 10), pixel=0.02)
    assert img.dtype == np.uint8 and int(np.count_nonzero(img)) == 2
    assert img[5, 2] == img[6, 0] == 255                 # row v = floor((y + 0.1) / 0.02), column u = floor(x / 0.02)


def test_uncertainty_benchmark_quick(tmp_path, capsys):
    assert uncertainty.main(Namespace(quick=True, seed=0, out=str(tmp_path))) == 0
    text = capsys.readouterr().out
    assert "constant" in text and "Hough accumulator, a" in text
    res = json.loads((tmp_path / "bench_uncertainty.json").read_text())
    for row in res["rows"].values():
        assert np.isfinite(row["rmse_dF"]) and np.isfinite(row["rmse_dB"]) and row["rmse_dF"] >= 0


def test_frontend_figure(tmp_path):
    from linegraph.apps.studies.frontend_figure import render_frontend_figure

    path = render_frontend_figure(tmp_path / "f.png", seed=1)
    assert path.exists() and path.stat().st_size > 20_000
