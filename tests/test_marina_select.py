"""Model selection by map entropy (linegraph.marina.select): the choice never reads DGPS."""

from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.marina.run import MarinaConfig
from linegraph.marina.select import _LineFactorRecorder, _table, candidate_config, select


def _row(name, h, mean):
    return {"name": name, "min_length": 6.0, "odometry_scale_sigma": None, "map_entropy": h, "path_length_m": 600.0,
            "map_entropy_025m": h + 1.3, "landmarks": 80, "landmarks_created": 120, "line_factors": 900,
            "nis_median": 1.5, "nis_mean": 3.0, "nis_beyond_99": 0.1, "odometry_scale": None,
            "dgps": {"xy_error_mean": mean, "xy_error_max": 2 * mean, "dr_xy_error_mean": 2.7,
                     "ratio_to_dr_mean": mean / 2.7}}


def test_selection_is_the_minimum_entropy_whatever_the_dgps_error():
    rows = [_row("a", 9.62, 1.2), _row("b", 9.60, 3.0), _row("c", 9.65, 0.5)]
    chosen = select(rows)
    assert chosen["name"] == "b" and "dgps" not in chosen
    text = _table(rows, "b")
    assert "b **selected**" in text and text.count("\n") == len(rows) + 1


def test_candidate_config_changes_only_the_two_parameters():
    base = MarinaConfig()
    c = candidate_config(base, 4.0, 0.01)
    assert c.scan.lines.min_length == 4.0 and c.odometry_scale_sigma == 0.01
    assert c.scan.lines.max_range == base.scan.lines.max_range and c.scan.sense == base.scan.sense and c.nav == base.nav and c.robust == base.robust


def test_recorder_gives_the_nis_of_every_line_factor():
    from linegraph.geometry import Segment
    from linegraph.stream import Landmark, LineObservation

    R = np.diag([0.5 ** 2, np.deg2rad(2.0) ** 2])
    obs = LineObservation.from_segment(Segment.from_endpoints([10.0, -3.0], [10.0, 3.0]), R)

    class Fake:
        def __init__(self):
            self.landmarks = [Landmark(0, np.array([11.0, 0.0]), np.eye(2), np.zeros((2, 2)), 1)]

        def _add_line_factor(self, k, j, o):
            pass

        def estimate(self):
            return SimpleNamespace(poses=np.zeros((1, 3)))

    rec = _LineFactorRecorder()
    fake = Fake()
    rec(fake)
    fake._add_line_factor(0, 0, obs)
    assert rec.nis() == pytest.approx([1.0 / 0.25])  # 1 m off in rho at sigma 0.5 m
