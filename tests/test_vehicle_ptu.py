"""The [ptu] section of the vehicle config: defaults, ranges named by key, and how it joins the
pan topic and joint the sonar's mounting reads."""

from __future__ import annotations

import math

import pytest

from linegraph.attention.director import POINTING_POLICIES
from linegraph.config import describe, from_dict
from linegraph.errors import ConfigError
from linegraph.apps.jobs.run import RunConfig
from linegraph.sources.vehicle import VehicleConfig
from linegraph.sources.vehicle.config import PanTiltConfig

TOPICS = {"sonar": "/sonar", "velocity": "/dvl"}


def test_absent_section_is_no_ptu_and_changes_nothing():
    cfg = from_dict(VehicleConfig, {"topics": TOPICS})
    assert not cfg.ptu.present and cfg.ptu == PanTiltConfig()
    assert cfg.require_topics() == {"sonar": "/sonar", "velocity": "/dvl"}
    assert cfg.pan_joint is None


def test_defaults_have_reasons_and_the_policy_is_ig():
    p = PanTiltConfig()
    assert (p.joint, p.pan_limits_deg, p.rate_deg, p.resolution_deg, p.command_period, p.policy) == \
        ("pan", (-180.0, 180.0), 30.0, 2.0, 1.0, "IG")
    rows = {k: reason for k, _, _, reason in describe(VehicleConfig)}
    for key in ("topic", "joint", "pan_limits_deg", "rate_deg", "resolution_deg", "command_period", "policy"):
        assert rows[f"ptu.{key}"], key
    assert set(POINTING_POLICIES) == {"IG", "A1", "A2", "P1", "P2", "P3", "FWD"}


def test_a_section_with_a_topic_is_a_ptu_that_fills_the_pan_role():
    cfg = from_dict(VehicleConfig, {"topics": TOPICS, "ptu": {"topic": "/ptu/joint_states", "joint": "ptu_pan",
                                                              "policy": "A2"}})
    assert cfg.ptu.present and cfg.ptu.policy == "A2"
    assert cfg.require_topics()["pan"] == "/ptu/joint_states"
    assert cfg.pan_joint == "ptu_pan"
    run = from_dict(RunConfig, {"topics": TOPICS, "ptu": {"topic": "/ptu"}})  # linegraph run reads it too
    assert run.vehicle.ptu.topic == "/ptu"


@pytest.mark.parametrize("key, value, text", [
    ("rate_deg", 0.0, "ptu.rate_deg = 0"),
    ("rate_deg", 1000.0, "ptu.rate_deg = 1000"),
    ("rate_deg", math.nan, "ptu.rate_deg = nan"),
    ("resolution_deg", -2.0, "ptu.resolution_deg = -2"),
    ("command_period", 0.0, "ptu.command_period = 0"),
    ("pan_limits_deg", [-200.0, 180.0], "ptu.pan_limits_deg[0] = -200"),
    ("pan_limits_deg", [90.0, -90.0], "ptu.pan_limits_deg = [90, -90] must be [lo, hi]"),
    ("policy", "A3", "ptu.policy = 'A3' is not one of"),
    ("joint", "", 'ptu.joint = "" names no joint'),
])
def test_bad_values_are_one_line_config_errors_naming_the_key(key, value, text):
    with pytest.raises(ConfigError) as err:
        from_dict(VehicleConfig, {"topics": TOPICS, "ptu": {"topic": "/ptu", key: value}}, where="v.toml")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"v.toml: {text}"), msg


def test_a_section_without_a_topic_is_refused_not_silently_ignored():
    with pytest.raises(ConfigError, match="names no topic"):
        from_dict(VehicleConfig, {"topics": TOPICS, "ptu": {"policy": "A1"}})


def test_conflicting_pan_topic_or_joint_is_refused():
    with pytest.raises(ConfigError, match="two pan topics"):
        from_dict(VehicleConfig, {"topics": {**TOPICS, "pan": "/a"}, "ptu": {"topic": "/b"}})
    with pytest.raises(ConfigError, match="two pan joints"):
        from_dict(VehicleConfig, {"topics": TOPICS, "sonar": {"pan_joint": "j1"}, "ptu": {"topic": "/b", "joint": "j2"}})
    same = from_dict(VehicleConfig, {"topics": {**TOPICS, "pan": "/b"}, "ptu": {"topic": "/b"}})
    assert same.require_topics()["pan"] == "/b"
