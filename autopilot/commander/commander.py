"""The commander: arming, flight modes and which setpoint source the controller follows.

Modes are PX4's (so ground stations show and set them with PX4's custom-mode encoding):
Hold (AUTO.LOITER), Mission (AUTO.MISSION), Return (AUTO.RTL), Land (AUTO.LAND), Takeoff
(AUTO.TAKEOFF), Offboard and Position (POSCTL; with no sticks it holds position). A scenario's
trajectory file is flown as an externally supplied trajectory and shown as Offboard.

Setpoints always come from a trajectory (``sample(t)``) started at the mode change, so every
mode hands the controller smooth position, velocity and acceleration: planned legs for
takeoff, mission, return, land and reposition (``autopilot.navigation.planner``, through local
targets), and a critically damped reference filter for hold and offboard targets, which brakes
from the current motion (``autopilot.navigation.reference``).

The commander decides; its helpers observe and report: the land detector
(``land_detector``) says whether the vehicle is on the ground, and what happened goes into an
event queue (``events``) that the ground-station server sends as STATUSTEXT. The mission and
its current item live in the ``MissionStore`` (``autopilot.mission.store``) the commander
shares with the MAVLink mission protocol.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum

from autopilot.commander.events import EventQueue
from autopilot.commander.land_detector import LandDetector, LandedState
from autopilot.estimation.interface import VehicleEstimate
from autopilot.mission.items import MissionItem
from autopilot.mission.store import MISSION, MissionStore
from autopilot.mission.targets import nav_targets
from autopilot.navigation.planner import WaypointTrajectory, plan_trajectory
from autopilot.navigation.reference import ReferenceFilter
from autopilot.navigation.setpoint import Setpoint, Trajectory
from autopilot.navigation.targets import Land, NavTarget, Return, Takeoff, Waypoint
from autopilot.settings import FlightSettings
from sitl.common.frames import Home, Vector3

SPIN_UP_TIME = 2.0  # s after a climb-out starts in which resting on the ground is not landing


class Mode(Enum):
    """PX4 (main mode, sub mode) pairs."""

    POSITION = (3, 0)
    TAKEOFF = (4, 2)
    HOLD = (4, 3)
    MISSION = (4, 4)
    RETURN = (4, 5)
    LAND = (4, 6)
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @staticmethod
    def from_custom(main: int, sub: int) -> Mode | None:
        """The mode for a PX4 (main, sub) pair; sub modes only matter for AUTO (main 4)."""
        if main != 4:
            sub = 0
        return next((m for m in Mode if m.value == (main, sub)), None)

    @property
    def label(self) -> str:
        return self.name.capitalize()


@dataclass
class _Active:
    """The running setpoint source and when it started (trajectories run in their own time)."""

    trajectory: Trajectory
    start: float
    then: Mode | None = None  # mode to switch to when the trajectory ends
    reached: list[tuple[int, float]] = field(default_factory=list)  # (seq, trajectory time)
    destination: Vector3 | None = None  # where the trajectory ends (None: it never ends)


class Commander:
    """Arming state, flight mode and setpoint selection; reports events for STATUSTEXT."""

    def __init__(self, settings: FlightSettings, home: Home) -> None:
        self.settings = settings
        self.home = home
        self.armed = False
        self.mode = Mode.HOLD
        self.land_detector = LandDetector()
        self.mission = MissionStore()  # shared with the mission protocol (autopilot.gcs)
        self.mission.listeners.append(self._mission_replaced)
        self.events = EventQueue()  # for STATUSTEXT
        self.state: VehicleEstimate | None = None
        self.t = 0.0
        self._active: _Active | None = None
        self._sampled: tuple[_Active, float, Setpoint] | None = None  # setpoint() of a tick
        self._armed_at = 0.0
        self._flown_since_arming = False
        self._last_offboard = -math.inf
        self._offboard_filter: ReferenceFilter | None = None
        # More pre-arm checks (the flight stack adds the estimator's health): each returns
        # None or why arming is refused.
        self.preflight_checks: list[Callable[[], str | None]] = []

    # --- queries -------------------------------------------------------------------------

    @property
    def idle(self) -> bool:
        """Armed on the ground with nothing to climb to: spin idle, do not fight the ground."""
        if not self.armed or not self.landed:
            return not self.armed
        return self._active is None or self.mode in (Mode.HOLD, Mode.POSITION, Mode.LAND)

    @property
    def landed(self) -> bool:
        """On the ground, as the land detector last saw it."""
        return self.land_detector.landed

    @property
    def landed_state(self) -> LandedState:
        """EXTENDED_SYS_STATE's landed state at the last ``update``."""
        return self.land_detector.state

    def setpoint(self) -> Setpoint:
        """The setpoint at the time of the last ``update``. It is sampled once per tick and
        source (the land detector and the controller both read it every tick)."""
        a = self._active
        if a is None:
            return self._hold_here()
        if self._sampled is None or self._sampled[0] is not a or self._sampled[1] != self.t:
            self._sampled = (a, self.t, a.trajectory.sample(self.t - a.start))
        return self._sampled[2]

    # --- per tick ---------------------------------------------------------------------------

    def update(self, t: float, state: VehicleEstimate) -> None:
        """Advance time: trajectory completion, reached items, timeouts, landing detection and
        auto-disarm."""
        self.t, self.state = t, state
        self._follow_trajectory(t)
        if self.mode is Mode.OFFBOARD and t - self._last_offboard > self.settings.offboard_timeout:
            self.events.warning("Offboard setpoints lost: holding position")
            self._enter(Mode.HOLD)
        self._detect_landing(t, state)

    def _follow_trajectory(self, t: float) -> None:
        """Report the mission items reached by now; at the end, switch to the next mode."""
        a = self._active
        if a is None:
            return
        while a.reached and a.reached[0][1] <= t - a.start:
            seq, _ = a.reached.pop(0)
            if seq < 0:  # an item the commander added itself (e.g. an automatic takeoff)
                continue
            self.mission.item_reached(seq)
            self.events.info(f"Mission item {seq} reached")
        if t - a.start > a.trajectory.duration and a.then is not None:
            nxt, a.then = a.then, None
            if self.mode is Mode.MISSION:
                self.events.info("Mission finished")
            self._enter(nxt)

    def _detect_landing(self, t: float, state: VehicleEstimate) -> None:
        """Run the land detector, report takeoff and landing, and disarm once landed."""
        detector, a = self.land_detector, self._active
        following = a is not None and self.armed
        spinning_up = a is not None and self.mode in (
            Mode.TAKEOFF, Mode.MISSION, Mode.OFFBOARD, Mode.RETURN
        ) and t - a.start < SPIN_UP_TIME
        if detector.update(t, state, spinning_up=spinning_up,
                           setpoint=self.setpoint if following else None,
                           destination=a.destination if a is not None else None):
            self.events.info("Landing detected" if detector.landed else "Takeoff detected")
        if not detector.landed:
            self._flown_since_arming = True
        elif not spinning_up:
            self._auto_disarm(t)

    def _auto_disarm(self, t: float) -> None:
        """Disarm after resting on the ground long enough in a mode that has nothing left to
        fly (PX4's COM_DISARM_LAND after a flight, COM_DISARM_PRFLT without one)."""
        flown = self._flown_since_arming
        delay = self.settings.auto_disarm_delay if flown else self.settings.preflight_disarm_delay
        since = max(self.land_detector.landed_since, self._armed_at)
        if (self.armed and t - since > delay
                and self.mode in (Mode.LAND, Mode.RETURN, Mode.MISSION, Mode.HOLD)
                and self._active_finished()):
            self.armed = False
            self.events.info("Disarmed (landed)" if flown else "Disarmed (no takeoff)")

    def _active_finished(self) -> bool:
        a = self._active
        return a is None or self.t - a.start >= a.trajectory.duration

    # --- commands (each returns None on success or the reason it was refused) ---------------

    def arm_check(self) -> str | None:
        """Pre-arm checks: None if arming would be accepted, else why not."""
        if self.state is None:
            return "no vehicle state yet (is the plant running?)"
        for check in self.preflight_checks:
            reason = check()
            if reason is not None:
                return reason
        if not self.landed:
            return "not landed"
        if abs(self.state.euler[0]) > 0.35 or abs(self.state.euler[1]) > 0.35:
            return "vehicle tilted more than 20 deg"
        return None

    def arm(self, force: bool = False) -> str | None:
        if self.armed:
            return None
        reason = self.arm_check()
        if reason is not None and (not force or self.state is None):
            return reason
        self.armed = True
        self._armed_at = self.t
        self._flown_since_arming = False
        self._active = None
        self.events.info("Armed")
        if self.mode in (Mode.MISSION, Mode.TAKEOFF, Mode.RETURN) and (
                self.mode is not Mode.MISSION or self.mission.items()):
            self._enter(self.mode)  # a mode chosen while disarmed starts once armed, as in PX4
        return None

    def disarm(self, force: bool = False) -> str | None:
        if not self.armed:
            return None
        if not force and not self.landed:
            return "in the air (land first, or force)"
        self.armed = False
        self.events.info("Disarmed")
        return None

    def set_mode(self, mode: Mode) -> str | None:
        if mode is Mode.OFFBOARD and self.t - self._last_offboard > self.settings.offboard_timeout:
            return "no offboard setpoints (stream SET_POSITION_TARGET_LOCAL_NED first)"
        if mode is Mode.MISSION and not self.mission.items():
            return "no mission uploaded"
        if mode in (Mode.MISSION, Mode.TAKEOFF, Mode.RETURN) and not self.armed:
            # PX4 accepts the mode while disarmed; it starts once armed
            self.mode = mode
            self._active = None
            self.events.info(f"Mode {mode.label}")
            return None
        self._enter(mode)
        return None

    def takeoff(self, altitude: float | None = None) -> str | None:
        if not self.armed:
            return "not armed"
        self._enter(Mode.TAKEOFF, altitude=altitude)
        return None

    def land(self) -> str | None:
        if not self.armed:
            return "not armed"
        self._enter(Mode.LAND)
        return None

    def return_to_launch(self) -> str | None:
        if not self.armed:
            return "not armed"
        self._enter(Mode.RETURN)
        return None

    def start_mission(self, first: int | None = None) -> str | None:
        """MISSION_START from item ``first`` (None: where the mission stands)."""
        if not self.mission.items():
            return "no mission uploaded"
        first = self.mission.next_seq if first is None else first
        if not 0 <= first < len(self.mission.items()):
            return f"mission item {first} does not exist"
        self.mission.set_current(first)
        if not self.armed:
            return "not armed"
        self._enter(Mode.MISSION)
        return None

    def reposition(self, position: Vector3, yaw: float | None) -> str | None:
        if not self.armed or self.landed:
            return "not flying"
        start, start_yaw = self._start()
        self._run(self._plan([Waypoint(position, yaw)], start, start_yaw), then=Mode.HOLD)
        self.mode = Mode.HOLD
        self.events.info("Repositioning")
        return None

    def change_speed(self, speed: float) -> str | None:
        if not 0.1 <= speed <= self.settings.max_speed:
            return f"speed {speed:.1f} m/s outside [0.1, {self.settings.max_speed:.1f}]"
        self.settings = replace(self.settings, cruise_speed=speed)
        self.events.info(f"Cruise speed {speed:.1f} m/s")
        if self.mode is Mode.MISSION and self.armed and not self.landed:
            self._enter(Mode.MISSION)  # re-plan the rest of the mission at the new speed
        return None

    def offboard_setpoint(self, position: Vector3 | None, velocity: Vector3 | None,
                          yaw: float | None) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED (already in the paper frame; None = ignored)."""
        self._last_offboard = self.t
        f = self._offboard_filter
        if f is None or self.mode is not Mode.OFFBOARD:
            sp = self.setpoint()
            f = ReferenceFilter(sp.position, sp.velocity, sp.yaw)
            self._offboard_filter = f
        target = position if position is not None else tuple(f.target)
        f.set_target(target, f.target_yaw if yaw is None else yaw,  # type: ignore[arg-type]
                     velocity if (position is None and velocity is not None) else (0, 0, 0))
        if self.mode is Mode.OFFBOARD and (self._active is None
                                           or self._active.trajectory is not f):
            self._run(f)

    def _mission_replaced(self, mission_type: int, items: tuple[MissionItem, ...]) -> None:
        """A new mission (upload, clear) while flying the old one: stop and hold."""
        if (mission_type == MISSION and self.mode is Mode.MISSION and self.armed
                and not self.landed):
            self._enter(Mode.HOLD)
            self.events.warning("Mission changed in flight: holding")

    def fly_trajectory(self, trajectory: Trajectory) -> None:
        """Fly an externally supplied trajectory from t = 0 of simulated time (scenarios)."""
        self.mode = Mode.OFFBOARD
        self._last_offboard = math.inf
        self._active = _Active(trajectory, 0.0, None, destination=_destination(trajectory))

    # --- internals -------------------------------------------------------------------------

    def _start(self) -> tuple[Vector3, float]:
        """Where a new plan starts: the current setpoint while flying, else the vehicle."""
        if self._active is not None and not self.landed:
            sp = self.setpoint()
            return sp.position, sp.yaw
        s = self.state
        assert s is not None
        return s.position, s.euler[2]

    def _plan(self, targets: list[NavTarget], start: Vector3, yaw: float) -> WaypointTrajectory:
        """The planner's trajectory through ``targets`` from rest at ``start``, ``yaw``."""
        s = self.settings
        return plan_trajectory(
            targets, start, yaw, s.cruise_speed, max_speed=s.max_speed,
            max_acceleration=s.max_acceleration, climb_speed=s.climb_speed,
            descent_speed=s.descent_speed, land_speed=s.land_speed,
            rtl_altitude=s.rtl_altitude, max_yaw_rate=s.max_yaw_rate,
        )

    def _run(self, trajectory: Trajectory, then: Mode | None = None) -> None:
        reached = trajectory.item_reached_times() if isinstance(
            trajectory, WaypointTrajectory) else []
        self._active = _Active(trajectory, self.t, then, list(reached), _destination(trajectory))

    def _hold_here(self) -> Setpoint:
        s = self.state
        if s is None:
            return Setpoint((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
        return Setpoint(s.position, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), s.euler[2], 0.0)

    def _enter(self, mode: Mode, altitude: float | None = None) -> None:
        changed = mode is not self.mode
        self.mode = mode
        start, yaw = self._start()
        if mode in (Mode.HOLD, Mode.POSITION):
            if self.landed:
                self._active = None
            else:
                sp = self.setpoint() if self._active is not None else self._hold_here()
                f = ReferenceFilter(sp.position, sp.velocity, sp.yaw)
                self._run(f)
        elif mode is Mode.TAKEOFF:
            alt = altitude if altitude is not None else self.settings.takeoff_altitude
            self._run(self._plan([Takeoff(alt)], start, yaw), then=Mode.HOLD)
        elif mode is Mode.LAND:
            self._run(self._plan([Land()], start, yaw), then=None)
        elif mode is Mode.RETURN:
            self._run(self._plan([Return()], start, yaw), then=None)
        elif mode is Mode.MISSION:
            self._run(self._plan(self._mission_targets(), start, yaw), then=Mode.HOLD)
        elif mode is Mode.OFFBOARD:
            if self._offboard_filter is None:
                sp = self.setpoint()
                self._offboard_filter = ReferenceFilter(sp.position, sp.velocity, sp.yaw)
            self._run(self._offboard_filter)
        if changed:
            self.events.info(f"Mode {mode.label}")

    def _mission_targets(self) -> list[NavTarget]:
        """The rest of the mission as targets; from the ground, PX4 climbs first if it does not
        start with a takeoff: to the higher of MIS_TAKEOFF_ALT and the first item's altitude."""
        targets = nav_targets(self.mission.remaining(), self.home)
        first = targets[0] if targets else None
        if self.landed and not isinstance(first, Takeoff):
            first_alt = first.position[2] if isinstance(first, Waypoint) else 0.0
            targets.insert(0, Takeoff(max(self.settings.takeoff_altitude, first_alt)))
        return targets


def _destination(trajectory: Trajectory) -> Vector3 | None:
    """Where a trajectory ends; None for one that never ends (a reference filter)."""
    if not math.isfinite(trajectory.duration):
        return None
    return trajectory.sample(trajectory.duration + 1.0).position
