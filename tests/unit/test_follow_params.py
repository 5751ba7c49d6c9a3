"""Follow Me's FLW_TGT_* parameters through the autopilot's real ground-station link with
pymavlink (the wiring ``python -m autopilot`` builds): each PARAM_SET is answered with the new
value (MAVSDK's ``follow_me.set_config`` waits for exactly that) and reaches the flight
settings Follow Me reads; PX4's ranges refuse what PX4 refuses, with the old value."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.gcs.params.encoding import decode_value, encode_value
from tests.unit.test_wiring import GroundStation, _close, _fly_with

pytestmark = pytest.mark.io  # a ground station of our own on loopback UDP


@pytest.fixture
def station() -> Iterator[GroundStation]:
    s = GroundStation()
    yield s
    if s.autopilot is not None:
        _close(s.autopilot)
    s.close()


def _set_int(station: GroundStation, name: str, value: int) -> int:
    """PARAM_SET of an INT32 parameter (bytewise, as MAVSDK sends it to PX4); the answer."""
    station.send(mavlink.MAVLink_param_set_message(
        1, 1, name.encode(), encode_value(value, mavlink.MAV_PARAM_TYPE_INT32),
        mavlink.MAV_PARAM_TYPE_INT32))
    answer = station.await_message("PARAM_VALUE", param_id=name)
    assert answer.param_type == mavlink.MAV_PARAM_TYPE_INT32
    return int(decode_value(answer.param_value, answer.param_type))


def test_flw_tgt_parameters_are_answered_and_reach_the_settings(
        station: GroundStation) -> None:
    autopilot = _fly_with(station)
    settings = lambda: autopilot.stack.commander.settings  # noqa: E731 - read after each set
    for name, value in (("FLW_TGT_HT", 12.0), ("FLW_TGT_DST", 2.0), ("FLW_TGT_FA", -90.0),
                        ("FLW_TGT_RS", 0.5), ("FLW_TGT_MAX_VEL", 10.0)):
        assert station.param_set(name, value).param_value == pytest.approx(value)
    s = settings()
    assert (s.follow_height, s.follow_distance, s.follow_max_speed) == (12.0, 2.0, 10.0)
    assert math.isclose(s.follow_angle, math.radians(-90.0), rel_tol=1e-6)
    assert s.follow_responsiveness == 0.5
    assert _set_int(station, "FLW_TGT_ALT_M", 2) == 2
    assert settings().follow_altitude_mode == 2


def test_flw_tgt_values_outside_px4s_ranges_are_refused(station: GroundStation) -> None:
    """FLW_TGT_HT below PX4's 8 m, FLW_TGT_DST below 1 m, FLW_TGT_RS above 1, FLW_TGT_FA past
    180 deg, FLW_TGT_ALT_M 3: the old value comes back and a STATUSTEXT names the parameter."""
    autopilot = _fly_with(station)
    before = autopilot.stack.commander.settings
    for name, value, old in (("FLW_TGT_HT", 5.0, 8.0), ("FLW_TGT_DST", 0.5, 8.0),
                             ("FLW_TGT_RS", 1.5, 0.1), ("FLW_TGT_FA", 270.0, 180.0)):
        assert station.param_set(name, value).param_value == pytest.approx(old)
        assert any(name in text for text in station.texts())
    assert _set_int(station, "FLW_TGT_ALT_M", 3) == 0
    assert autopilot.stack.commander.settings == before
