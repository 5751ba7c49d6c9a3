"""The navigator: what the automatic modes fly (DESIGN.md, "Commander, navigator and
setpoints").

As PX4's navigator runs one navigator mode at a time (Mission, Loiter, Takeoff, Land, RTL) for
the navigation state the commander chose, this one plans the trajectory of the mode the
commander activates: takeoff, hold (loiter), land, return (to the closest of home and the rally
points), the mission from its current item, and a reposition. Each plan starts from where the
setpoint layer says a new plan starts (``FlightModeManager.start``) and keeps the flight
envelope (``autopilot.navigation.planner``); the navigator hands it to the setpoint layer as
its flight task.

It keeps the mission's progress: a mission item counts as reached when the plan gets there and
the vehicle is within NAV_ACC_RAD horizontally and NAV_MC_ALT_RAD vertically of it; until then
the plan waits there, as PX4 waits for the vehicle. The mission and its current item live in
the ``MissionStore`` (``autopilot.mission.store``) the navigator shares with the MAVLink
mission protocol. When a plan ends, :meth:`Navigator.update` says which mode comes next (PX4's
navigator publishes mode_completed, and the commander switches).

Orbit (MAV_CMD_DO_ORBIT) is one: :meth:`Navigator.orbit` flies an
``autopilot.navigation.orbit.OrbitTrajectory``. Follow Me is another: :meth:`Navigator.follow`
flies an ``autopilot.navigation.follow.FollowTrajectory`` after the target that FOLLOW_TARGET
messages update (``Navigator.follow_target``). Modes to come go here: a method that plans its
targets, or any ``Trajectory``, from ``start`` and runs it with :meth:`Navigator.fly`, and a
``Mode`` the commander activates it for (``Commander._activate``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from autopilot.commander.events import EventQueue, Severity
from autopilot.commander.interface import Mode
from autopilot.commander.land_detector import GROUND_HEIGHT
from autopilot.estimation.interface import VehicleEstimate
from autopilot.flight_mode_manager import FlightModeManager, FlightTask
from autopilot.mission.items import validate_mission
from autopilot.mission.store import RALLY, MissionStore
from autopilot.mission.targets import flight_order
from autopilot.navigation.follow import FollowTrajectory, TargetEstimate
from autopilot.navigation.orbit import OrbitShape, OrbitTrajectory
from autopilot.navigation.planner import WaypointTrajectory, plan_trajectory
from autopilot.navigation.targets import Action, Land, NavTarget, Return, Takeoff, Waypoint
from autopilot.settings import FlightSettings
from sitl_common.frames import Home
from sitl_common.quaternions import Vector3
from sitl_common.setpoints import Setpoint, Trajectory


@dataclass
class _Visit:
    """A target of a plan: when the plan is done with it, the mission item it flies (-1 for
    the navigator's own), what it reports and which item becomes current after it."""

    time: float  # s of trajectory time
    seq: int
    target: NavTarget
    next_seq: int  # the item current after this one (past the last: the mission is complete)


@dataclass
class _Plan:
    """A flight task the navigator planned: what it still reaches and what comes after it."""

    task: FlightTask
    then: Mode | None = None  # mode to switch to when the trajectory ends
    visits: list[_Visit] = field(default_factory=list)  # still to be reached, in order
    resume: int | None = None  # a mission planned in parts: the item its next part starts at


class Navigator:
    """Plans the automatic modes and follows the mission's progress."""

    def __init__(self, settings: FlightSettings, home: Home, events: EventQueue,
                 setpoints: FlightModeManager) -> None:
        self.settings = settings  # set by the commander, which owns them
        self.home = home
        self.events = events
        self.setpoints = setpoints
        self.mission = MissionStore()  # shared with the mission protocol (autopilot.gcs)
        self._plan: _Plan | None = None
        self.follow_target = TargetEstimate()  # FOLLOW_TARGET's target (Follow Me)

    # --- per tick ---------------------------------------------------------------------------

    def following(self, task: object) -> bool:
        """``task`` is a plan of this navigator's, whose progress :meth:`update` follows (a
        scenario's trajectory file is not: nothing is reported on it)."""
        return self._plan is not None and self._plan.task is task

    def update(self, t: float, state: VehicleEstimate, mode: Mode) -> Mode | None:
        """Report what the plan has reached by now, once the vehicle is there too (the plan
        waits for it). At the end: the mode to go on in (Mission again for the next part of a
        long mission), else None."""
        plan = self._plan
        if plan is None or plan.task is not self.setpoints.task:
            return None
        task = plan.task
        while plan.visits and plan.visits[0].time <= t - task.start:
            visit = plan.visits[0]
            if not self._vehicle_at(state, task.trajectory.sample(visit.time)):
                task.start = t - visit.time  # hold the plan where it is until the vehicle arrives
                return None
            plan.visits.pop(0)
            self._reached(visit)
        if t - task.start > task.trajectory.duration:
            if mode is Mode.MISSION and plan.resume is not None:
                return Mode.MISSION  # the next part of a long mission
            if plan.then is not None:
                nxt, plan.then = plan.then, None
                if mode is Mode.MISSION:
                    self.events.info("Mission finished")
                return nxt
        return None

    def _vehicle_at(self, s: VehicleEstimate, sp: Setpoint) -> bool:
        """The vehicle is within the acceptance radii (NAV_ACC_RAD, NAV_MC_ALT_RAD) of ``sp``."""
        return (math.hypot(s.position[0] - sp.position[0], s.position[1] - sp.position[1])
                <= self.settings.acceptance_radius
                and abs(s.position[2] - sp.position[2]) <= self.settings.altitude_radius)

    def _reached(self, visit: _Visit) -> None:
        """A target of the plan is done: report its item and what it does."""
        target = visit.target
        if isinstance(target, Action):
            if target.jump_to is not None:
                self.mission.jump_taken(visit.seq)
            self.events.info(target.text)
        if visit.seq < 0:  # a target the navigator added itself (e.g. an automatic takeoff)
            return
        self.mission.item_reached(visit.seq, visit.next_seq)
        self.events.info(f"Mission item {visit.seq} reached")

    # --- the modes (each plans from ``start``, where the setpoint layer starts a plan) -------

    def loiter(self, start: Setpoint) -> None:
        """Hold: brake to rest and stay."""
        self.fly(self._plan_through([], start))

    def takeoff(self, altitude: float | None, start: Setpoint) -> None:
        """Climb straight up to ``altitude`` (None: MIS_TAKEOFF_ALT), then Hold."""
        alt = altitude if altitude is not None else self.settings.takeoff_altitude
        self._fly([Takeoff(alt)], start, then=Mode.HOLD)

    def land(self, start: Setpoint) -> None:
        self._fly([Land()], start)

    def return_to_launch(self, start: Setpoint) -> None:
        """Return to the closest of home and the rally points, and land there."""
        self._fly([Return()], start)

    def reposition(self, position: Vector3 | None, yaw: float | None, start: Setpoint) -> None:
        """Fly to ``position`` and hold there (DO_REPOSITION); None: stop and hold where the
        vehicle comes to rest (a pause)."""
        targets: list[NavTarget] = [] if position is None else [Waypoint(position, yaw)]
        self.fly(self._plan_through(targets, start), then=Mode.HOLD)

    def orbit(self, shape: OrbitShape, start: Setpoint) -> None:
        """Fly to the circle of ``shape`` and round it until another mode comes (Orbit)."""
        self.fly(OrbitTrajectory(shape, start, self.settings))

    def orbiting(self) -> OrbitShape | None:
        """The orbit the running task flies (None: it flies none)."""
        plan, task = self._plan, self.setpoints.task
        if plan is None or plan.task is not task or task is None:
            return None
        trajectory = task.trajectory
        return trajectory.shape if isinstance(trajectory, OrbitTrajectory) else None

    def follow(self, start: Setpoint) -> None:
        """Follow the FOLLOW_TARGET target until another mode comes (Follow Me): a fresh
        target estimate, as PX4 starts its target estimator with the flight task."""
        self.follow_target = TargetEstimate()
        self.fly(FollowTrajectory(self.follow_target, start, self.setpoints.t,
                                  lambda: self.settings, self.events))

    def start_mission(self, start: Setpoint, landed: bool) -> bool:
        """The mission from its current item; False (said as an error) if it cannot be
        flown. From the ground, PX4 climbs first if it does not start with a takeoff: to the
        higher of MIS_TAKEOFF_ALT and the first item's altitude."""
        try:
            order = flight_order(self.mission.items(), self.mission.next_seq,
                                 self.mission.jumps_taken, self.home)
        except ValueError as exc:
            self.events.report(Severity.ERROR, f"Mission not flyable: {exc}")
            return False
        targets = order.targets
        first = targets[0] if targets else None
        if landed and not isinstance(first, Takeoff):
            first_alt = first.position[2] if isinstance(first, Waypoint) else 0.0
            targets.insert(0, Takeoff(max(self.settings.takeoff_altitude, first_alt)))
        self._fly(targets, start, then=Mode.HOLD, resume=order.resume)
        return True

    def mission_problem(self) -> str | None:
        """Why the stored mission cannot be flown (None: it can)."""
        items = self.mission.items()
        if not items:
            return "no mission uploaded"
        problem = validate_mission(items)
        return None if problem is None else f"mission item {problem[0]}: {problem[1]}"

    # --- planning ---------------------------------------------------------------------------

    def fly(self, trajectory: Trajectory, then: Mode | None = None,
            targets: list[NavTarget] | None = None, resume: int | None = None) -> None:
        """Hand ``trajectory`` to the setpoint layer from now; ``targets`` are what it was
        planned from (their visits are reported as they are reached), ``then`` the mode after
        it."""
        visits = []
        if isinstance(trajectory, WaypointTrajectory) and targets is not None:
            times = [time for _, time in trajectory.item_reached_times()]
            for i, (target, time) in enumerate(zip(targets, times, strict=True)):
                later = [t.seq for t in targets[i + 1:] if t.seq >= 0]
                nxt = getattr(target, "jump_to", None)
                if nxt is None:
                    nxt = later[0] if later else (resume if resume is not None
                                                  else len(self.mission.items()))
                visits.append(_Visit(time, target.seq, target, nxt))
        landing_from = (trajectory.final_descent(GROUND_HEIGHT)
                        if isinstance(trajectory, WaypointTrajectory) else None)
        task = self.setpoints.run(trajectory, landing_from)
        self._plan = _Plan(task, then, visits, resume)

    def _plan_through(self, targets: list[NavTarget], start: Setpoint) -> WaypointTrajectory:
        """The planner's trajectory through ``targets`` from ``start`` (braking first if it
        moves); a Return goes to the closest of home and the rally points."""
        rally = [self.home.to_local(i.lat, i.lon, self.home.alt_m)
                 for i in self.mission.items(RALLY) if i.is_global]
        return plan_trajectory(targets, start, self.settings, rally)

    def _fly(self, targets: list[NavTarget], start: Setpoint, then: Mode | None = None,
             resume: int | None = None) -> None:
        self.fly(self._plan_through(targets, start), then, targets, resume)
