"""Every config value is checked against its physical range where the file is read: a value
outside (NaN, an infinity, 1e308, a negative sigma, a latitude of 100 deg) is a one-line
ConfigError naming its dotted key, the value and the allowed range."""

from __future__ import annotations

import functools
import math

import pytest

from linegraph.config import apply_overrides, describe, from_dict, parse_set
from linegraph.errors import ConfigError
from linegraph.apps.jobs.marina import MarinaJobConfig
from linegraph.apps.jobs.run import RunConfig
from linegraph.recording import Evaluation
from linegraph.sources.vehicle import VehicleConfig

ROOTS = (RunConfig, MarinaJobConfig)
#: the float fields where an infinity means "off" (the field comments say so)
INF_ALLOWED = {"backend.filter.max_nis", "backend.association.max_gap"}
MOUNT = {"sonar": {"x": 0.5, "y": 0.0, "yaw_deg": 0.0}}


def _nested(key: str, value) -> dict:
    out = node = {}
    *parts, last = key.split(".")
    for part in parts:
        node = node.setdefault(part, {})
    node[last] = value
    return out


def _float_leaves(cls):
    """``(key, type)`` of every float leaf of ``cls``, tuples of floats included."""
    for key, kind, _, _ in describe(cls):
        if "float" in kind or (kind == "tuple" and key.endswith("compass_lags")):
            yield key, kind


def _with(default_cfg, key: str, kind: str, bad):
    """The value to write for ``key``: ``bad`` itself, or the default list with ``bad`` first."""
    if kind.startswith("tuple"):
        current = functools.reduce(getattr, key.split("."), default_cfg) or ()
        items = list(current) or [1.0, 1.0]
        if key.endswith("absorb"):
            items = [15.0, 5.0]
        return [bad] + [float(v) for v in items[1:]], f"{key}[0]"
    return bad, key


def _refused(cls, data: dict, key: str) -> str:
    with pytest.raises(ConfigError) as err:
        from_dict(cls, data, where="cfg.toml")
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"cfg.toml: {key} = "), text
    return text


LEAVES = [(cls, key, kind) for cls in ROOTS for key, kind in _float_leaves(cls)]


@pytest.mark.parametrize("cls, key, kind", LEAVES, ids=[f"{c.__name__}:{k}" for c, k, _ in LEAVES])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_every_float_of_a_config_file_must_be_finite(cls, key, kind, bad):
    value, named = _with(cls(), key, kind, bad)
    if key in INF_ALLOWED and bad == math.inf:
        from_dict(cls, _nested(key, value))
        return
    text = _refused(cls, _nested(key, value), named)
    assert "is outside" in text or "not a finite number" in text or "is not one of 1.0, -1.0" in text


@pytest.mark.parametrize("key, value, allowed", [
    ("sonar.yaw_deg", 1e308, "[-360, 360] deg"),
    ("sonar.yaw_deg", -400.0, "[-360, 360] deg"),
    ("sonar.x", 1e5, "[-100, 100] m"),
    ("sonar.y", -250.0, "[-100, 100] m"),
    ("sonar.keyframe_interval", -1.0, "[0, 3600] s"),
    ("sonar.ping_threshold", 0.0, "(0, 1]"),
    ("sonar.sector_deg", 1e308, "(0, 720] deg"),
    ("sonar.min_range", -0.5, "[0, 1000] m"),
    ("sonar.lines.rho_cell", -0.3, "(0, 1000] m"),
    ("sonar.lines.theta_cell_deg", 1e308, "(0, 180] deg"),
    ("navigation.velocity_sigma", -0.05, "(0, 20] m/s"),
    ("navigation.velocity_sigma", 0.0, "(0, 20] m/s"),
    ("navigation.yaw_rate_sigma", 1e308, "(0, 12.5664] rad/s"),
    ("navigation.compass_sigma_deg", 400.0, "(0, 180] deg"),
    ("navigation.heading_interval", 1e308, "(0, 3600] s"),
    ("align_window", 1e308, "(0, 1e+10] s"),
    ("align_window", -60.0, "(0, 1e+10] s"),
    ("origin[0]", 100.0, "[-90, 90] deg"),
    ("origin[1]", 200.0, "[-180, 180] deg"),
    ("backend.association.alpha", 1.0, "(0, 1)"),
    ("backend.association.coarse_theta", 1e308, "(0, 3.14159] rad"),
    ("backend.initial_sigma[1]", -0.01, "(0, 1e+07]"),
    ("backend.graph.merge_alpha", 1.5, "(0, 1)"),
    ("backend.graph.odometry_scale_sigma", -0.05, "(0, 1000]"),
    ("backend.graph.relinearize_skip", 0, "[1, 1e+09] updates"),
    ("backend.filter.max_nis", -1.0, "(0, inf]"),
])
def test_run_config_values_outside_their_range(key, value, allowed):
    if key.startswith("origin"):
        data = {"origin": [value, 3.0] if key == "origin[0]" else [42.0, value]}
    elif key == "backend.initial_sigma[1]":
        data = _nested("backend.initial_sigma", [0.01, value, 0.01])
    else:
        data = _nested(key, value)
    text = _refused(RunConfig, data, key)
    assert f"is outside {allowed}" in text, text


