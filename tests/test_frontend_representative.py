"""LineParams.representative: each beam's point in the candidate steps of split and merge and
incremental -- the weighted centroid by default (the documented figures), the strongest point
with "peak" (the frame-measured thresholds' choice)."""

import numpy as np
import pytest

from linegraph.errors import ConfigError
from linegraph.frontend import extract_lines
from linegraph.frontend.fitting import LineParams
from linegraph.frontend.scan import frame_thresholds


def _speckled_wall(seed: int):
    """A wall at rho = 6 m seen by 120 beams; half the beams also hold a weaker return 0.3-1 m
    behind it (speckle), which pulls their weighted centroid off the wall."""
    rng = np.random.default_rng(seed)
    b = np.linspace(-0.6, 0.6, 120)
    r = 6.0 / np.cos(b) + rng.normal(0.0, 0.005, b.size)
    off = rng.random(b.size) < 0.5
    bearings = np.concatenate([b, b[off]])
    ranges = np.concatenate([r, r[off] + rng.uniform(0.3, 1.0, off.sum())])
    weights = np.concatenate([np.ones(b.size), np.full(off.sum(), 0.5)])
    return bearings, ranges, weights


def test_representative_is_validated():
    with pytest.raises(ConfigError, match="representative"):
        LineParams(representative="mean")


@pytest.mark.parametrize("method", ["split_merge", "incremental"])
def test_peak_keeps_a_speckled_wall_the_centroid_loses(method):
    b, r, w = _speckled_wall(0)
    peak = extract_lines(b, r, w, method=method, representative="peak")
    assert len(peak) == 1 and abs(peak[0].rho - 6.0) < 0.01
    centroid = extract_lines(b, r, w, method=method, representative="centroid")
    assert not any(abs(line.rho - 6.0) < 0.01 for line in centroid)


@pytest.mark.parametrize("method", ["split_merge", "incremental"])
def test_default_is_the_centroid(method):
    b, r, w = _speckled_wall(1)
    assert LineParams().representative == "centroid"
    default = extract_lines(b, r, w, method=method)
    centroid = extract_lines(b, r, w, method=method, representative="centroid")
    assert [(x.rho, x.theta) for x in default] == [(x.rho, x.theta) for x in centroid]


def test_frame_thresholds_choose_peak_and_the_noise_merge():
    rng = np.random.default_rng(2)
    b = np.linspace(-1.0, 1.0, 256)
    r = 10.0 / np.cos(b) + rng.normal(0.0, 0.05, b.size)
    th = frame_thresholds(b, r)
    assert abs(th.noise - 0.05) < 0.01
    for method in ("split_merge", "incremental"):
        p = th.params(method)
        assert p["representative"] == "peak" and p["merge_sigma"] == pytest.approx(th.noise)
