"""One landmark per wall on the marina, per backend family (``MarinaJobConfig.walls``): the
factor graphs and the filters each get their own streak test and absorb settings, written
into the extractor and association when the run starts, and set nowhere else."""

from dataclasses import replace

import pytest

from linegraph.config import from_dict, merge, to_dict
from linegraph.errors import ConfigError
from linegraph.apps.jobs.marina import MarinaJobConfig
from linegraph.sources.marina.config import WallFamilies, WallSettings


@pytest.mark.parametrize("name", ["isam2", "batch", "ekf", "ukf", "dr"])
def test_each_backend_runs_its_familys_wall_settings(name):
    cfg = MarinaJobConfig(backend_name=name)
    walls = {"isam2": cfg.walls.graph, "batch": cfg.walls.graph, "ekf": cfg.walls.filter,
             "ukf": cfg.walls.filter, "dr": WallSettings()}[name]
    marina, backend = cfg.resolved()
    assert marina.scan.lines.min_bearing_span_deg == walls.min_bearing_span_deg
    assert marina.scan.lines.min_pings == walls.min_pings
    assert backend.association.absorb == walls.absorb and backend.association.absorb_as == walls.absorb_as
    # everything else is the job's own
    assert marina.scan.lines.min_length == cfg.marina.scan.lines.min_length
    assert backend.association.max_gap == cfg.backend.association.max_gap


def test_the_families_are_set_on_the_command_line_and_kept_in_config_json():
    cfg = merge(MarinaJobConfig(), {"walls": {"graph": {"absorb": [10, 3], "absorb_as": "extent"},
                                              "filter": {"min_bearing_span_deg": 3.0}}})
    g = cfg.walls.graph
    assert g == WallSettings(g.min_bearing_span_deg, g.min_pings, (10.0, 3.0), "extent")
    assert replace(cfg, backend_name="ekf").resolved()[0].scan.lines.min_bearing_span_deg == 3.0
    assert from_dict(MarinaJobConfig, to_dict(cfg)) == cfg


def test_a_wall_setting_made_outside_walls_is_refused_with_the_key_to_use():
    cfg = merge(MarinaJobConfig(), {"backend": {"association": {"absorb": [10, 3]}}})
    with pytest.raises(ConfigError, match="walls.graph.absorb"):
        cfg.resolved()
    cfg = merge(MarinaJobConfig(), {"marina": {"scan": {"lines": {"min_bearing_span_deg": 3.0}}}})
    with pytest.raises(ConfigError, match="walls.filter.min_bearing_span_deg"):
        cfg.resolved()


def test_wall_settings_are_checked():
    with pytest.raises(ConfigError):
        WallSettings(min_bearing_span_deg=-1.0)
    with pytest.raises(ConfigError, match="absorb_as"):
        WallSettings(absorb_as="keep")
    with pytest.raises(ConfigError):
        WallFamilies(graph=WallSettings(absorb=(0.0, 3.0)))
