"""The commander: arming, pre-arm checks, failsafes and which flight mode flies
(DESIGN.md, "Commander, navigator and setpoints").

Modes are PX4's (so ground stations show and set them with PX4's custom-mode encoding):
Hold (AUTO.LOITER), Mission (AUTO.MISSION), Return (AUTO.RTL), Land (AUTO.LAND), Takeoff
(AUTO.TAKEOFF), Offboard, Orbit (POSCTL.ORBIT), Follow Me (AUTO.FOLLOW_TARGET, in the air
only), and the stick modes Position (POSCTL), Altitude (ALTCTL) and Stabilized (STABILIZED),
which MANUAL_CONTROL flies (``autopilot.navigation.manual``) and which need it to be entered or
armed in, as PX4's. A scenario's trajectory file is flown as an externally supplied trajectory
and shown as Offboard.

As in PX4 the work is split three ways. The commander decides: it arms and disarms (pre-arm
checks, auto-disarm after landing), runs the failsafes (attitude failure, geofence, offboard
loss, manual control loss, landing off the plan) and arbitrates the mode, taking the ground
station's commands (:class:`~autopilot.commander.interface.CommandPort`) and showing its state
(:class:`~autopilot.commander.interface.VehicleStatus`). The navigator
(``autopilot.navigation.navigator``) plans what each automatic mode flies and follows the
mission's progress. The setpoint layer (``autopilot.flight_mode_manager``) holds the running
setpoint source, samples it once a tick and follows offboard targets.

Every change of target (a mode, a pause, a goto, a Return or Land, a new current item, a
mission changed or cleared, an offboard jump) starts from the setpoint the controller is
following at that moment, its position, velocity and acceleration, and reaches the new target
within the flight envelope (FlightSettings: MPC_ACC_HOR, MPC_ACC_UP_MAX / _DOWN_MAX,
MPC_JERK_AUTO, MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP / _DN): planned legs for takeoff, mission,
return, land, hold and reposition, braking to rest first if the vehicle moves
(``autopilot.navigation.planner``), and a jerk-limited follower for offboard targets
(``autopilot.navigation.reference``). If the vehicle is far from its setpoint (more than
``flight_mode_manager.RESTART_DISTANCE``), the new plan starts from the vehicle instead.

A vehicle that comes to rest on the ground while its setpoint is in the air (a crash, or
pushed down) has landed off the plan: the commander says so and stops flying the plan
(nothing more is reported reached), then disarms as after any landing.

The commander's helpers observe and report: the land detector (``land_detector``) says
whether the vehicle is on the ground, the geofence (``geofence``) whether it is inside its
fence, the failure detector (``failure_detector``) whether its attitude failed, and what
happened goes into an event queue (``events``) that the ground-station server sends as
STATUSTEXT.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import NamedTuple

from autopilot.commander.events import EventQueue, Severity
from autopilot.commander.failure_detector import FailureDetector
from autopilot.commander.geofence import Geofence, GeofenceAction
from autopilot.commander.interface import MANUAL_MODES, Mode, VehicleStatus
from autopilot.commander.land_detector import (
    GROUND_HEIGHT,
    TAKEOFF_HEIGHT,
    LandDetector,
    LandedState,
)
from autopilot.estimation.interface import VehicleEstimate
from autopilot.flight_mode_manager import FlightModeManager
from autopilot.mission.items import MissionItem
from autopilot.mission.store import FENCE, MISSION, MissionStore
from autopilot.navigation.attitude_target import AttitudeTarget
from autopilot.navigation.manual import ManualKind, ManualTask, Sticks, wants_takeoff
from autopilot.navigation.navigator import Navigator
from autopilot.navigation.orbit import (
    DEFAULT_SPEED,
    ORBIT_RADIUS_MIN,
    OrbitShape,
    YawBehaviour,
    feasible,
)
from autopilot.settings import RC_IN_MODE_NONE, FlightSettings
from sitl_common.airframe import VehicleParams
from sitl_common.frames import Home
from sitl_common.quaternions import Vector3
from sitl_common.setpoints import AttitudeSetpoint, Setpoint, Trajectory

__all__ = ["AttitudeFailure", "Commander", "Mode"]

SPIN_UP_TIME = 2.0  # s after a climb-out starts in which resting on the ground is not landing
OFF_PLAN_HEIGHT = 1.0  # m: landing while the setpoint is this high is landing off the plan
# PX4's failsafe framework disarms on a critical failure this soon after arming (COM_SPOOLUP_TIME
# 1 s + 3 s of early takeoff) and otherwise terminates, unless CBRK_FLIGHTTERM holds its key.
LOCKDOWN_WINDOW = 4.0  # s
CBRK_FLIGHTTERM_KEY = 121212

# Modes whose trajectory climbs out from the ground (SPIN_UP_TIME applies), as a set: the
# commander tests it every tick.
CLIMB_OUT_MODES = frozenset((Mode.TAKEOFF, Mode.MISSION, Mode.OFFBOARD, Mode.RETURN))
# Modes a ground station may choose while disarmed: they start once armed, as in PX4.
ARMED_START_MODES = (Mode.MISSION, Mode.TAKEOFF, Mode.RETURN)
# the ORBIT_YAW_BEHAVIOURs flown (RC_CONTROLLED, the sticks turning the yaw, is not)
ORBIT_YAWS = frozenset((YawBehaviour.FRONT_TO_CENTRE, YawBehaviour.INITIAL_HEADING,
                        YawBehaviour.UNCONTROLLED, YawBehaviour.FRONT_TANGENT))
# what each manual mode's sticks fly (autopilot.navigation.manual)
MANUAL_KINDS = {Mode.POSITION: ManualKind.POSITION, Mode.ALTITUDE: ManualKind.ALTITUDE,
                Mode.STABILIZED: ManualKind.STABILIZED}
# COM_RCL_EXCEPT's bits: the modes in which a manual control loss is ignored (PX4 1.15's
# failsafe.cpp checkStateAndMode: bit 0 Mission, bit 1 Hold and Takeoff, bit 2 Offboard)
RC_LOSS_EXCEPTIONS = ((1, frozenset((Mode.MISSION,))),
                      (2, frozenset((Mode.HOLD, Mode.TAKEOFF))),
                      (4, frozenset((Mode.OFFBOARD,))))
# Modes a manual control loss's Return leaves alone, only warning: PX4 1.15's framework.cpp
# getSelectedAction ("if already landing, do not go into RTL"); a Return already flying goes on
RETURN_KEPT_IN = frozenset((Mode.LAND, Mode.RETURN))


QUIET_MARGIN_S = 1e-6  # quiet_ticks' time bounds end this much before the time itself


class QuietTicks(NamedTuple):
    """While these hold at a tick, :meth:`Commander.update` changes nothing but the setpoint
    layer's time and estimate (:meth:`Commander.quiet_ticks`): the conditions the compiled
    segments of the in-process loop (:mod:`sitl.segments`) check at each tick they fly, before
    it, handing the tick to this code when one fails."""

    until_t: float  # s: ticks before this time (a time-out or a plan's landing to come)
    fail_roll: float  # FD_FAIL_R [deg]: quiet while roll is not over it (failure_detector)
    fail_pitch: float  # FD_FAIL_P [deg]
    min_height: float  # m: quiet while this high or higher (the land detector)
    min_climb: float  # m/s: quiet while the setpoint climbs faster (-inf: any climb)
    max_distance: float  # m: quiet while nearer home than this (0: no limit; the geofence)
    max_height: float  # m: quiet while not higher than this (0: no limit)


class AttitudeFailure(NamedTuple):
    """When the failure detector first fired, on which axes, and the response."""

    t: float
    axes: str
    response: str  # "lockdown", "terminate flight" or "warn"


class Commander:
    """Arming state, failsafes and the flight mode; reports events for STATUSTEXT. It owns
    the navigator and the setpoint layer, and ticks them in PX4's order (commander,
    navigator, flight tasks)."""

    def __init__(self, settings: FlightSettings, home: Home, vehicle: VehicleParams) -> None:
        self.home = home
        self.armed = False
        self.mode = Mode.HOLD
        self.land_detector = LandDetector()
        self.failure_detector = FailureDetector()
        # the first attitude failure of this process (None: none yet), and whether
        # the response ended the flight (rotors off until the autopilot restarts, as PX4's
        # termination and lockdown last until a reboot)
        self.attitude_failure: AttitudeFailure | None = None
        self.terminated = False
        self.geofence = Geofence(home)
        self.events = EventQueue()  # for STATUSTEXT
        self.setpoints = FlightModeManager(vehicle)
        self.navigator = Navigator(settings, home, self.events, self.setpoints)
        self._settings = settings
        self.mission: MissionStore = self.navigator.mission  # shared with autopilot.gcs
        self.mission.listeners.append(self._list_replaced)
        self.mission.current_listeners.append(self._current_set)
        self.status = VehicleStatus(self)  # the read model of the ground-station face
        self._armed_at = 0.0
        self._flown_since_arming = False
        self._fence_breached = False
        self._sticks_since_arming = False  # manual control seen since arming (PX4 ignores a
        # loss of manual control that was never there while armed)
        self._sticks_lost = False  # the manual control loss failsafe has acted
        # More pre-arm checks (the flight stack adds the estimator's health): each returns
        # None or why arming is refused.
        self.preflight_checks: list[Callable[[], str | None]] = []
        # Why the controller cannot fly attitude setpoints (None: it can); the flight stack's
        # builder sets it (autopilot.control.interface.attitude_refusal).
        self.attitude_refusal: str | None = None
        self._attitude_refused_at = -math.inf  # s, when an attitude target was last refused

    # --- queries -------------------------------------------------------------------------

    @property
    def settings(self) -> FlightSettings:
        """The flight settings in force (parameters; DO_CHANGE_SPEED's cruise speed)."""
        return self._settings

    @settings.setter
    def settings(self, settings: FlightSettings) -> None:
        self._settings = self.navigator.settings = settings

    @property
    def t(self) -> float:
        """s, the time of the last ``update``."""
        return self.setpoints.t

    @property
    def state(self) -> VehicleEstimate | None:
        """The estimate of the last ``update`` (None before the first)."""
        return self.setpoints.state

    @property
    def idle(self) -> bool:
        """Armed on the ground with nothing to climb to: spin idle, do not fight the ground.

        After a touchdown (landed, having flown since arming) the rotors idle together while
        the setpoint stays on the ground, whatever the mode (a Return or a mission's landing
        too), as PX4's position controller zeroes the thrust once its land detector sees
        ground contact and the mixer spools every motor down together until COM_DISARM_LAND
        disarms. A controller left flying on the ground fights it: its integrators wind up
        and its torque demands stop single rotors, tipping the vehicle (issue 20)."""
        if not self.armed or not self.landed:
            return not self.armed
        reference = self.setpoints.attitude
        if reference is not None and self.mode is Mode.OFFBOARD:
            return reference.target.thrust <= 0.0  # zero thrust spins idle, as in PX4
        if self.mode in MANUAL_MODES:  # until the throttle stick asks to climb out
            return not (self.sticks_present and wants_takeoff(self.setpoints.sticks))
        return (self.setpoints.task is None
                or self.mode in (Mode.HOLD, Mode.LAND)
                or (self._flown_since_arming
                    and self.setpoints.setpoint().position[2] < TAKEOFF_HEIGHT))

    def attitude_setpoint(self) -> AttitudeSetpoint | None:
        """The attitude setpoint the controller flies this tick, the position loop bypassed
        (Offboard on a SET_ATTITUDE_TARGET stream); None: the position loop flies
        ``setpoints.setpoint()``."""
        reference = self.setpoints.attitude
        if reference is None or self.mode is not Mode.OFFBOARD:
            return None
        state = self.state
        assert state is not None  # a tick has run
        return reference.setpoint(self.t, state.attitude)

    def outcome(self) -> dict[str, object]:
        """The autopilot's part of ``sitl_common.outcome``: the first attitude failure."""
        f = self.attitude_failure
        return {"attitude_failure_at_s": f.t if f else None,
                "attitude_failure": f.axes if f else None, "response": f.response if f else None}

    @property
    def sticks_present(self) -> bool:
        """MANUAL_CONTROL came within COM_RC_LOSS_T (PX4's manual control signal)."""
        return self.t - self.setpoints.last_sticks <= self._settings.rc_loss_timeout

    @property
    def landed(self) -> bool:
        """On the ground, as the land detector last saw it."""
        return self.land_detector.landed

    @property
    def landed_state(self) -> LandedState:
        """The landed state at the last ``update``."""
        return self.land_detector.state

    def quiet_ticks(self) -> QuietTicks | None:
        """The conditions under which the coming ticks change nothing here but the setpoint
        layer's time and estimate (:class:`QuietTicks`), or None when a tick may (a landing,
        a plan being followed, sticks, a running failure timer, a fence area). Armed and in
        the air on a task that is no plan of the navigator's: the navigator has nothing to
        report; the offboard time-out is a time; manual control is absent and not awaited; the
        failure detector watches and the land detector sees the vehicle high; the landed
        state stays (climbing out while the setpoint climbs); the geofence's limits are
        checked, its areas are not (none may exist)."""
        a, detector, s = self.setpoints.task, self.land_detector, self._settings
        if (not self.armed or a is None or detector.landed or not self._flown_since_arming
                or self._fence_breached or self.geofence.areas or self.failure_detector.running
                or self.setpoints.attitude is not None or self.navigator.following(a)
                or self.sticks_present
                or not (self._sticks_lost or not self._sticks_since_arming
                        or s.rc_in_mode == RC_IN_MODE_NONE)):
            return None
        min_climb = detector.quiet_climb(a.landing_from is not None
                                         and self.t - a.start >= a.landing_from)
        if min_climb is None:
            return None
        # the time bounds a microsecond early: update compares differences (t - start >= L),
        # which near the bound may round otherwise than t against a sum
        until = math.inf
        if a.landing_from is not None and self.t - a.start < a.landing_from:
            until = a.start + a.landing_from - QUIET_MARGIN_S  # then the landed state: landing
        if self.mode is Mode.OFFBOARD:
            until = min(until, self.setpoints.last_offboard + s.offboard_timeout
                        - QUIET_MARGIN_S)
        return QuietTicks(until, float(s.fail_roll), float(s.fail_pitch), GROUND_HEIGHT,
                          min_climb, float(s.max_distance), float(s.max_altitude))

    # --- per tick ---------------------------------------------------------------------------

    def update(self, t: float, state: VehicleEstimate) -> None:
        """Advance time: the navigator's progress (reached items, a plan's end), the
        failsafes, landing detection, the geofence and auto-disarm."""
        setpoints = self.setpoints
        setpoints.update(t, state)
        nxt = self.navigator.update(t, state, self.mode)
        if nxt is not None:
            self._enter(nxt)
        if (self.mode is Mode.OFFBOARD
                and t - setpoints.last_offboard > self._settings.offboard_timeout):
            self._offboard_lost(self._settings.offboard_loss_action)
        self._check_manual_control(t)
        self._check_attitude(t, state)
        self._detect_landing(t, state)
        self._check_fence(state)

    def _check_manual_control(self, t: float) -> None:
        """PX4's manual control loss failsafe (Failsafe::checkStateAndMode): sticks seen since
        arming that stop for COM_RC_LOSS_T, in the air, in a mode COM_RCL_EXCEPT does not
        except, enact NAV_RCL_ACT once; sticks that come back end it (the mode stays until
        the user changes it, as PX4's OnModeChangeOrDisarm)."""
        s = self._settings
        if self.sticks_present:
            self._sticks_since_arming = True
            if self._sticks_lost:
                self._sticks_lost = False
                self.events.info("Manual control regained")
            return
        if (self._sticks_lost or not self._sticks_since_arming or not self.armed
                or self.landed or s.rc_in_mode == RC_IN_MODE_NONE
                or any(s.rc_loss_exceptions & bit and self.mode in modes
                       for bit, modes in RC_LOSS_EXCEPTIONS)):
            return
        self._sticks_lost = True
        self._manual_control_lost(s.rc_loss_action)

    def _manual_control_lost(self, action: int) -> None:
        """NAV_RCL_ACT: 1 Hold, 2 Return, 3 Land, 5 terminate, 6 disarm (lockdown); 4, not a
        PX4 value, only warns (PX4's default branch takes no action), as does a Return while
        landing or returning (RETURN_KEPT_IN)."""
        modes = {1: Mode.HOLD, 2: Mode.RETURN, 3: Mode.LAND}
        if action in modes and not (action == 2 and self.mode in RETURN_KEPT_IN):
            self.events.report(Severity.CRITICAL,
                               f"Manual control lost: {modes[action].label} (NAV_RCL_ACT)")
            self._enter(modes[action])
        elif action in (5, 6):
            self._stop_rotors("Manual control lost", action == 5)
        else:
            self.events.warning("Manual control lost")

    def _offboard_lost(self, action: int) -> None:
        """PX4's offboard loss (failsafe.cpp ``fromOffboardLossActParam``): COM_OBL_RC_ACT 0
        Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 terminate, 7 disarm.
        A stick mode needs manual control: without it Hold (PX4 then enacts NAV_RCL_ACT, a
        difference docs/ground-station.md states)."""
        modes = (Mode.POSITION, Mode.ALTITUDE, Mode.STABILIZED, Mode.RETURN, Mode.LAND,
                 Mode.HOLD)
        if action >= len(modes):
            self._stop_rotors("Offboard setpoints lost", action == 6)
            return
        mode = modes[action]
        if mode in MANUAL_KINDS and not self.sticks_present:
            mode = Mode.HOLD
        self.events.warning(f"Offboard setpoints lost: {mode.label} (COM_OBL_RC_ACT)")
        self._enter(mode)

    def _stop_rotors(self, cause: str, terminate: bool) -> None:
        """Flight termination (rotors off) or lockdown (disarmed): both stop the plan and leave
        the mode (Hold, as the attitude failure's response does)."""
        self.events.report(Severity.EMERGENCY, f"{cause}: "
                           + ("flight termination: rotors off" if terminate
                              else "lockdown: disarmed"))
        self.armed = False
        self.setpoints.stop()
        self.mode = Mode.HOLD

    def _check_attitude(self, t: float, state: VehicleEstimate) -> None:
        """Run the failure detector while armed (PX4 runs it while attitude control is on);
        respond when it fires."""
        detector = self.failure_detector
        if not self.armed:
            detector.reset()
            return
        s = self._settings
        roll, pitch, _ = state.euler
        if detector.update(t, roll, pitch, s.fail_roll, s.fail_pitch, s.fail_roll_time,
                           s.fail_pitch_time) and detector.failed:
            self._attitude_failure(t)

    def _attitude_failure(self, t: float) -> None:
        """PX4's response to a critical failure (failsafe framework, PX4 1.14): within
        LOCKDOWN_WINDOW of arming, disarm (lockdown); later, terminate (rotors off) unless
        CBRK_FLIGHTTERM disables it, then only warn. Lockdown and termination end the plan
        (the mission stays unfinished) and hold until the autopilot restarts."""
        axes = self.failure_detector.describe()
        self.events.report(Severity.CRITICAL, f"Attitude failure detected ({axes})")
        if t - self._armed_at < LOCKDOWN_WINDOW:
            response = "lockdown"
        elif self.settings.flight_termination_breaker != CBRK_FLIGHTTERM_KEY:
            response = "terminate flight"
        else:
            response = "warn"  # CBRK_FLIGHTTERM: keep flying
        if self.attitude_failure is None:
            self.attitude_failure = AttitudeFailure(t, axes, response)
        if response == "warn":
            return
        self.events.report(Severity.EMERGENCY, f"Critical failure detected: {response}")
        self.armed, self.terminated = False, True
        self.setpoints.stop()
        self.mode = Mode.HOLD  # out of the mission: MISSION_CURRENT shows it unfinished

    def _detect_landing(self, t: float, state: VehicleEstimate) -> None:
        """Run the land detector, report takeoff and landing, and disarm once landed."""
        detector, setpoints = self.land_detector, self.setpoints
        a = setpoints.task
        following = a is not None and self.armed
        spinning_up = (a is not None and t - a.start < SPIN_UP_TIME
                       and self.mode in CLIMB_OUT_MODES)
        landing = (a is not None and a.landing_from is not None
                   and t - a.start >= a.landing_from)
        if detector.update(t, state, spinning_up=spinning_up,
                           setpoint=setpoints.setpoint if following else None,
                           landing=landing):
            self._report_landing()
            if (detector.landed and following
                    and setpoints.setpoint().position[2] > OFF_PLAN_HEIGHT):
                self._landed_off_plan()
        if not detector.landed:
            self._flown_since_arming = True
        elif not spinning_up:
            self._auto_disarm(t)

    def _report_landing(self) -> None:
        """"Takeoff detected" / "Landing detected"; coming to rest tilted is a crash (CRITICAL),
        and after a termination or lockdown nothing lands."""
        detector = self.land_detector
        if detector.landed and detector.crashed:
            self.events.report(Severity.CRITICAL, "Crash detected: on the ground tilted "
                               f"{math.degrees(detector.tilt):.0f} deg")
        elif not self.terminated:
            self.events.info("Landing detected" if detector.landed else "Takeoff detected")

    def _landed_off_plan(self) -> None:
        """On the ground while the setpoint is in the air: stop flying the plan."""
        height = self.setpoints.setpoint().position[2]
        self.events.report(Severity.CRITICAL,
                           f"Landed off the plan (setpoint {height:.1f} m up): stopping")
        self.setpoints.stop()

    def _auto_disarm(self, t: float) -> None:
        """Disarm after resting on the ground long enough in a mode that has nothing left to
        fly (PX4's COM_DISARM_LAND after a flight, COM_DISARM_PRFLT without one)."""
        flown = self._flown_since_arming
        delay = self.settings.auto_disarm_delay if flown else self.settings.preflight_disarm_delay
        since = max(self.land_detector.landed_since, self._armed_at)
        if self.mode in MANUAL_MODES:  # the sticks leave it on the ground (idle)
            done = self.idle
        else:
            done = self.setpoints.finished() and (
                self.mode in (Mode.LAND, Mode.RETURN, Mode.MISSION, Mode.HOLD)
                or self.setpoints.task is None)
        if self.armed and t - since > delay and done:
            self.armed = False
            crashed = self.land_detector.crashed
            self.events.info("Disarmed (crashed)" if crashed else
                             "Disarmed (landed)" if flown else "Disarmed (no takeoff)")

    def _fence_breach(self, position: Vector3) -> str | None:
        s = self._settings
        return self.geofence.breach(position, s.max_distance, s.max_altitude)

    def _check_fence(self, state: VehicleEstimate) -> None:
        """The geofence's breach action (GF_ACTION), once per breach, in the air."""
        breach = self._fence_breach(state.position)
        if breach is None:  # inside (nearly every tick)
            self._fence_breached = False
            return
        new_breach, self._fence_breached = not self._fence_breached, True
        if not new_breach or not self.armed or self.landed:
            return
        action = GeofenceAction(self.settings.geofence_action)  # a valid GF_ACTION (settings)
        if action is GeofenceAction.NONE:
            return
        self.events.report(Severity.CRITICAL, f"Geofence breached: {breach}")
        if action is GeofenceAction.HOLD:
            self._enter(Mode.HOLD)
        elif action is GeofenceAction.RETURN:
            self._enter(Mode.RETURN)
        elif action is GeofenceAction.LAND:
            self._enter(Mode.LAND)
        elif action is GeofenceAction.TERMINATE:
            self.armed = False
            self.events.report(Severity.EMERGENCY, "Flight termination: rotors off")


    # --- commands (the CommandPort: each returns None on success or why it was refused) ------

    def arm_check(self) -> str | None:
        """Pre-arm checks: None if arming would be accepted, else why not."""
        state = self.state
        if state is None:
            return "no vehicle state yet (is the plant running?)"
        if self.terminated:
            return "flight terminated after an attitude failure: restart the autopilot"
        for check in self.preflight_checks:
            reason = check()
            if reason is not None:
                return reason
        if not self.landed:
            return "not landed"
        if abs(state.euler[0]) > 0.35 or abs(state.euler[1]) > 0.35:
            return "vehicle tilted more than 20 deg"
        if self.mode in MANUAL_MODES and not self.sticks_present:
            return f"no manual control for {self.mode.label} mode (send MANUAL_CONTROL)"
        breach = self._fence_breach(state.position)
        if breach is not None and self._settings.geofence_action != GeofenceAction.NONE:
            return f"geofence: {breach}"
        return None

    def arm(self, force: bool = False) -> str | None:
        if self.armed:
            return None
        reason = self.arm_check()
        if reason is not None and (not force or self.state is None or self.terminated):
            return reason
        self.armed = True
        self._armed_at = self.t
        self._flown_since_arming = False
        self._sticks_since_arming, self._sticks_lost = self.sticks_present, False
        self.setpoints.stop()
        self.events.info("Armed")
        if self.mode in MANUAL_MODES:
            self._enter(self.mode)  # the sticks fly from the ground
        if self.mode in ARMED_START_MODES and (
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
        if mode is Mode.FOLLOW and (not self.armed or self.landed):
            return "not flying (take off first)"
        timeout = self._settings.offboard_timeout
        if mode is Mode.OFFBOARD and self.t - self.setpoints.last_offboard > timeout:
            if self.t - self._attitude_refused_at <= timeout:
                return f"attitude setpoints refused: {self.attitude_refusal}"
            return "no offboard setpoints (stream SET_POSITION_TARGET_LOCAL_NED first)"
        if mode in MANUAL_MODES and not self.sticks_present:
            return "no manual control input (send MANUAL_CONTROL first)"
        if mode is Mode.MISSION:
            reason = self.navigator.mission_problem()
            if reason is not None:
                return reason
        if mode in ARMED_START_MODES and not self.armed:
            # PX4 accepts the mode while disarmed; it starts once armed
            self.mode = mode
            self.setpoints.stop()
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
        reason = self.navigator.mission_problem()
        if reason is not None:
            return reason
        first = self.mission.next_seq if first is None else first
        if not 0 <= first < len(self.mission.items()):
            return f"mission item {first} does not exist"
        before = self.setpoints.task
        self.mission.set_current(first)  # in a flying mission this re-plans (_current_set)
        if not self.armed:
            return "not armed"
        if self.setpoints.task is before:
            self._enter(Mode.MISSION)
        return None

    def reposition(self, position: Vector3 | None, yaw: float | None) -> str | None:
        """Fly to ``position`` and hold there (DO_REPOSITION); None: stop and hold where the
        vehicle comes to rest (a pause). The mode is Hold (without a "Mode" event), as PX4
        switches to Loiter while its navigator flies the reposition."""
        if not self.armed or self.landed:
            return "not flying"
        self.navigator.reposition(position, yaw, self.setpoints.start(self.landed))
        self.mode = Mode.HOLD
        self.events.info("Repositioning" if position is not None else "Pausing")
        return None

    def orbit(self, radius: float | None, speed: float | None, yaw: YawBehaviour | None,
              centre: tuple[float, float] | None, altitude: float | None) -> str | None:
        """Circle ``centre`` (x, y) at ``altitude`` (MAV_CMD_DO_ORBIT; radius signed, > 0
        clockwise). What is None stays as the orbit being flown has it, as in PX4; when not
        orbiting yet: PX4's first orbit (radius 1 m clockwise, 1 m/s, front to the centre)
        about the vehicle's own position and altitude. Radius and speed are made feasible
        (``autopilot.navigation.orbit.feasible``). In the air only."""
        if not self.armed or self.landed:
            return "not flying"
        if yaw is not None and yaw not in ORBIT_YAWS:
            return f"yaw behaviour {yaw.name} not supported"
        state = self.state
        assert state is not None  # flying
        old = self.navigator.orbiting() if self.mode is Mode.ORBIT else None
        if old is None:
            old = OrbitShape((state.position[0], state.position[1], state.position[2]),
                             ORBIT_RADIUS_MIN, DEFAULT_SPEED, YawBehaviour.FRONT_TO_CENTRE)
        clockwise = old.speed > 0 if radius is None else radius > 0
        behaviour = old.yaw if yaw is None else yaw
        r, v = feasible(old.radius if radius is None else abs(radius),
                        math.copysign(abs(old.speed) if speed is None else speed,
                                      1.0 if clockwise else -1.0), behaviour,
                        self._settings.limits)
        x, y = (old.centre[0], old.centre[1]) if centre is None else centre
        z = old.centre[2] if altitude is None else altitude
        shape = OrbitShape((x, y, z), r, v, behaviour)
        self.navigator.orbit(shape, self.setpoints.start(self.landed))
        if self.mode is not Mode.ORBIT:
            self.mode = Mode.ORBIT
            self.events.info(f"Mode {Mode.ORBIT.label}")
        return None

    def change_speed(self, speed: float) -> str | None:
        if not 0.1 <= speed <= self._settings.max_speed:
            return f"speed {speed:.1f} m/s outside [0.1, {self._settings.max_speed:.1f}]"
        self.settings = replace(self._settings, cruise_speed=speed)
        self.events.info(f"Cruise speed {speed:.1f} m/s")
        if self.mode is Mode.MISSION and self.armed and not self.landed:
            self._enter(Mode.MISSION)  # re-plan the rest of the mission at the new speed
        return None

    def offboard_setpoint(self, position: Vector3 | None, velocity: Vector3 | None,
                          yaw: float | None) -> None:
        """A SET_POSITION_TARGET_LOCAL_NED (already in the paper frame; None = ignored),
        for the setpoint layer's offboard follower."""
        self.setpoints.offboard_setpoint(position, velocity, yaw,
                                         flying=self.mode is Mode.OFFBOARD, landed=self.landed,
                                         limits=self._settings.limits)

    def offboard_attitude(self, target: AttitudeTarget) -> str | None:
        """A SET_ATTITUDE_TARGET (already in the paper frame) for the setpoint layer's
        attitude reference; refused when the controller has no attitude entry. It counts as an
        offboard setpoint for the stream's rules (COM_OF_LOSS_T) as a position target does."""
        if self.attitude_refusal is not None:
            self._attitude_refused_at = self.t
            return self.attitude_refusal
        self.setpoints.attitude_target(target, flying=self.mode is Mode.OFFBOARD)
        return None

    def manual_control(self, sticks: Sticks) -> None:
        """A MANUAL_CONTROL's sticks (already normalised at the door), for the manual modes
        and the manual control loss check."""
        self.setpoints.manual_input(sticks)

    def follow_target(self, position: Vector3, velocity: Vector3 | None) -> None:
        """A FOLLOW_TARGET (paper frame, checked at the door; velocity None: not given) for
        Follow Me's target estimate, filtered with FLW_TGT_RS."""
        self.navigator.follow_target.measure(self.t, position, velocity,
                                             self._settings.follow_responsiveness)

    def fly_trajectory(self, trajectory: Trajectory) -> None:
        """Fly an externally supplied trajectory (scenarios) from the first step this
        commander sees: t = 0 with our plant, or wherever another simulator's clock starts
        (PX4's simulators stamp their own time, e.g. Unix-epoch microseconds)."""
        self.mode = Mode.OFFBOARD
        self.setpoints.last_offboard = math.inf
        self.setpoints.run_from_first_tick(trajectory)

    # --- the mission store's news -------------------------------------------------------------

    def _list_replaced(self, mission_type: int, items: tuple[MissionItem, ...]) -> None:
        """A new mission (upload, clear) while flying the old one: stop and hold. A new fence
        or rally list: use it from now on."""
        if mission_type == FENCE:
            self.geofence.replace(items)
        if (mission_type == MISSION and self.mode is Mode.MISSION and self.armed
                and not self.landed):
            self._enter(Mode.HOLD)
            self.events.warning("Mission changed in flight: holding")

    def _current_set(self, seq: int) -> None:
        """A ground station moved the current item (MISSION_SET_CURRENT,
        DO_SET_MISSION_CURRENT): while flying the mission, fly to it from here."""
        if (self.mode is Mode.MISSION and self.armed and not self.landed
                and self.setpoints.task is not None):
            self._enter(Mode.MISSION)

    # --- mode arbitration ---------------------------------------------------------------------

    def _enter(self, mode: Mode, altitude: float | None = None) -> None:
        """Switch to ``mode`` (said if it changed) and start what it flies from here."""
        changed = mode is not self.mode
        self.mode = mode
        if changed:
            self.events.info(f"Mode {mode.label}")
        if self.landed and mode is Mode.HOLD:
            self.setpoints.stop()
            return
        self._activate(mode, self.setpoints.start(self.landed), altitude)

    def _activate(self, mode: Mode, start: Setpoint, altitude: float | None) -> None:
        """What flies ``mode`` from ``start``: a navigator mode (PX4's navigator switches its
        mode on the commander's nav_state), or the offboard follower of the setpoint layer."""
        nav = self.navigator
        if mode in MANUAL_MODES:  # the sticks (autopilot.navigation.manual)
            self.setpoints.run(ManualTask(MANUAL_KINDS[mode], start, self.setpoints,
                                          lambda: self._settings))
        elif mode is Mode.HOLD:
            nav.loiter(start)
        elif mode is Mode.TAKEOFF:
            nav.takeoff(altitude, start)
        elif mode is Mode.LAND:
            nav.land(start)
        elif mode is Mode.RETURN:
            nav.return_to_launch(start)
        elif mode is Mode.MISSION:
            if not nav.start_mission(start, self.landed):
                self._enter(Mode.HOLD)
        elif mode is Mode.OFFBOARD and self.setpoints.attitude is not None:
            self.setpoints.attitude.restart()  # the streamed attitude target, flown from here
            self.setpoints.stop()
        elif mode is Mode.OFFBOARD:  # the streamed target, followed from here
            self.setpoints.follow_offboard(start, self._settings.limits)
        elif mode is Mode.FOLLOW:  # Follow Me: the FOLLOW_TARGET target
            nav.follow(start)