@pytest.mark.parametrize("key, value, allowed", [
    ("marina.align_window", math.inf, "(0, 1e+10] s"),
    ("marina.split_at", -1.0, "[0, 1e+10] s"),
    ("marina.nav.sigma_v", -0.38, "(0, 20] m/s"),
    ("marina.nav.max_invalid_fraction", 1.5, "[0, 1]"),
    ("marina.nav.max_velocity_gap", 1e308, "(0, 3600] s"),
    ("marina.scan.zero_deg", 1e308, "[-360, 360] deg"),
    ("marina.scan.sectors_per_turn", 0, "[1, 200]"),
    ("marina.scan.lines.min_points", 1, "[2, 1e+09]"),
    ("marina.scan.lines.max_range", 1e308, "(0, 1000] m"),
])
def test_marina_config_values_outside_their_range(key, value, allowed):
    text = _refused(MarinaJobConfig, _nested(key, value), key)
    assert f"is outside {allowed}" in text, text


@pytest.mark.parametrize("key, value", [("marina.nav.dvl_y_sign", 0.5), ("marina.scan.sense", 2.0),
                                        ("marina.nav.heading_source", "gps"), ("sonar.method", "magic")])
def test_choices_name_the_key_and_the_choices(key, value):
    cls = MarinaJobConfig if key.startswith("marina") else RunConfig
    text = _refused(cls, _nested(key, value), key)
    assert "is not one of" in text


def test_set_items_are_checked_the_same_way():
    """--set reads through the same loader: the value and the key as the user typed them."""
    with pytest.raises(ConfigError, match=r"^--set: sonar\.yaw_deg = 1e\+308 is outside \[-360, 360\] deg"):
        apply_overrides(RunConfig(), ["sonar.yaw_deg=1e308"])
    assert parse_set(["sonar.yaw_deg=90"]) == {"sonar": {"yaw_deg": 90}}


def test_direct_construction_names_the_section():
    from linegraph.sources.vehicle.config import SonarConfig
    with pytest.raises(ConfigError, match=r"^sonar\.yaw_deg = 1e\+308 is outside \[-360, 360\] deg \(one turn"):
        SonarConfig(yaw_deg=1e308)
    with pytest.raises(ConfigError, match=r"^origin\[0\] = 100\.0 is outside \[-90, 90\] deg \(WGS84 latitude\)$"):
        VehicleConfig(origin=(100.0, 3.0))


@pytest.mark.parametrize("field, value", [("align_window", math.inf), ("align_window", 0.0), ("align_window", math.nan),
                                          ("split_at", -5.0), ("split_at", math.inf)])
def test_an_evaluation_window_must_be_finite_and_positive(field, value):
    """align_window = inf used to write Infinity into metrics.json."""
    with pytest.raises(ConfigError, match=rf"^evaluation\.{field} = "):
        Evaluation(**{field: value})
    assert Evaluation(align_window=300.0, split_at=0.0).align_window == 300.0


def test_the_defaults_and_the_marina_values_pass():
    RunConfig(), MarinaJobConfig(), VehicleConfig(origin=(-90.0, 180.0)), Evaluation()
    from_dict(RunConfig, {**MOUNT, "backend": {"filter": {"max_nis": math.inf}, "association": {"max_gap": math.inf}}})


# ----------------------------------------------------------------------------- a run's mounting must be stated


@pytest.mark.parametrize("sonar, missing", [({}, "sonar.x, sonar.y, sonar.yaw_deg"),
                                            ({"x": 0.4}, "sonar.y, sonar.yaw_deg"),
                                            ({"x": 0.4, "y": 0.0, "keyframe_interval": 0.5}, "sonar.yaw_deg")])
def test_a_run_config_must_state_the_sonar_mounting(sonar, missing):
    data = {"topics": {"sonar": "/sonar", "velocity": "/dvl"}}
    if sonar:
        data["sonar"] = sonar
    cfg = from_dict(RunConfig, data)
    with pytest.raises(ConfigError) as err:
        cfg.sonar.require_mounting()
    text = str(err.value)
    assert "\n" not in text and f"does not state the sonar's mounting ({missing})" in text
    assert "[sonar] x = 0.5, y = 0.0, yaw_deg = 0.0" in text
    with pytest.raises(ConfigError, match="does not state the sonar's mounting"):
        cfg.sonar.mount  # noqa: B018 -- nothing downstream can use an unstated mounting


def test_a_stated_mounting_zeros_included_passes_and_programmatic_defaults_stay():
    cfg = from_dict(RunConfig, {"sonar": {"x": 0.0, "y": 0.0, "yaw_deg": 0.0}})
    assert cfg.sonar.mount == (0.0, 0.0, 0.0)
    assert VehicleConfig().sonar.mount == (0.0, 0.0, 0.0)  # the simulators' and tests' default


def test_linegraph_run_without_a_sonar_section_is_one_line_exit_2(tmp_path, capsys):
    from linegraph.apps.cli import main

    toml = tmp_path / "vehicle.toml"
    toml.write_text('[topics]\nsonar = "/sonar/scan"\nvelocity = "/dvl/twist"\n')
    rc = main(["run", "--bag", str(tmp_path / "survey.bag"), "--config", str(toml), "--out", str(tmp_path / "o"),
               "--quiet", "--no-plot"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert "does not state the sonar's mounting (sonar.x, sonar.y, sonar.yaw_deg)" in err
    assert not (tmp_path / "o").exists()
