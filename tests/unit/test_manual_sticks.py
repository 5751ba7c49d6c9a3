"""The stick shaping of the manual modes against PX4's formulas (mathlib's expo, deadzone and
expo_deadzone; the throttle curve of MPC_THR_CURVE 0), and MANUAL_CONTROL read at the door as
PX4's mavlink receiver reads it, out-of-range axes clamped."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.gcs.commands import manual_sticks
from autopilot.navigation.manual import (
    Sticks,
    collective_thrust,
    deadzone,
    expo,
    expo_deadzone,
    unit_limited,
    wants_takeoff,
)


def test_deadzone_is_zero_inside_and_continuous_outside() -> None:
    assert deadzone(0.1, 0.1) == 0.0 and deadzone(-0.05, 0.1) == 0.0
    assert deadzone(0.1 + 1e-9, 0.1) == pytest.approx(0.0, abs=1e-8)  # no step at its edge
    assert deadzone(0.55, 0.1) == pytest.approx(0.5)  # (0.55 - 0.1) / 0.9
    assert deadzone(-1.0, 0.1) == -1.0 and deadzone(3.0, 0.1) == 1.0  # clamped first


def test_expo_is_px4s_cubic_blend() -> None:
    assert expo(0.5, 0.6) == pytest.approx(0.4 * 0.5 + 0.6 * 0.125)
    assert expo(1.0, 0.6) == 1.0 and expo(-1.0, 0.6) == -1.0 and expo(0.5, 0.0) == 0.5
    assert expo_deadzone(0.55, 0.6, 0.1) == pytest.approx(expo(0.5, 0.6))


def test_horizontal_sticks_stay_in_the_unit_circle() -> None:
    x, y = unit_limited(1.0, 1.0)
    assert x == pytest.approx(2 ** -0.5) and y == pytest.approx(2 ** -0.5)
    assert unit_limited(0.3, -0.4) == (0.3, -0.4)


def test_throttle_curve_maps_min_hover_and_max() -> None:
    assert collective_thrust(0.0, 0.08, 0.4) == pytest.approx(0.08)
    assert collective_thrust(0.5, 0.08, 0.4) == pytest.approx(0.4)
    assert collective_thrust(1.0, 0.08, 0.4) == pytest.approx(1.0)
    assert collective_thrust(0.75, 0.08, 0.4) == pytest.approx(0.7)


def manual(x: int, y: int, z: int, r: int, target: int = 1) -> M.MAVLink_manual_control_message:
    return M.MAVLink_manual_control_message(target, x, y, z, r, 0)


def test_manual_control_is_read_as_px4_reads_it() -> None:
    assert manual_sticks(manual(500, -250, 1000, 1000)) == Sticks(0.5, -0.25, 1.0, 1.0)
    assert manual_sticks(manual(0, 0, 500, 0)) == Sticks(0.0, 0.0, 0.5, 0.0)


@pytest.mark.parametrize(("x", "z", "pitch", "throttle"), [
    (32767, 32767, 0.0, 0.5),  # INT16_MAX ("axis unused" in MAVLink): centred, as PX4 does
    (-32768, -32768, 0.0, 0.5),
    (1001, -1, 0.0, 0.0),  # a throttle below 0: the lowest
    (1000, -1000, 1.0, 0.0),
])
def test_out_of_range_axes_are_centred(x: int, z: int, pitch: float, throttle: float) -> None:
    sticks = manual_sticks(manual(x, x, z, x))
    assert sticks == Sticks(pitch, pitch, throttle, pitch)


def test_takeoff_needs_the_throttle_above_px4s_threshold() -> None:
    assert not wants_takeoff(None) and not wants_takeoff(Sticks(0.0, 0.0, 0.6, 0.0))
    assert wants_takeoff(Sticks(0.0, 0.0, 0.7, 0.0))
