"""The manual modes on the shared simulation loop: sticks (MANUAL_CONTROL, normalised) move the
vehicle the way PX4 maps them in Position, Altitude and Stabilized, centred sticks hold the
position in Position mode, the deadzone swallows small deflections, the yaw stick turns
clockwise for a positive deflection, and a stick stream that stops enacts NAV_RCL_ACT after
COM_RC_LOSS_T (simulated time: the loop is deterministic)."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.commander.commander import Mode
from autopilot.navigation.manual import CENTRED, Sticks
from tests.sim.inprocess import Flight
from tests.sim.test_gcs_commands import Station, texts

ALTITUDE = 10.0  # m, where each test starts flying
FORWARD = Sticks(1.0, 0.0, 0.5, 0.0)


def airborne(mode: Mode = Mode.POSITION) -> Flight:
    """The vehicle hovering at ALTITUDE in ``mode``, heading north, sticks centred."""
    f = Flight()
    c = f.commander
    f.sticks = CENTRED
    f.step()
    assert c.set_mode(Mode.POSITION) is None and c.arm() is None
    f.sticks = Sticks(0.0, 0.0, 1.0, 0.0)  # full throttle: climb at MPC_Z_VEL_MAX_UP
    assert f.run(20, until=lambda: f.position[2] > ALTITUDE - 1.0)
    f.sticks = CENTRED
    f.run(4)
    assert c.set_mode(mode) is None
    return f


def velocity(f: Flight) -> tuple[float, float, float]:
    return f.plant.body.state.velocity


def yaw(f: Flight) -> float:
    state = f.stack.state
    assert state is not None
    return state.euler[2]


def test_position_mode_refused_without_sticks_and_arming_needs_them() -> None:
    f = Flight()
    c = f.commander
    assert "manual control" in str(c.set_mode(Mode.POSITION))
    f.sticks = CENTRED
    f.step()
    assert c.set_mode(Mode.POSITION) is None
    f.sticks = None
    f.run(1)  # longer than COM_RC_LOSS_T
    assert "no manual control" in str(c.arm())


def test_forward_stick_flies_north_when_heading_north_then_centred_holds() -> None:
    f = airborne()
    assert abs(yaw(f)) < 0.05
    start = f.position
    f.sticks = FORWARD
    f.run(6)
    vx, vy, _ = velocity(f)
    assert vx > 8.0 and abs(vy) < 0.3  # towards MPC_VEL_MANUAL, 10 m/s, north
    f.sticks = CENTRED
    f.run(8)  # brakes within MPC_ACC_HOR
    assert f.speed() < 0.1 and f.position[0] - start[0] > 30.0
    held = f.position
    f.run(5)
    assert math.dist(held, f.position) < 0.1  # centred sticks hold the position
    assert abs(f.position[2] - ALTITUDE) < 1.5


def test_right_stick_flies_east_and_forward_follows_the_heading() -> None:
    f = airborne()
    f.sticks = Sticks(0.0, 0.5, 0.5, 0.0)  # right
    f.run(3)
    vx, vy, _ = velocity(f)
    assert vy < -1.0 and abs(vx) < 0.2  # east is -y in the paper frame (NWU)
    f.sticks = CENTRED
    f.run(4)
    f.sticks = Sticks(0.0, 0.0, 0.5, 1.0)  # yaw right (clockwise) to about east
    f.run(2, until=lambda: yaw(f) < -math.pi / 2)
    f.sticks = CENTRED
    f.run(3)
    heading = yaw(f)
    f.sticks = Sticks(0.5, 0.0, 0.5, 0.0)
    f.run(3)
    vx, vy, _ = velocity(f)
    assert math.atan2(vy, vx) == pytest.approx(heading, abs=0.1)  # forward is the heading


def test_yaw_stick_turns_clockwise_at_mpc_man_y_max() -> None:
    f = airborne()
    f.sticks = Sticks(0.0, 0.0, 0.5, 1.0)
    f.run(0.5)
    before = yaw(f)
    f.run(0.5)
    turned = math.remainder(yaw(f) - before, math.tau)  # the short way (yaw wraps at pi)
    rate = turned / 0.5  # paper frame: counter-clockwise +
    assert rate == pytest.approx(-math.radians(150.0), rel=0.1)
    f.sticks = CENTRED
    f.run(2)
    held = yaw(f)
    f.run(2)
    assert abs(yaw(f) - held) < 0.02  # a centred stick holds the heading


def test_deflections_inside_the_deadzone_do_nothing() -> None:
    f = airborne()
    start = f.position
    f.sticks = Sticks(0.09, -0.09, 0.54, 0.09)  # MPC_HOLD_DZ 0.1 (throttle: 2 * 0.04)
    f.run(5)
    assert math.dist(start, f.position) < 0.1 and abs(yaw(f)) < 0.02
    f.sticks = Sticks(0.3, 0.0, 0.5, 0.0)
    f.run(3)
    assert f.position[0] - start[0] > 0.5  # just outside it, it moves


def test_throttle_climbs_and_descends_within_the_limits() -> None:
    f = airborne()
    f.sticks = Sticks(0.0, 0.0, 1.0, 0.0)
    f.run(3)
    assert velocity(f)[2] == pytest.approx(3.0, abs=0.2)  # MPC_Z_VEL_MAX_UP
    f.sticks = Sticks(0.0, 0.0, 0.0, 0.0)
    f.run(4)
    assert velocity(f)[2] == pytest.approx(-1.5, abs=0.2)  # MPC_Z_VEL_MAX_DN


def test_altitude_mode_tilts_to_accelerate_and_holds_the_height() -> None:
    f = airborne(Mode.ALTITUDE)
    f.max_tilt = 0.0
    f.sticks = Sticks(0.5, 0.0, 0.5, 0.0)
    f.run(2)
    vx, vy, _ = velocity(f)
    # half stick: g tan(35 deg) / 2 = 3.4 m/s^2 north, about 19 deg of tilt
    assert vx > 4.0 and abs(vy) < 0.3
    assert math.radians(14) < f.max_tilt < math.radians(25)
    assert abs(f.position[2] - ALTITUDE) < 1.0


def test_stabilized_mode_tilts_by_the_stick_and_throttle_sets_the_thrust() -> None:
    f = airborne(Mode.STABILIZED)
    f.max_tilt = 0.0
    f.sticks = Sticks(0.0, -0.5, 0.5, 0.0)  # half left: 17.5 deg of MPC_MAN_TILT_MAX
    f.run(1.5)
    assert velocity(f)[1] > 2.0  # west is +y
    assert f.max_tilt == pytest.approx(math.radians(17.5), abs=math.radians(4))
    # level; the Table 1 quadrotor hovers at 1/6 of its thrust, so 0.55 asks for 1/4 of it
    # (1.5 g: 4.9 m/s^2 up) and 0.4 for 0.15 (0.9 g: 1 m/s^2 down)
    f.sticks = Sticks(0.0, 0.0, 0.55, 0.0)
    f.run(1)
    climbing = velocity(f)[2]
    assert climbing == pytest.approx(4.9, abs=1.0)
    f.sticks = Sticks(0.0, 0.0, 0.4, 0.0)
    f.run(2)
    assert velocity(f)[2] - climbing == pytest.approx(-2.0, abs=0.6)


@pytest.mark.parametrize(("action", "mode"), [(1, Mode.HOLD), (2, Mode.RETURN),
                                              (3, Mode.LAND)])
def test_sticks_lost_enact_nav_rcl_act_after_com_rc_loss_t(action: int, mode: Mode) -> None:
    f = airborne()
    c = f.commander
    f.set_params(NAV_RCL_ACT=action)
    f.sticks = None
    last = c.t
    assert f.run(5, until=lambda: c.mode is not Mode.POSITION)
    assert c.mode is mode
    assert c.t - last == pytest.approx(0.5, abs=0.02)  # COM_RC_LOSS_T
    assert f.texts("Manual control lost") == [f"Manual control lost: {mode.label} (NAV_RCL_ACT)"]
    f.sticks = CENTRED
    f.run(0.2)
    assert c.mode is mode and f.texts("Manual control regained")  # the mode stays


def test_sticks_absent_at_arming_or_excepted_mode_do_not_failsafe() -> None:
    f = Flight()
    c = f.commander
    assert c.arm() is None and c.takeoff(5.0) is None
    f.run(8)
    assert c.mode is Mode.HOLD and not f.texts("Manual control")  # never had sticks
    f.set_params(COM_RCL_EXCEPT=2)  # bit 1: Hold (and Takeoff)
    f.sticks = CENTRED
    f.run(0.2)
    f.sticks = None
    f.run(2)
    assert c.mode is Mode.HOLD and not f.texts("Manual control lost")
    f.set_params(COM_RCL_EXCEPT=0)
    f.run(0.2)
    assert c.mode is Mode.RETURN  # no longer excepted: the loss is enacted


def test_on_the_ground_the_throttle_takes_off_and_a_low_one_lands_and_disarms() -> None:
    f = Flight()
    c = f.commander
    f.sticks = CENTRED
    f.step()
    assert c.set_mode(Mode.POSITION) is None and c.arm() is None
    f.run(1)
    assert c.idle and f.position[2] < 0.05  # centred throttle on the ground: idle
    f.sticks = Sticks(0.0, 0.0, 0.8, 0.0)
    assert f.run(5, until=lambda: f.position[2] > 2.0)
    f.sticks = Sticks(0.0, 0.0, 0.0, 0.0)
    assert f.run(30, until=lambda: not c.armed)  # lands, then COM_DISARM_LAND
    assert f.texts("Disarmed") == ["Disarmed (landed)"]


# MAVSDK-Python's manual_control.py example: one of these [roll, pitch, throttle, yaw] every
# 0.1 s, at random, in Position mode
EXAMPLE_INPUTS = [(0, 0, 0.5, 0), (-1, 0, 0.5, 0), (1, 0, 0.5, 0), (0, -1, 0.5, 0),
                  (0, 1, 0.5, 0), (0, 0, 0.5, -1), (0, 0, 0.5, 1), (0, 0, 1, 0), (0, 0, 0, 0)]


def test_the_mavsdk_examples_random_sticks_never_flip_the_vehicle() -> None:
    """With an acceleration feed-forward from the stick's velocity ramp (PX4 has none) four
    seeds out of four flipped the vehicle within 65 s; without, it stays inside the tilt
    limit."""
    f = airborne()
    f.max_tilt = 0.0
    rng = random.Random(6)  # the seed with the largest tilt of eight tried (31 deg)
    for _ in range(300):  # 30 s
        roll, pitch, throttle, yaw_stick = EXAMPLE_INPUTS[rng.randrange(len(EXAMPLE_INPUTS))]
        f.sticks = Sticks(float(pitch), float(roll), float(throttle), float(yaw_stick))
        f.run(0.1)
    assert f.commander.armed and f.commander.mode is Mode.POSITION
    assert f.max_tilt < f.commander.settings.tilt_max, math.degrees(f.max_tilt)


@pytest.mark.io
def test_com_rc_in_mode_decides_whether_manual_control_is_taken() -> None:
    """Through the ground-station door (a real socket): COM_RC_IN_MODE 0 (RC only) and 4 (no
    sticks) ignore MANUAL_CONTROL and say so; 3 (PX4's default) takes it, an axis out of
    range centred."""
    f = Flight()
    station = Station(f)
    try:
        for mode, taken in ((0, False), (4, False), (3, True)):
            f.set_params(COM_RC_IN_MODE=mode)
            f.commander.setpoints.sticks = None
            msg = M.MAVLink_manual_control_message(0, 2000, -300, 700, 0, 0)
            station.handler.handle_manual_control(station.wire(msg), station.peer,
                                                  float(mode))
            said = texts(station.replies())
            if taken:
                assert f.commander.setpoints.sticks == Sticks(0.0, -0.3, 0.7, 0.0)
                assert not said
            else:
                assert f.commander.setpoints.sticks is None
                assert said == [f"MANUAL_CONTROL ignored: COM_RC_IN_MODE is {mode} (1, 2 or "
                                "3 take a joystick over MAVLink)"]
    finally:
        station.close()


def offboard_stream_stops(f: Flight) -> None:
    """Offboard from the hover, a stream of one target for 1 s, then nothing."""
    c = f.commander
    target = f.position
    c.offboard_setpoint(target, None, 0.0)
    assert c.set_mode(Mode.OFFBOARD) is None
    for k in range(1000):
        if k % 50 == 0:
            c.offboard_setpoint(target, None, 0.0)
        f.step()
    assert c.mode is Mode.OFFBOARD
    f.run(1)  # longer than COM_OF_LOSS_T


@pytest.mark.parametrize(("action", "mode"), [(0, Mode.POSITION), (1, Mode.ALTITUDE),
                                              (4, Mode.LAND), (5, Mode.HOLD)])
def test_offboard_loss_with_sticks_enacts_com_obl_rc_act(action: int, mode: Mode) -> None:
    f = airborne()
    f.set_params(COM_OBL_RC_ACT=action)
    offboard_stream_stops(f)
    assert f.commander.mode is mode
    assert f.texts("Offboard setpoints lost") == [
        f"Offboard setpoints lost: {mode.label} (COM_OBL_RC_ACT)"]


def test_offboard_loss_without_sticks_holds_instead_of_a_stick_mode() -> None:
    f = airborne()
    f.set_params(NAV_RCL_ACT=1)  # the stick loss itself: Hold too, said first
    f.sticks = None
    f.run(1)
    f.set_params(COM_OBL_RC_ACT=0)
    offboard_stream_stops(f)
    assert f.commander.mode is Mode.HOLD
    assert f.texts("Offboard setpoints lost") == [
        "Offboard setpoints lost: Hold (COM_OBL_RC_ACT)"]


@pytest.mark.parametrize(("action", "mode", "said"), [
    (2, Mode.LAND, "Manual control lost"),  # Return while landing: only said (PX4 1.15)
    (1, Mode.HOLD, "Manual control lost: Hold (NAV_RCL_ACT)"),
    (3, Mode.LAND, "Manual control lost: Land (NAV_RCL_ACT)")])
def test_sticks_lost_during_land(action: int, mode: Mode, said: str) -> None:
    f = airborne()
    c = f.commander
    f.set_params(NAV_RCL_ACT=action, COM_RCL_EXCEPT=2)  # bit 1 (Hold) does not except Land
    assert c.land() is None
    f.run(0.5)
    f.sticks = None
    f.run(1)
    assert c.mode is mode and c.armed and f.position[2] > 2.0
    assert f.texts("Manual control lost") == [said]


def test_a_return_lost_sticks_keep_returning() -> None:
    f = airborne()
    c = f.commander
    assert c.return_to_launch() is None
    f.run(0.5)
    f.sticks = None
    f.run(1)
    assert c.mode is Mode.RETURN and f.texts("Manual control lost") == ["Manual control lost"]


@pytest.mark.parametrize(("action", "said"), [(6, "flight termination: rotors off"),
                                              (7, "lockdown: disarmed")])
def test_offboard_loss_can_terminate_or_disarm(action: int, said: str) -> None:
    f = airborne()
    f.set_params(COM_OBL_RC_ACT=action)
    offboard_stream_stops(f)
    assert not f.commander.armed
    assert f.texts("Offboard setpoints lost") == [f"Offboard setpoints lost: {said}"]
