"""The commander, controller and plant physics in one process (no UDP): modes and mission
flights end to end, fast, with the same pieces the two processes use."""

from __future__ import annotations

import math

import pytest

from autopilot.commander.commander import Commander, Mode
from autopilot.control.gains import load_gains
from autopilot.control.hsmo_controller import HsmoController
from autopilot.estimation.interface import VehicleEstimate
from autopilot.mission.files import load_mission
from autopilot.settings import FlightSettings
from plant.rigid_body import RigidBody, RigidBodyState, Wrench
from sitl.common.airframe import load_vehicle, rotor_wrench
from sitl.common.frames import Home, euler_from_quaternion
from tests.paths import ROOT, TUNED_GAINS

VEHICLE = load_vehicle(ROOT / "missions" / "vehicles" / "zhao2020_table1.toml")
HOME = Home()


class InProcessFlight:
    """Plant physics + commander + controller at 1 kHz, stepped by hand."""

    def __init__(self) -> None:
        self.body = RigidBody(VEHICLE, RigidBodyState.from_euler((0, 0, 0), (0, 0, 0),
                                                                 (0, 0, 0), (0, 0, 0)))
        self.controller = HsmoController(VEHICLE, load_gains(TUNED_GAINS))
        self.commander = Commander(FlightSettings(), HOME)
        self.t = 0.0
        self.k = 0
        self.max_tilt = 0.0
        self.track_error = 0.0
        self.step()

    def state(self) -> VehicleEstimate:
        s = self.body.state
        return VehicleEstimate(self.k * 1000, s.position, s.velocity, s.attitude,
                               euler_from_quaternion(s.attitude), s.angular_rate)

    def step(self) -> None:
        est = self.state()
        c = self.commander
        c.update(self.t, est)
        if c.idle:
            self.controller.reset()
            omega = (0.1 * VEHICLE.max_rotor_speed if c.armed else 0.0,) * 4
        else:
            sp = c.setpoint()
            omega = self.controller.update(self.t, est, sp).rotor_speeds
            if not c.landed:
                err = math.dist(sp.position, est.position)
                self.track_error = max(self.track_error, err)
        lift, tx, ty, tz = rotor_wrench(VEHICLE, omega)
        w = Wrench(lift, (tx, ty, tz), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.body.step(1e-3, (w, w, w))
        self.max_tilt = max(self.max_tilt, abs(est.euler[0]), abs(est.euler[1]))
        self.k += 1
        self.t = self.k * 1e-3

    def run(self, seconds: float, until=None) -> bool:
        for _ in range(int(seconds * 1000)):
            self.step()
            if until is not None and until():
                return True
        return until is None


def test_arm_takeoff_hold_land_disarm() -> None:
    f = InProcessFlight()
    c = f.commander
    assert c.takeoff() == "not armed"
    assert c.arm() is None and c.armed
    assert c.takeoff(5.0) is None and c.mode is Mode.TAKEOFF
    assert f.run(20, until=lambda: c.mode is Mode.HOLD)
    f.run(3)
    assert f.body.state.position[2] == pytest.approx(5.0, abs=0.05)
    assert not c.landed
    assert c.disarm() is not None  # refused in the air
    assert c.land() is None
    assert f.run(30, until=lambda: not c.armed)  # lands and disarms by itself
    assert f.body.state.position[2] == 0.0
    texts = [t for _, t in c.events]
    for expected in ("Armed", "Mode Takeoff", "Takeoff detected", "Mode Land",
                     "Landing detected", "Disarmed (landed)"):
        assert expected in texts
    assert f.max_tilt < math.radians(20)


def test_mission_file_flies_every_item_and_lands() -> None:
    mission = load_mission(ROOT / "missions" / "plans" / "takeoff_square_land.waypoints")
    f = InProcessFlight()
    c = f.commander
    c.set_mission(mission.items)
    assert c.arm() is None
    assert c.set_mode(Mode.MISSION) is None
    assert f.run(120, until=lambda: not c.armed)
    reached = [t for _, t in c.events if t.startswith("Mission item")]
    assert reached == [f"Mission item {i} reached" for i in range(len(mission.items))]
    assert f.track_error < 0.3  # m, following the planned path with feed-forward
    assert math.hypot(*f.body.state.position[:2]) < 15


def test_offboard_needs_a_stream_and_falls_back_to_hold() -> None:
    f = InProcessFlight()
    c = f.commander
    c.arm()
    c.takeoff(3.0)
    f.run(10, until=lambda: c.mode is Mode.HOLD)
    assert c.set_mode(Mode.OFFBOARD) is not None  # no setpoints yet
    c.offboard_setpoint((2.0, -1.0, 3.0), None, math.radians(30))
    assert c.set_mode(Mode.OFFBOARD) is None
    for _ in range(8000):  # 8 s of a 20 Hz stream
        if f.k % 50 == 0:
            c.offboard_setpoint((2.0, -1.0, 3.0), None, math.radians(30))
        f.step()
    p = f.body.state.position
    assert math.dist(p, (2.0, -1.0, 3.0)) < 0.05
    assert euler_from_quaternion(f.body.state.attitude)[2] == pytest.approx(math.radians(30),
                                                                            abs=0.01)
    f.run(2)  # the stream stops
    assert c.mode is Mode.HOLD
    assert any("Offboard setpoints lost" in t for _, t in c.events)
    assert math.dist(f.body.state.position, (2.0, -1.0, 3.0)) < 0.2
