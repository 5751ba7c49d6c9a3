"""The setpoint layer (``autopilot.flight_mode_manager``) and the navigator
(``autopilot.navigation.navigator``) on their own, without a flight: a setpoint sampled ahead
is the one the tick would sample, and a plan reports its end only once the vehicle is there."""

from __future__ import annotations

import numpy as np

from autopilot.commander.events import EventQueue
from autopilot.commander.interface import Mode
from autopilot.estimation.interface import VehicleEstimate
from autopilot.flight_mode_manager import FlightModeManager
from autopilot.navigation.navigator import Navigator
from autopilot.navigation.trajectory import SampledTrajectory
from autopilot.settings import FlightSettings
from sitl_common.airframe import load_vehicle
from sitl_common.frames import Home
from sitl_common.quaternions import Vector3
from sitl_common.setpoints import Setpoint
from tests.paths import VEHICLE


def _at(position: Vector3, yaw: float = 0.0) -> VehicleEstimate:
    return VehicleEstimate(0, position, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, yaw),
                           (0.0, 0.0, 0.0))


def _line() -> SampledTrajectory:
    t = np.linspace(0.0, 10.0, 11)
    return SampledTrajectory(t, np.column_stack([t, 0.5 * t, 1.0 + 0.1 * t, 0.0 * t]))


class Counted:
    """A pure trajectory that counts its samples."""

    pure = True

    def __init__(self, inner: SampledTrajectory) -> None:
        self.inner, self.samples = inner, 0
        self.duration = inner.duration

    def sample(self, t: float) -> Setpoint:
        self.samples += 1
        return self.inner.sample(t)


def test_a_setpoint_prepared_ahead_is_the_one_the_tick_takes() -> None:
    fmm, line = FlightModeManager(load_vehicle(VEHICLE)), _line()
    counted = Counted(line)
    fmm.run_from_first_tick(counted)
    fmm.update(2.0, _at((0.0, 0.0, 0.0)))  # the task starts at its first tick
    fmm.prepare(2.5)
    assert counted.samples == 1
    fmm.update(2.5, _at((0.0, 0.0, 0.0)))
    assert fmm.setpoint() == line.sample(0.5)
    assert fmm.setpoint() == line.sample(0.5) and counted.samples == 1  # taken, once a tick
    fmm.prepare(3.0)  # the old task's sample(1.0)
    fmm.run(_line())  # a new task between prepare and the tick (from t = 2.5): sampled afresh
    fmm.update(3.0, _at((0.0, 0.0, 0.0)))
    assert fmm.setpoint() == line.sample(0.5) != line.sample(1.0)


def test_without_a_task_the_setpoint_holds_the_vehicle_where_it_is() -> None:
    fmm = FlightModeManager(load_vehicle(VEHICLE))
    fmm.run(_line())
    fmm.stop()
    fmm.update(1.0, _at((3.0, -2.0, 4.0), yaw=0.5))
    sp = fmm.setpoint()
    assert (sp.position, sp.velocity, sp.yaw) == ((3.0, -2.0, 4.0), (0.0, 0.0, 0.0), 0.5)
    assert fmm.finished()


def test_a_takeoff_ends_in_hold_once_the_vehicle_is_up_and_not_before() -> None:
    fmm, settings = FlightModeManager(load_vehicle(VEHICLE)), FlightSettings()
    nav = Navigator(settings, Home(), EventQueue(), fmm)
    ground = _at((0.0, 0.0, 0.0))
    fmm.update(0.0, ground)
    nav.takeoff(3.0, fmm.start(landed=True))
    task = fmm.task
    assert task is not None
    end = task.trajectory.duration + 0.1
    fmm.update(end, ground)
    assert nav.update(end, ground, Mode.TAKEOFF) is None  # still on the ground: the plan waits
    assert task.start > 0.0
    top = task.trajectory.sample(task.trajectory.duration).position
    assert abs(top[2] - 3.0) < 1e-9
    later = task.start + task.trajectory.duration + 0.1
    fmm.update(later, _at(top))
    assert nav.update(later, _at(top), Mode.TAKEOFF) is Mode.HOLD
    assert nav.update(later, _at(top), Mode.TAKEOFF) is None  # said once
    fmm.follow_offboard(fmm.start(landed=False), settings.limits)  # a task it did not plan
    assert nav.update(later + 1.0, _at(top), Mode.OFFBOARD) is None
