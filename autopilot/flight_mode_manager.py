"""The setpoint layer: which setpoint source the controller follows, sampled once a tick
(DESIGN.md, "Commander, navigator and setpoints").

PX4's flight_mode_manager runs one flight task at a time and publishes its trajectory
setpoint for the position controller; here the task is any ``Trajectory`` (the navigator's
plans, the offboard target follower, a scenario's trajectory file) with the time it started,
since trajectories run in their own time. :meth:`FlightModeManager.setpoint` samples it once
per tick (the land detector and the controller both read it), :meth:`FlightModeManager.prepare`
samples a coming tick's setpoint ahead when the source depends on its time alone, and the
offboard target follower (``autopilot.navigation.reference``) lives here too: a stream of
SET_POSITION_TARGET_LOCAL_NED moves its target, and it is the task while in Offboard. So does
the offboard attitude reference (``autopilot.navigation.attitude_target``): a stream of
SET_ATTITUDE_TARGET sets it, and while it is set, Offboard flies it instead of a task (the
controller's attitude entry, the position loop bypassed). The latest kind of offboard setpoint
is the one flown, as PX4's offboard_control_mode is the latest either kind published.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.estimation.interface import VehicleEstimate
from autopilot.navigation.attitude_target import AttitudeReference, AttitudeTarget
from autopilot.navigation.manual import Sticks
from autopilot.navigation.reference import TargetFollower
from autopilot.navigation.smoothing import Limits
from sitl_common.airframe import VehicleParams
from sitl_common.quaternions import Vector3
from sitl_common.setpoints import Setpoint, Trajectory, hold

RESTART_DISTANCE = 2.0  # m from the setpoint beyond which a new plan starts from the vehicle


@dataclass
class FlightTask:
    """The running setpoint source and when it started (NaN: at the next tick)."""

    trajectory: Trajectory
    start: float  # s; the navigator moves it later to make its plan wait for the vehicle
    landing_from: float | None = None  # trajectory time its final descent to the ground starts


class FlightModeManager:
    """The flight task, its setpoint at the last tick's time, and the offboard follower."""

    def __init__(self, vehicle: VehicleParams) -> None:
        self.vehicle = vehicle  # the flown vehicle: what the Stabilized throttle maps to
        self.task: FlightTask | None = None
        self.t = 0.0  # s, the last tick's time
        self.state: VehicleEstimate | None = None  # the last tick's estimate
        self.offboard: TargetFollower | None = None  # the offboard target follower
        self.last_offboard = -math.inf  # s, when the last offboard setpoint came
        self.attitude: AttitudeReference | None = None  # the offboard attitude reference
        self._sampled: tuple[FlightTask, float, Setpoint] | None = None  # setpoint() of a tick
        # a tick's setpoint sampled before the tick (prepare): task, t, its start, setpoint
        self._ahead: tuple[FlightTask, float, float, Setpoint] | None = None
        # manual control (autopilot.navigation.manual): the last sticks and when they came
        self.sticks: Sticks | None = None
        self.last_sticks = -math.inf  # s

    def update(self, t: float, state: VehicleEstimate) -> None:
        """A new tick at ``t``; a task waiting for its first tick starts now."""
        self.t, self.state = t, state
        if self.task is not None and math.isnan(self.task.start):
            self.task.start = t  # a scenario's trajectory starts at the first step

    def run(self, trajectory: Trajectory, landing_from: float | None = None) -> FlightTask:
        """Follow ``trajectory`` from now."""
        self.task = FlightTask(trajectory, self.t, landing_from)
        return self.task

    def run_from_first_tick(self, trajectory: Trajectory) -> None:
        """Follow ``trajectory`` from the next tick, whatever its time (a scenario's file)."""
        self.task = FlightTask(trajectory, math.nan)

    def stop(self) -> None:
        """No task: the setpoint holds the vehicle where it is."""
        self.task = None

    def finished(self) -> bool:
        """No task, or the task's trajectory has ended."""
        task = self.task
        return task is None or self.t - task.start >= task.trajectory.duration

    def setpoint(self) -> Setpoint:
        """The setpoint at the time of the last ``update``. It is sampled once per tick and
        task (the land detector and the controller both read it every tick)."""
        a = self.task
        if a is None:
            return self._hold_here()
        t = self.t
        if self._sampled is None or self._sampled[0] is not a or self._sampled[1] != t:
            ahead = self._ahead
            if ahead is not None and ahead[0] is a and ahead[1] == t and ahead[2] == a.start:
                self._sampled = (a, t, ahead[3])
            else:
                self._sampled = (a, t, a.trajectory.sample(t - a.start))
        return self._sampled[2]

    def prepare(self, t: float) -> None:
        """Sample the setpoint of a coming tick at ``t`` now, between ticks (the autopilot
        process does it while the plant steps), if the task's ``sample`` depends on its time
        alone (``pure``: a trajectory file's spline): :meth:`setpoint` at that tick takes it
        when the task is still the same from the same start, which makes it the very setpoint
        it would sample, and samples afresh otherwise."""
        a = self.task
        if a is not None and getattr(a.trajectory, "pure", False):
            self._ahead = (a, t, a.start, a.trajectory.sample(t - a.start))

    def start(self, landed: bool) -> Setpoint:
        """Where a new plan starts: the setpoint being flown (its position, velocity,
        acceleration and yaw rate) while flying close to it; else the vehicle's own motion."""
        s = self.state
        assert s is not None
        if landed:
            return hold(s.position, s.euler[2])
        if self.task is not None:
            sp = self.setpoint()
            if math.dist(sp.position, s.position) <= RESTART_DISTANCE:
                return sp
        return Setpoint(s.position, s.velocity, (0.0, 0.0, 0.0), s.euler[2], 0.0)

    def _hold_here(self) -> Setpoint:
        s = self.state
        if s is None:
            return Setpoint((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
        return hold(s.position, s.euler[2])

    # --- offboard ---------------------------------------------------------------------------

    def offboard_setpoint(self, position: Vector3 | None, velocity: Vector3 | None,
                          yaw: float | None, *, flying: bool, landed: bool,
                          limits: Limits) -> None:
        """A new offboard target (paper frame; None = unchanged). ``flying``: in Offboard now,
        so the follower keeps following; otherwise a fresh one waits from where a plan would
        start. With a position, a velocity is the target's own (feed-forward); without, the
        target."""
        self.last_offboard = self.t
        self.attitude = None  # a position target takes over from an attitude one
        f = self.offboard
        if f is None or not flying:
            f = self.offboard = TargetFollower(self.start(landed), limits)
        if position is None and velocity is None:
            position = f.target if f.target is not None else self.setpoint().position
        f.set_target(position, f.target_yaw if yaw is None else yaw, velocity or (0.0, 0.0, 0.0))
        if flying and (self.task is None or self.task.trajectory is not f):
            self.run(f)

    def follow_offboard(self, start: Setpoint, limits: Limits) -> None:
        """Entering Offboard: the streamed target, followed from ``start``."""
        old = self.offboard
        self.offboard = TargetFollower(start, limits)
        if old is not None:
            self.offboard.follow_as(old)
        self.run(self.offboard)

    def attitude_target(self, target: AttitudeTarget, *, flying: bool) -> None:
        """A new offboard attitude target; ``flying``: in Offboard now, so it is flown from
        this tick instead of the task (the position follower starts afresh if positions come
        again)."""
        self.last_offboard = self.t
        if self.attitude is None:
            self.attitude = AttitudeReference(target)
        else:
            self.attitude.retarget(target)
        self.offboard = None
        if flying:
            self.stop()

    # --- manual control ---------------------------------------------------------------------

    def manual_input(self, sticks: Sticks) -> None:
        """A MANUAL_CONTROL's sticks, for the manual task (and the commander's loss check)."""
        self.sticks, self.last_sticks = sticks, self.t
