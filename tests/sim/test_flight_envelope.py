"""The flight envelope on the shared simulation loop: no command flips the vehicle.

Every change of target while the vehicle cruises at MPC_XY_CRUISE (5 m/s) on a mission leg (a
pause, Hold, Position, Return, Land, a goto, a new current item, the mission cleared) and an
offboard step of 7 m are flown within the tilt limit, from where the vehicle is, and reach
their target. Before the envelope each of these tilted the vehicle by 174-179 deg.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest

from autopilot.commander.commander import Commander, Mode
from autopilot.navigation.manual import CENTRED
from tests.sim.inprocess import Flight, takeoff, waypoint

CRUISE = 5.0  # m/s, FlightSettings' MPC_XY_CRUISE
LEG = [takeoff(0, 10.0), waypoint(1, (80.0, 0.0, 10.0)), waypoint(2, (80.0, 60.0, 10.0)),
       waypoint(3, (0.0, 60.0, 10.0))]


def cruising() -> Flight:
    """A flight on the 80 m leg north at 10 m, at cruise speed."""
    f = Flight()
    f.sticks = CENTRED  # a joystick at rest all along (Position needs one; nothing else reads it)
    c = f.commander
    c.mission.replace(LEG)
    assert c.arm() is None and c.set_mode(Mode.MISSION) is None
    assert f.run(60, until=lambda: f.speed() > CRUISE - 0.01)
    assert c.mission.current == 1 and f.position[0] < 40  # well inside the leg
    f.max_tilt = 0.0
    return f


def at_rest(f: Flight) -> bool:
    setpoint = f.commander.setpoints.setpoint()
    return f.speed() < 0.05 and math.dist(f.position, setpoint.position) < 0.05


COMMANDS: dict[str, Callable[[Commander], str | None]] = {
    "pause": lambda c: c.reposition(None, None),  # what QGC's pause asks for
    "hold": lambda c: c.set_mode(Mode.HOLD),
    "position": lambda c: c.set_mode(Mode.POSITION),  # centred sticks (cruising() sends them)
    "goto": lambda c: c.reposition((0.0, 40.0, 10.0), None),  # back and to the side
    "return": lambda c: c.return_to_launch(),
    "land": lambda c: c.land(),
    "set current": lambda c: None if c.mission.set_current(3) else "refused",
    "mission cleared": lambda c: c.mission.replace(()),  # type: ignore[func-returns-value]
}


@pytest.mark.parametrize("name", COMMANDS)
def test_a_command_at_cruise_speed_stays_within_the_tilt_limit(name: str) -> None:
    f = cruising()
    c = f.commander
    assert COMMANDS[name](c) is None
    # the setpoint does not jump: it goes on from where it was, at the speed it had
    before = c.setpoints.setpoint()
    f.step()
    assert math.dist(before.position, c.setpoints.setpoint().position) < 0.01
    assert math.dist(before.velocity, c.setpoints.setpoint().velocity) < 0.01
    done = {
        "return": lambda: not c.armed,
        "land": lambda: not c.armed,
        "set current": lambda: c.mission.current == 4 or c.mission.complete,
        "goto": lambda: at_rest(f) and math.dist(f.position, (0.0, 40.0, 10.0)) < 0.05,
    }.get(name, lambda: at_rest(f))
    assert f.run(120, until=done), name
    # 3 m/s^2 of braking tilts by atan(3 / 9.81) = 17 deg; the controller adds a little
    assert f.max_tilt < math.radians(22), math.degrees(f.max_tilt)
    assert math.radians(22) < c.settings.tilt_max  # well inside MPC_TILTMAX_AIR
    if name in ("return", "land"):
        assert f.position[2] < 0.01
    if name == "set current":
        reached = [t for _, t in c.events if t.startswith("Mission item")]
        assert reached == ["Mission item 0 reached", "Mission item 3 reached"]  # not 1 or 2


def test_set_current_flies_to_the_new_item_from_where_the_vehicle_is() -> None:
    f = cruising()
    c = f.commander
    north = f.position[0]
    assert c.mission.set_current(3)  # as MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT do
    assert f.run(60, until=lambda: c.mission.complete)
    assert math.dist(f.position, (0.0, 60.0, 10.0)) < 0.5  # at item 3
    # it braked (6 m at 5 m/s) and turned there: it never went on towards item 1 at x = 80
    assert max(p[0] for p in f.path) < north + 7.0


def test_an_offboard_step_of_7_m_stays_within_the_tilt_limit() -> None:
    f = Flight()
    c = f.commander
    c.arm()
    c.takeoff(5.0)
    assert f.run(20, until=lambda: c.mode is Mode.HOLD)
    c.offboard_setpoint((0.0, 0.0, 5.0), None, 0.0)
    assert c.set_mode(Mode.OFFBOARD) is None
    f.max_tilt = 0.0
    for k in range(12_000):  # 12 s of a 20 Hz stream of the target 7 m north
        if k % 50 == 0:
            c.offboard_setpoint((7.0, 0.0, 5.0), None, 0.0)
        f.step()
    assert math.dist(f.position, (7.0, 0.0, 5.0)) < 0.02
    assert f.max_tilt < math.radians(20), math.degrees(f.max_tilt)


def test_the_tilt_limit_is_a_parameter_every_controller_keeps() -> None:
    """MPC_TILTMAX_AIR at 20 deg: a braking that wants 17 deg plus the controller's margin
    is held to 20 deg by the attitude reference, and the vehicle still stops."""
    f = cruising()
    c = f.commander
    f.set_params(MPC_TILTMAX_AIR=20.0)
    assert f.stack.controller.tilt_max == math.radians(20.0)
    assert c.set_mode(Mode.HOLD) is None
    assert f.run(60, until=lambda: at_rest(f))
    assert f.max_tilt < math.radians(20.5)
