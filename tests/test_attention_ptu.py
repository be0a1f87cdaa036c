"""PTU model: mechanical limits without wrap-around, 2-degree steps, rate limit, tilt."""

import numpy as np
import pytest

from linegraph.attention import PanTiltUnit, PTUConfig, PTUState, quantise_pan
from linegraph.errors import ConfigError

STEP = np.deg2rad(2.0)


def steps(angle: float) -> float:
    return angle / STEP


def test_pan_limits_clip_and_never_wrap():
    ptu = PanTiltUnit()
    ptu.command(4.0)
    assert ptu.state.target_pan == np.pi
    ptu.command(-4.0)
    assert ptu.state.target_pan == -np.pi
    # 3 pi / 2 is a mechanical position beyond the limit, not -pi / 2
    ptu.command(1.5 * np.pi)
    assert ptu.state.target_pan == np.pi


def test_near_full_turn_from_minus_pi_to_pi():
    cfg = PTUConfig(pan_rate=np.deg2rad(30.0))
    ptu = PanTiltUnit(cfg, pan=-np.pi + 1e-3)
    assert ptu.pan == -np.pi  # on the step grid
    assert ptu.time_to_reach(np.pi) == pytest.approx(12.0)  # 360 deg at 30 deg/s, the long way
    ptu.command(np.pi)
    ptu.step(1.0)
    assert ptu.pan == pytest.approx(-np.pi + np.deg2rad(30.0))  # it went up through 0, not across


def test_quantised_to_two_degrees():
    ptu = PanTiltUnit(PTUConfig(pan_rate=np.deg2rad(1000.0)))
    for target in np.linspace(-3.1, 3.1, 37):
        ptu.command(target)
        ptu.step(10.0)
        assert steps(ptu.pan) == pytest.approx(round(steps(ptu.pan)), abs=1e-12)
        assert abs(ptu.pan - target) <= 0.5 * STEP + 1e-12
    assert quantise_pan(np.deg2rad(2.9)) == pytest.approx(STEP)
    assert quantise_pan(np.deg2rad(179.5)) == np.pi and quantise_pan(-np.deg2rad(181)) == -np.pi


def test_rate_limit_and_arrival():
    rate = np.deg2rad(10.0)
    ptu = PanTiltUnit(PTUConfig(pan_rate=rate))
    ptu.command(np.deg2rad(31.0))  # -> 32 deg
    reached = [ptu.pan]
    for _ in range(50):
        reached.append(ptu.step(0.1).pan)
        assert abs(reached[-1] - reached[-2]) <= rate * 0.1 + STEP + 1e-12
    # a 2-deg stepper at 10 deg/s: one step every 0.2 s, never ahead of rate * t
    assert np.rad2deg(reached[10]) == pytest.approx(10.0)
    assert all(abs(p) <= rate * 0.1 * k + 1e-12 for k, p in enumerate(reached))
    assert ptu.pan == pytest.approx(np.deg2rad(32.0)) and not ptu.state.moving
    # a new command mid-way reverses from where the head is
    ptu.command(0.0)
    ptu.step(1.0)
    assert np.rad2deg(ptu.pan) == pytest.approx(22.0)


def test_tilt_has_its_own_limits_and_rate():
    cfg = PTUConfig(tilt_limits=(-np.deg2rad(30), np.deg2rad(10)), tilt_rate=np.deg2rad(20.0))
    ptu = PanTiltUnit(cfg)
    ptu.command(0.0, tilt=np.deg2rad(45))
    assert ptu.state.target_tilt == pytest.approx(np.deg2rad(10))
    ptu.step(0.25)
    assert np.rad2deg(ptu.tilt) == pytest.approx(4.0)
    ptu.command(0.5)  # tilt=None keeps the tilt target
    assert ptu.state.target_tilt == pytest.approx(np.deg2rad(10))
    ptu.command(0.0, tilt=-1.0)
    assert ptu.state.target_tilt == pytest.approx(-np.deg2rad(30))


def test_bad_input():
    ptu = PanTiltUnit()
    with pytest.raises(ValueError):
        ptu.command(np.nan)
    with pytest.raises(ValueError):
        ptu.step(-0.1)
    with pytest.raises(ConfigError):
        PTUConfig(pan_rate=0.0)
    with pytest.raises(ConfigError):
        PTUConfig(pan_limits=(1.0, -1.0))
    assert isinstance(ptu.state, PTUState)
