"""The in-process flight the commander tests share: the ground-station scenario's plant and
flight stack on the shared simulation loop (``sitl.simulate``, no UDP), parameters set through
the same parameter table a ground station's PARAM_SET goes through, and mission items made
at positions in the paper frame."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from autopilot.build import build_stack, load_setup
from autopilot.commander.land_detector import LandedState
from autopilot.gcs.params.table import ParameterTable
from autopilot.mission.items import MissionItem
from autopilot.navigation.manual import Sticks
from autopilot.settings import FlightSettings
from plant.build import build_plant
from sitl.simulate import InProcessAutopilot, Simulation
from sitl_common.quaternions import Vector3
from sitl_common.scenario import load_scenario
from tests.paths import GROUND_STATION

SCENARIO = load_scenario(GROUND_STATION)  # the Table 1 quadrotor on the ground, disarmed
HOME = SCENARIO.home
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
NAN = math.nan


class Flight:
    """The ground-station scenario's plant and flight stack on the shared loop, recording the
    largest tilt, the largest distance from the setpoint in the air, the path (every 10 ms)
    and the landed states (EXTENDED_SYS_STATE) in the order they appeared."""

    def __init__(self, start: Vector3 = (0.0, 0.0, 0.0), disturbance: dict | None = None,
                 vehicle: Path | None = None) -> None:
        """The vehicle at rest on the ground at ``start`` (paper frame; home is the origin),
        under ``disturbance`` (a ``[plant.disturbance]`` table; default none); ``vehicle`` is
        a vehicle file for both the plant and the autopilot's model (default the scenario's)."""
        plant_cfg = {**SCENARIO.plant, "initial_state": {"position": list(start)}}
        if disturbance is not None:
            plant_cfg["disturbance"] = disturbance
        scenario = replace(SCENARIO, plant=plant_cfg,
                           vehicle_path=vehicle or SCENARIO.vehicle_path)
        self.setup = load_setup(scenario)
        self.stack = build_stack(self.setup)
        self.plant = build_plant(scenario)
        self.sim = Simulation(self.plant, InProcessAutopilot(self.stack))
        self.commander = self.stack.commander
        self.params = ParameterTable(self.setup.gains, self.commander.settings)
        # a bound method, not a lambda: a deep copy of the flight (the tests' fixtures) then
        # configures the copy's stack, not the original's
        self.params.on_change.append(self._configure)
        self.max_tilt = 0.0
        self.track_error = 0.0
        self.landed_states: list[LandedState] = []
        self.path: list[Vector3] = []
        self.steps = 0
        self.sticks: Sticks | None = None  # sent as MANUAL_CONTROL every step (None: none)
        self.step()  # the commander has a vehicle state from here on

    def _configure(self, gains: object, settings: FlightSettings, composite: bool) -> None:
        self.stack.configure(gains, settings, composite=composite)

    @property
    def position(self) -> Vector3:
        """True position of the plant (paper frame)."""
        return self.plant.body.state.position

    def speed(self) -> float:
        return math.sqrt(sum(v * v for v in self.plant.body.state.velocity))

    def set_params(self, **values: float) -> None:
        """Set parameters as PARAM_SET does (all at once); fails on a refusal."""
        reason = self.params.set_many(values)
        assert reason is None, reason

    def step(self) -> None:
        if self.sticks is not None:
            self.commander.manual_control(self.sticks)
        self.sim.step()
        self.steps += 1
        c, s = self.commander, self.stack.state
        assert s is not None
        self.max_tilt = max(self.max_tilt, math.acos(math.cos(s.euler[0]) * math.cos(s.euler[1])))
        if not c.idle and not c.landed:
            setpoint = c.setpoints.setpoint()
            self.track_error = max(self.track_error, math.dist(setpoint.position, s.position))
        state = c.landed_state
        if not self.landed_states or self.landed_states[-1] is not state:
            self.landed_states.append(state)
        if self.steps % 10 == 0:
            self.path.append(self.position)

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Fly ``seconds`` (stopping early once ``until()`` holds: then True)."""
        for _ in range(round(seconds / self.sim.plant.dt_usec * 1e6)):
            self.step()
            if until is not None and until():
                return True
        return until is None

    def texts(self, prefix: str = "") -> list[str]:
        """The events (STATUSTEXT) so far that start with ``prefix``."""
        return [t for _, t in self.commander.events if t.startswith(prefix)]


def item(seq: int, command: int, at: Vector3 | None = None, *params: float,
         frame: int = REL) -> MissionItem:
    """A mission item at the paper-frame position ``at`` (None: no position, in
    MAV_FRAME_MISSION), with param1.. ``params`` (the rest 0, param4 NaN)."""
    p = [*params, *[0.0] * (4 - len(params))]
    if len(params) < 4:
        p[3] = NAN
    if at is None:
        return MissionItem.from_params(seq, mavlink.MAV_FRAME_MISSION, command,
                                       (*p, 0.0, 0.0, 0.0))
    lat, lon, _ = HOME.to_geodetic(at)
    return MissionItem.from_params(seq, frame, command, (*p, float(lat), float(lon), at[2]))


def takeoff(seq: int, altitude: float) -> MissionItem:
    return item(seq, mavlink.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, altitude))


def waypoint(seq: int, at: Vector3, hold: float = 0.0) -> MissionItem:
    return item(seq, mavlink.MAV_CMD_NAV_WAYPOINT, at, hold)


def land(seq: int, at: Vector3) -> MissionItem:
    return item(seq, mavlink.MAV_CMD_NAV_LAND, (at[0], at[1], 0.0))
