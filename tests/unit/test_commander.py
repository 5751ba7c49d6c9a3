"""The commander flying the plant on the shared simulation loop (``sitl.simulate``, no UDP):
modes and mission flights end to end, fast, with the same pieces the two processes use."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.build import build_stack, load_setup
from autopilot.commander.commander import Mode
from autopilot.commander.land_detector import LandedState
from autopilot.mission.files import load_mission
from plant.build import build_plant
from sitl.common.frames import euler_from_quaternion
from sitl.common.scenario import load_scenario
from sitl.simulate import InProcessAutopilot, Simulation
from tests.paths import GROUND_STATION, PLANS

SCENARIO = load_scenario(GROUND_STATION)  # the Table 1 quadrotor on the ground, disarmed


class Flight:
    """The ground-station scenario's plant and flight stack on the shared loop, recording the
    largest tilt, the largest distance from the setpoint in the air and the landed states
    (EXTENDED_SYS_STATE) in the order they appeared."""

    def __init__(self, start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """The vehicle at rest on the ground at ``start`` (paper frame; home is the origin)."""
        scenario = replace(SCENARIO, plant={**SCENARIO.plant,
                                            "initial_state": {"position": list(start)}})
        self.stack = build_stack(load_setup(scenario))
        self.plant = build_plant(scenario)
        self.sim = Simulation(self.plant, InProcessAutopilot(self.stack))
        self.commander = self.stack.commander
        self.max_tilt = 0.0
        self.track_error = 0.0
        self.landed_states: list[LandedState] = []
        self.step()  # the commander has a vehicle state from here on

    @property
    def position(self) -> tuple[float, float, float]:
        """True position of the plant (paper frame)."""
        return self.plant.body.state.position

    def step(self) -> None:
        self.sim.step()
        c, s = self.commander, self.stack.state
        assert s is not None
        self.max_tilt = max(self.max_tilt, abs(s.euler[0]), abs(s.euler[1]))
        if not c.idle and not c.landed:
            self.track_error = max(self.track_error, math.dist(c.setpoint().position, s.position))
        state = c.landed_state
        if not self.landed_states or self.landed_states[-1] is not state:
            self.landed_states.append(state)

    def run(self, seconds: float, until=None) -> bool:
        """Fly ``seconds`` (stopping early once ``until()`` holds: then True)."""
        for _ in range(round(seconds / self.sim.plant.dt_usec * 1e6)):
            self.step()
            if until is not None and until():
                return True
        return until is None


def test_arm_takeoff_hold_land_disarm() -> None:
    f = Flight()
    c = f.commander
    assert c.takeoff() == "not armed"
    assert c.arm() is None and c.armed
    assert c.takeoff(5.0) is None and c.mode is Mode.TAKEOFF
    assert f.run(20, until=lambda: c.mode is Mode.HOLD)
    f.run(3)
    assert f.position[2] == pytest.approx(5.0, abs=0.05)
    assert not c.landed
    assert c.disarm() is not None  # refused in the air
    assert c.land() is None
    assert f.run(30, until=lambda: not c.armed)  # lands and disarms by itself
    assert f.position[2] == 0.0
    texts = [t for _, t in c.events]
    for expected in ("Armed", "Mode Takeoff", "Takeoff detected", "Mode Land",
                     "Landing detected", "Disarmed (landed)"):
        assert expected in texts
    assert f.max_tilt < math.radians(20)
    # In order of first appearance: the last centimetres of a landing flicker between on the
    # ground and landing (idling when landed drops the vehicle, which then counts as flying).
    appeared = list(dict.fromkeys(f.landed_states))
    assert appeared == [LandedState.ON_GROUND, LandedState.TAKEOFF, LandedState.IN_AIR,
                        LandedState.LANDING]
    assert f.landed_states[-1] is LandedState.ON_GROUND


def test_mission_file_flies_every_item_and_lands() -> None:
    mission = load_mission(PLANS / "takeoff_square_land.waypoints")
    f = Flight()
    c = f.commander
    c.mission.replace(mission.items)
    assert c.arm() is None
    assert c.set_mode(Mode.MISSION) is None
    assert f.run(120, until=lambda: not c.armed)
    reached = [t for _, t in c.events if t.startswith("Mission item")]
    assert reached == [f"Mission item {i} reached" for i in range(len(mission.items))]
    # the progress is in the mission store the mission protocol announces from
    assert c.mission.take_reached() == list(range(len(mission.items)))
    assert c.mission.complete and c.start_mission() is not None  # nothing left to fly
    assert f.track_error < 0.3  # m, following the planned path with feed-forward
    assert math.hypot(*f.position[:2]) < 15


def test_offboard_needs_a_stream_and_falls_back_to_hold() -> None:
    f = Flight()
    c = f.commander
    c.arm()
    c.takeoff(3.0)
    f.run(10, until=lambda: c.mode is Mode.HOLD)
    assert c.set_mode(Mode.OFFBOARD) is not None  # no setpoints yet
    c.offboard_setpoint((2.0, -1.0, 3.0), None, math.radians(30))
    assert c.set_mode(Mode.OFFBOARD) is None
    for k in range(8000):  # 8 s of a 20 Hz stream
        if k % 50 == 0:
            c.offboard_setpoint((2.0, -1.0, 3.0), None, math.radians(30))
        f.step()
    assert math.dist(f.position, (2.0, -1.0, 3.0)) < 0.05
    yaw = euler_from_quaternion(f.plant.body.state.attitude)[2]
    assert yaw == pytest.approx(math.radians(30), abs=0.01)
    f.run(2)  # the stream stops
    assert c.mode is Mode.HOLD
    assert any("Offboard setpoints lost" in t for _, t in c.events)
    assert math.dist(f.position, (2.0, -1.0, 3.0)) < 0.2


def test_land_at_the_current_position_moves_the_setpoint_by_zero() -> None:
    """LAND descends straight down from the setpoint it starts at. (Made as a mission item,
    the target used to go through 1e-7 deg latitude/longitude: off that grid, the vehicle
    first flew a leg of a few millimetres, the rounding.)"""
    f = Flight(start=(12.3456789, -9.87654321, 0.0))
    c = f.commander
    c.arm()
    c.takeoff(3.0)
    f.run(15, until=lambda: c.mode is Mode.HOLD)
    f.run(1)
    here = c.setpoint().position
    assert c.land() is None
    moved = 0.0
    for _ in range(30_000):
        f.step()
        moved = max(moved, math.dist(c.setpoint().position[:2], here[:2]))
        if not c.armed:
            break
    assert not c.armed and f.position[2] == 0.0
    assert moved == 0.0



def test_mission_replaced_in_flight_holds_and_start_picks_the_store_current_item() -> None:
    mission = load_mission(PLANS / "takeoff_square_land.waypoints")
    f = Flight()
    c = f.commander
    c.mission.replace(mission.items)
    c.arm()
    c.set_mode(Mode.MISSION)
    assert f.run(30, until=lambda: c.mission.current == 2)  # items 0 and 1 reached
    c.mission.replace(mission.items)  # a ground station uploads again
    assert c.mode is Mode.HOLD and c.mission.current == 0
    assert "Mission changed in flight: holding" in [t for _, t in c.events]
    assert c.mission.set_current(3)  # MISSION_SET_CURRENT
    assert c.start_mission() is None and c.mode is Mode.MISSION
    assert f.run(30, until=lambda: c.mission.current == 4)  # flew on from item 3
