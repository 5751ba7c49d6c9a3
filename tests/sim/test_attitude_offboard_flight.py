"""Offboard attitude on the shared simulation loop (the Table 1 quadrotor hovering at 10 m): the
HSMO's attitude loop (Eq. 16-25) takes a roll target, the geofence still ends the flight's
climb as in any mode (PX4's geofence acts in Offboard too), and any SET_ATTITUDE_TARGET at all
goes through the door without a handler raising or anything non-finite reaching the rotors."""

from __future__ import annotations

import copy
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from autopilot.commander.interface import Mode
from autopilot.navigation.attitude_target import AttitudeTarget
from sitl_common.quaternions import euler_from_quaternion, quaternion_from_euler
from tests.sim.test_commander import Flight
from tests.sim.test_gcs_commands import Station, texts
from tests.sim.test_gcs_fuzz import FUZZ, floats

STREAM = 0.05  # s of simulated time between two targets (a 20 Hz client, as MAVSDK's)


def hovering_with(**params: float) -> Flight:
    """Hovering 10 m above home in Hold with ``params`` set first (a copy of the shared
    fixture would hand its PARAM_SETs to the original's stack)."""
    f = Flight()
    f.set_params(**params)
    c = f.commander
    assert c.arm() is None and c.takeoff(10.0) is None
    assert f.run(20, until=lambda: c.mode is Mode.HOLD)
    f.run(1)
    return f


def hover_thrust(f: Flight) -> float:
    return f.stack.model.hover_thrust


def fly_targets(f: Flight, target: AttitudeTarget, seconds: float) -> list[float]:
    """Stream ``target`` for ``seconds``; the true roll [deg] after each stream period."""
    rolls = []
    for _ in range(round(seconds / STREAM)):
        assert f.commander.offboard_attitude(target) is None
        f.run(STREAM)
        rolls.append(math.degrees(euler_from_quaternion(f.plant.body.state.attitude)[0]))
    return rolls


@pytest.mark.parametrize("composite", [True, False], ids=["composite", "traditional"])
def test_the_hsmo_attitude_loop_flies_a_roll_target(composite: bool) -> None:
    f = hovering_with(CTRL_COMPOSITE=int(composite))
    assert f.stack.controller.name == ("composite" if composite else "traditional")
    level = AttitudeTarget(quaternion_from_euler(0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                           hover_thrust(f))
    fly_targets(f, level, 0.2)
    assert f.commander.set_mode(Mode.OFFBOARD) is None
    roll = math.radians(20.0)
    target = AttitudeTarget(quaternion_from_euler(roll, 0.0, 0.0), (0.0, 0.0, 0.0),
                            hover_thrust(f) / math.cos(roll))
    rolls = fly_targets(f, target, 4.0)
    reached = next(k for k, r in enumerate(rolls) if abs(r - 20.0) < 2.0) * STREAM
    assert reached < 3.5, rolls  # Eq. 22's sliding surface: (e / c)^(m/n) rad/s on it
    assert all(abs(r - 20.0) < 2.0 for r in rolls[-20:]), rolls  # held
    assert max(rolls) < 22.0, rolls  # no overshoot past the target


def test_the_geofence_ends_an_attitude_offboard_climb() -> None:
    f = hovering_with(GF_MAX_VER_DIST=15.0, GF_ACTION=2)  # Hold
    climb = AttitudeTarget((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.5 * hover_thrust(f))
    fly_targets(f, climb, 0.2)
    assert f.commander.set_mode(Mode.OFFBOARD) is None
    for _ in range(100):
        fly_targets(f, climb, STREAM)
        if f.commander.mode is not Mode.OFFBOARD:
            break
    assert f.commander.mode is Mode.HOLD and f.commander.attitude_setpoint() is None
    assert f.run(10.0, until=lambda: abs(f.plant.body.state.velocity[2]) < 0.1)
    assert f.position[2] < 25.0  # braked: the climb stopped a few metres above the fence


@FUZZ
@given(mask=st.one_of(st.sampled_from([0b0000_0111, 0b1000_0000, 0b1000_0100, 0, 0b0100_0111,
                                       0xFF]), st.integers(0, 255)),
       values=st.lists(floats, min_size=8, max_size=8))
def test_fuzz_attitude_targets(hovering: Flight, mask: int,
                               values: list[float]) -> None:
    """Any SET_ATTITUDE_TARGET, then Offboard: nothing raises, an accepted target is finite
    with a unit quaternion and a thrust within 0..1, and the vehicle's state stays finite."""
    f = copy.deepcopy(hovering)
    s = Station(f)
    try:
        msg = M.MAVLink_set_attitude_target_message(0, 1, 1, mask, values[:4], *values[4:7],
                                                    values[7])
        s.handler.handle_attitude_target(s.wire(msg), s.peer, f.commander.t)
        said = texts(s.replies())
        f.commander.set_mode(Mode.OFFBOARD)
        reference = f.commander.setpoints.attitude
        if reference is not None:
            assert not said or "clamped" in said[0], said
            sp = f.commander.attitude_setpoint()
            assert sp is not None and 0.0 <= sp.thrust <= 1.0
            assert all(math.isfinite(v) for v in (*sp.attitude, *sp.body_rates))
            assert abs(math.fsum(c * c for c in sp.attitude) - 1.0) < 1e-9
        else:
            assert said, "refused without a reason"
        f.run(0.02)
        body = f.plant.body.state
        assert all(math.isfinite(v) for v in (*body.position, *body.attitude, *body.angular_rate))
    finally:
        s.close()
