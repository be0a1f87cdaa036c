"""``linegraph run`` on simulated image-sonar bags with only the minimal vehicle config: an FLS
publishing ``ProjectedSonarImage`` frames (ROS 2 MCAP) and an MSIS publishing one beam a
message (ROS 1), both drawn with speckle, side lobes, a seabed band, near-field ringing, a
falling gain and fish. iSAM2 at most half of dead reckoning's error (and at most 0.4 / 0.5 m),
about one landmark per wall, the whole survey estimated."""


import pytest

from linegraph.sources.sim.harbour_bag import HarbourBagConfig, write_harbour_bag
from tests.test_run_bag import _run, vehicle_toml  # noqa: F401 (vehicle_toml: a fixture)

WALLS = 15  # the harbour scenario's
SURVEY_S = 447.0  # one lap


@pytest.mark.parametrize("sonar, fmt, limit", [("fls_image", "mcap", 0.4), ("msis_image", "ros1", 0.5)])
def test_an_image_sonar_survey_from_the_minimal_config(sonar, fmt, limit, vehicle_toml, tmp_path):
    # a coarser, slower FLS than the experiment's keeps the bag small (40 MB)
    cfg = HarbourBagConfig(sonar=sonar, seed=2, image_bins=400, image_rate=1.0)
    bag = write_harbour_bag(tmp_path / ("survey" if fmt != "ros1" else "survey.bag"), fmt, cfg)
    m = _run(bag, vehicle_toml, tmp_path / "out")
    assert m["xy_error_mean"] <= min(limit, 0.5 * m["dr_xy_error_mean"]), m
    assert 8 <= m["landmarks"] <= 30, m["landmarks"]
    assert m["duration_s"] >= 0.95 * SURVEY_S - 12.0  # an MSIS keyframe closes a turn of the head
