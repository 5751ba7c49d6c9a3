"""SET_ATTITUDE_TARGET at the door (``autopilot.gcs.offboard.attitude_target``: PX4's reading of
type_mask, bad input refused or clamped), the rate reference it becomes
(``autopilot.navigation.attitude_target``), the commander's rules for it, and both built-in
controllers' attitude entry."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.commander.commander import Commander
from autopilot.commander.interface import Mode
from autopilot.control.interface import attitude_refusal
from autopilot.control.registry import default_gains, make_controller, parse_controller
from autopilot.estimation.interface import VehicleEstimate
from autopilot.gcs.offboard import attitude_target
from autopilot.navigation.attitude_target import (
    MAX_LEAD,
    AttitudeReference,
    AttitudeTarget,
)
from autopilot.settings import FlightSettings
from sitl_common.airframe import load_vehicle
from sitl_common.frames import Home
from sitl_common.quaternions import euler_from_quaternion, quaternion_from_euler
from sitl_common.setpoints import AttitudeSetpoint
from tests.paths import VEHICLE

ATTITUDE = 0b0000_0111  # MAVSDK's set_attitude: the three rates ignored
RATES = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # MAVSDK's set_attitude_rate
NED_ROLL_30 = [math.cos(math.radians(15)), math.sin(math.radians(15)), 0.0, 0.0]


def message(mask: int, q: list[float] | None = None, rates: tuple[float, float, float] = (
        0.0, 0.0, 0.0), thrust: float = 0.5) -> M.MAVLink_set_attitude_target_message:
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, q or [1.0, 0.0, 0.0, 0.0],
                                                 *rates, thrust)


def test_an_attitude_target_is_the_quaternion_in_the_paper_frame() -> None:
    q_ned = quaternion_from_euler(0.1, 0.2, 0.3)  # FRD -> NED, (roll, pitch, yaw) NED
    target, note = attitude_target(message(ATTITUDE, list(q_ned), thrust=0.4))
    assert note is None and target is not None and target.thrust == 0.4
    assert target.attitude is not None
    roll, pitch, yaw = euler_from_quaternion(target.attitude)  # FLU -> NWU
    assert (roll, pitch, yaw) == pytest.approx((0.1, -0.2, -0.3))


def test_body_rates_are_flown_when_the_attitude_is_ignored() -> None:
    target, note = attitude_target(message(RATES, rates=(0.1, 0.2, 0.3)))
    assert note is None and target is not None
    assert target.attitude is None and target.body_rates == (0.1, -0.2, -0.3)  # FRD -> FLU
    target, _ = attitude_target(message(RATES | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
                                        rates=(0.1, 0.2, 0.3)))
    assert target is not None and target.body_rates == (0.1, -0.2, 0.0)  # yaw rate 0


def test_type_masks_as_px4_reads_them() -> None:
    # both given: the attitude (PX4's attitude controller overrides the rate setpoint)
    target, _ = attitude_target(message(0, NED_ROLL_30, rates=(1.0, 1.0, 1.0)))
    assert target is not None and target.attitude is not None
    # a roll or a pitch rate ignored with the attitude ignored: nothing to fly
    for mask in (RATES | 1, RATES | 2, 0xFF):
        target, reason = attitude_target(message(mask))
        assert target is None and reason is not None and "no attitude nor body rates" in reason
    # THROTTLE_IGNORE: PX4's zero-initialised setpoint, a thrust of 0
    target, _ = attitude_target(message(ATTITUDE | M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE,
                                        thrust=0.8))
    assert target is not None and target.thrust == 0.0
    target, reason = attitude_target(message(ATTITUDE | 32))  # THRUST_BODY_SET
    assert target is None and reason is not None and "thrust_body" in reason


@pytest.mark.parametrize("q, why", [([math.nan, 0.0, 0.0, 0.0], "not finite"),
                                    ([1.0, math.inf, 0.0, 0.0], "not finite"),
                                    ([0.0, 0.0, 0.0, 0.0], "length 0")])
def test_a_quaternion_without_an_attitude_is_refused(q: list[float], why: str) -> None:
    target, reason = attitude_target(message(ATTITUDE, q))
    assert target is None and reason is not None and why in reason
    assert len(reason) <= 50  # one STATUSTEXT


def test_a_non_unit_quaternion_is_normalised_as_px4_does() -> None:
    target, note = attitude_target(message(ATTITUDE, [2.0 * c for c in NED_ROLL_30]))
    assert note is None and target is not None and target.attitude is not None
    assert math.fsum(c * c for c in target.attitude) == pytest.approx(1.0)
    assert euler_from_quaternion(target.attitude)[0] == pytest.approx(math.radians(30))


@pytest.mark.parametrize("thrust, flown", [(1.5, 1.0), (-0.3, 0.0)])
def test_a_thrust_outside_0_1_is_clamped_and_said(thrust: float, flown: float) -> None:
    target, note = attitude_target(message(ATTITUDE, thrust=thrust))
    assert target is not None and target.thrust == flown
    assert note is not None and "clamped" in note and len(note) <= 50


@pytest.mark.parametrize("mask, rates, thrust", [(ATTITUDE, (0.0, 0.0, 0.0), math.nan),
                                                 (RATES, (math.nan, 0.0, 0.0), 0.5),
                                                 (RATES, (0.0, 0.0, math.inf), 0.5)])
def test_values_that_are_not_finite_are_refused(mask: int, rates: tuple[float, float, float],
                                                thrust: float) -> None:
    target, reason = attitude_target(message(mask, rates=rates, thrust=thrust))
    assert target is None and reason is not None and "not finite" in reason


LEVEL = (1.0, 0.0, 0.0, 0.0)


def test_body_rates_are_integrated_into_an_attitude_reference() -> None:
    ref = AttitudeReference(AttitudeTarget(None, (0.0, 0.0, 1.0), 0.3))
    first = ref.setpoint(10.0, LEVEL)
    assert first == AttitudeSetpoint(LEVEL, (0.0, 0.0, 1.0), 0.3)  # starts at the vehicle
    turned = quaternion_from_euler(0.0, 0.0, 0.3)
    sp = ref.setpoint(10.3, turned)  # the vehicle followed
    assert euler_from_quaternion(sp.attitude)[2] == pytest.approx(0.3)
    assert ref.setpoint(10.3, turned) is sp  # once per tick


def test_the_rate_reference_leads_the_vehicle_by_at_most_max_lead() -> None:
    ref = AttitudeReference(AttitudeTarget(None, (1.0, 0.0, 0.0), 0.3))
    for k in range(21):  # 2 s at 1 rad/s of roll while the vehicle stays level
        sp = ref.setpoint(0.1 * k, LEVEL)
    assert euler_from_quaternion(sp.attitude)[0] == pytest.approx(MAX_LEAD)
    ref.restart()  # entering Offboard again: from the vehicle
    assert ref.setpoint(5.0, LEVEL).attitude == LEVEL


def _flying_commander(refusal: str | None = None) -> Commander:
    c = Commander(FlightSettings(), Home(), load_vehicle(VEHICLE))
    c.attitude_refusal = refusal
    c.update(0.0, VehicleEstimate(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, 0.0),
                                  (0.0, 0.0, 0.0)))
    return c


def test_offboard_is_accepted_on_an_attitude_stream_and_flies_it() -> None:
    c = _flying_commander()
    assert c.set_mode(Mode.OFFBOARD) is not None  # no stream yet
    assert c.offboard_attitude(AttitudeTarget(LEVEL, (0.0, 0.0, 0.0), 0.5)) is None
    assert c.set_mode(Mode.OFFBOARD) is None
    assert c.attitude_setpoint() == AttitudeSetpoint(LEVEL, (0.0, 0.0, 0.0), 0.5)
    c.offboard_setpoint((0.0, 0.0, 2.0), None, None)  # a position target takes over
    assert c.attitude_setpoint() is None


def test_a_controller_without_the_attitude_entry_is_denied_with_the_reason() -> None:
    reason = attitude_refusal(object())
    assert reason is not None and "update_attitude" in reason
    c = _flying_commander(reason)
    assert c.offboard_attitude(AttitudeTarget(LEVEL, (0.0, 0.0, 0.0), 0.5)) == reason
    denied = c.set_mode(Mode.OFFBOARD)
    assert denied is not None and "update_attitude" in denied
    assert c.mode is not Mode.OFFBOARD and c.attitude_setpoint() is None


@pytest.mark.parametrize("name", ["composite", "traditional", "pid"])
def test_the_built_in_controllers_fly_an_attitude_setpoint(name: str) -> None:
    """Hovering level, asked for 20 deg of roll at the hover thrust: the roll torque is
    positive (FLU: right side down), the lift the thrust's newtons, the reference the target."""
    vehicle = load_vehicle(VEHICLE)
    kind = parse_controller(name, "test")
    controller = make_controller(kind, vehicle, default_gains(kind))
    assert attitude_refusal(controller) is None
    state = VehicleEstimate(0, (0.0, 0.0, 5.0), (0.0, 0.0, 0.0), LEVEL, (0.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0))
    thrust = vehicle.mass * vehicle.gravity / vehicle.max_thrust
    target = quaternion_from_euler(math.radians(20), 0.0, 0.0)
    for k in range(3):
        out = controller.update_attitude(0.001 * k, state, AttitudeSetpoint(
            target, (0.0, 0.0, 0.0), thrust))
    signals = dict(zip(controller.signal_names, out.signals, strict=True))
    assert signals["tau_x_cmd"] > 0.0
    assert signals["U_L_cmd"] == pytest.approx(vehicle.mass * vehicle.gravity)
    assert signals["phid"] == pytest.approx(math.radians(20))
    ref = controller.attitude_reference()
    assert abs(sum(a * b for a, b in zip(ref, target, strict=True))) == pytest.approx(1.0)
