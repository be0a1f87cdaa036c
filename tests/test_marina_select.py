"""Model selection by map entropy (linegraph.apps.studies.marina_select): the choice never reads DGPS."""

from types import SimpleNamespace

import numpy as np
import pytest

from linegraph.apps.jobs.marina import MarinaJobConfig
from linegraph.apps.studies.marina_select import LineFactorRecorder, _table, candidate_config, select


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
    base = MarinaJobConfig()
    c = candidate_config(base, 4.0, 0.01)
    assert c.marina.scan.lines.min_length == 4.0 and c.backend.graph.odometry_scale_sigma == 0.01
    assert c.marina.scan.lines.max_range == base.marina.scan.lines.max_range and c.marina.nav == base.marina.nav
    assert c.marina.scan.sense == base.marina.scan.sense
    assert c.backend.robust == base.backend.robust and c.backend.association == base.backend.association


def test_recorder_gives_the_nis_of_every_line_factor():
    from linegraph.geometry import Segment
    from linegraph.stream import Landmark, LineObservation

    R = np.diag([0.5 ** 2, np.deg2rad(2.0) ** 2])
    obs = LineObservation.from_segment(Segment.from_endpoints([10.0, -3.0], [10.0, 3.0]), R)

    est = SimpleNamespace(poses=np.zeros((1, 3)),
                          landmarks=[Landmark(0, np.array([11.0, 0.0]), np.eye(2), np.zeros((2, 2)), 1)])
    rec = LineFactorRecorder()
    rec.on_line(0, 0, obs, True)
    assert rec.created == 1
    assert rec.nis(est) == pytest.approx([1.0 / 0.25])  # 1 m off in rho at sigma 0.5 m
