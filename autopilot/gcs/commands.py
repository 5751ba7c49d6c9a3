"""COMMAND_LONG / COMMAND_INT, SET_MODE and offboard setpoints -> the command port's calls.

Every command is answered with exactly one COMMAND_ACK to the system and component that sent it;
a refusal also goes out as a STATUSTEXT saying why. Commands this vehicle does not know are
answered MAV_RESULT_UNSUPPORTED, never with silence. Every parameter is checked before the
command port is called (``autopilot.gcs.checks``): a value that is not finite, off the globe or
outside the vehicle's limits is MAV_RESULT_DENIED and changes nothing.

DO_REPOSITION follows PX4: param1 ground speed (<= 0 or NaN: unchanged), param4 yaw in
radians (NaN: unchanged), lat/lon NaN (COMMAND_INT: x and y both INT32_MAX) unchanged, altitude
NaN unchanged; COMMAND_INT honours its frame (GLOBAL AMSL, GLOBAL_RELATIVE_ALT above home),
COMMAND_LONG is AMSL.

DO_ORBIT follows PX4's FlightTaskOrbit: param1 radius in m (> 0 clockwise seen from above;
NaN: unchanged), param2 tangential speed in m/s (NaN: unchanged), param3 ORBIT_YAW_BEHAVIOUR
(NaN: unchanged; RC_CONTROLLED, the sticks turning the yaw, is refused), param5/6 the centre as for
DO_REPOSITION, param7 its altitude AMSL whatever the frame (PX4 reads it so, and MAVSDK sends
an AMSL altitude in COMMAND_INT's default GLOBAL_RELATIVE_ALT frame); NaN: unchanged, and for a
first orbit the vehicle's own position. In the air only.

MANUAL_CONTROL follows PX4's mavlink receiver: x (pitch, forward +), y (roll, right +) and r
(yaw, clockwise +) over 1000, z (throttle) over 1000 in [0, 1] as MAVSDK sends it; a target
other than 0 or this system is ignored. An axis outside +-1000 (the int16 fields reach +-32767;
MAVLink's INT16_MAX "axis unused" among them) is centred, as PX4's current receiver leaves it at
0 (``math::isInRange``; the throttle's 0 is mid-stick); z in [-1000, 0) is the lowest throttle.
With COM_RC_IN_MODE 0 (RC only: there is no RC here) or 4 (no stick input)
MANUAL_CONTROL is ignored, said once a second.

FOLLOW_TARGET (Follow Me's target, ``autopilot.navigation.follow``) is read as PX4's receiver
reads it: lat/lon in degE7, alt AMSL, vel NED. est_capabilities must have the POS bit (else the
message is dropped); the velocity is used when the VEL bit is set, or when it is not zero
(MAVSDK sends a known velocity without the bit; MAVLink's "(0, 0, 0) for unknown"). A position
off the globe or beyond GF_MAX_HOR_DIST, an altitude or velocity that is not finite, is dropped
with a STATUSTEXT (at most once a second per reason); the target then stays where it was.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from autopilot.commander.interface import CommandPort, Mode
from autopilot.failure_injection import LINK, OK, Fault, problem
from autopilot.gcs import link
from autopilot.gcs.calibration import GyroCalibration, LevelCalibration
from autopilot.gcs.checks import (
    WORLD_HEIGHT,
    GlobalTarget,
    altitude_limit,
    coordinates,
    distance_limit,
    global_target,
    inside_limits,
    number,
)
from autopilot.gcs.link import Outbox, Peer
from autopilot.gcs.offboard import attitude_target, offboard_setpoint
from autopilot.gcs.telemetry import Telemetry, autopilot_version, software_hash
from autopilot.navigation.follow import flown_height
from autopilot.navigation.manual import CENTRED, Sticks
from autopilot.navigation.orbit import YawBehaviour
from autopilot.settings import RC_IN_MODES_WITHOUT_STICKS
from sitl_common.frames import Home, flip, yaw_from_ned
from sitl_common.quaternions import Vector3

FORCE_MAGIC = 21196  # param2 of ARM_DISARM that forces it, as in PX4
REFUSAL_REPEAT = 1.0  # s between two STATUSTEXTs giving the same offboard refusal
BELOW_HOME_TOLERANCE_M = 0.5  # a takeoff target further below home is refused, not "default"
FOLLOW_POS, FOLLOW_VEL = 1 << 0, 1 << 1  # FOLLOW_TARGET est_capabilities bits


def manual_sticks(msg: M.MAVLink_message) -> Sticks:
    """A MANUAL_CONTROL's axes as PX4 reads them (module docstring): outside +-1000 centred."""
    def axis(value: int) -> float:
        return value / 1000.0 if -1000 <= value <= 1000 else 0.0

    throttle = max(msg.z, 0) / 1000.0 if -1000 <= msg.z <= 1000 else CENTRED.throttle
    return Sticks(axis(msg.x), axis(msg.y), throttle, axis(msg.r))


def whole(value: float, default: int = 0) -> int:
    """A command parameter as an integer; NaN (MAVSDK's "unused") and infinities -> default."""
    return round(value) if math.isfinite(value) else default


class CommandHandler:
    """Turns a ground station's commands into calls of the command port ``commands``, after
    checking them against the vehicle status (``telemetry``'s view) and the limits."""

    def __init__(self, commands: CommandPort, telemetry: Telemetry, outbox: Outbox, home: Home,
                 set_mission_current: Callable[[int, bool], bool] | None = None,
                 param_storage: Callable[[bool], str | None] | None = None) -> None:
        self.port = commands
        self.status = telemetry.view.status
        self.telemetry = telemetry
        self.outbox = outbox
        self.home = home
        self.set_mission_current = set_mission_current
        self.param_storage = param_storage
        self.capabilities = 0
        self.calibration: GyroCalibration | None = None  # the server's (None: none offered)
        self.level_calibration: LevelCalibration | None = None  # the server's, likewise
        self.unmute: Callable[[], None] | None = None  # the link back at once (its ACK heard)
        software_hash()  # found once now (a git call), not while a request waits
        self._last_refusal: dict[str, float] = {}  # offboard refusal text -> when it was said
        self._after_ack: list[tuple[Peer, M.MAVLink_message]] = []  # replies that follow the ACK
        self._handlers: dict[int, Callable[[M.MAVLink_message, Peer, bool], tuple[int, str]]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: lambda m, p, i: self._result(self.port.land()),
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                lambda m, p, i: self._result(self.port.return_to_launch()),
            M.MAV_CMD_MISSION_START: self._mission_start,
            M.MAV_CMD_DO_REPOSITION: self._reposition,
            M.MAV_CMD_DO_CHANGE_SPEED: self._change_speed,
            M.MAV_CMD_DO_ORBIT: self._orbit,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
            M.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_current,
            M.MAV_CMD_PREFLIGHT_STORAGE: self._storage,
            M.MAV_CMD_PREFLIGHT_CALIBRATION: self._calibrate,
            M.MAV_CMD_INJECT_FAILURE: self._inject_failure,
        }

    # --- dispatch ----------------------------------------------------------------------------

    def handle_command(self, msg: M.MAVLink_message, peer: Peer) -> None:
        is_int = msg.get_msgId() == M.MAVLINK_MSG_ID_COMMAND_INT
        handler = self._handlers.get(msg.command)
        if handler is None:
            result, reason = M.MAV_RESULT_UNSUPPORTED, ""
        else:
            try:
                result, reason = handler(msg, peer, is_int)
            except (ValueError, OverflowError) as exc:
                result, reason = M.MAV_RESULT_DENIED, f"bad parameter: {exc}"
        self.outbox.reply(peer, M.MAVLink_command_ack_message(
            msg.command, result, 0, 0, peer.system_id, peer.component_id))
        for to, reply in self._after_ack:
            self.outbox.reply(to, reply)
        self._after_ack.clear()
        if reason:
            self.outbox.statustext(M.MAV_SEVERITY_WARNING if result != M.MAV_RESULT_ACCEPTED
                                   else M.MAV_SEVERITY_INFO, reason)

    def handle_set_mode(self, msg: M.MAVLink_message, peer: Peer) -> None:
        """The legacy SET_MODE message (MAVProxy may send it): same effect as DO_SET_MODE."""
        main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
        result, reason = self._mode(main, sub)
        if reason:
            self.outbox.statustext(M.MAV_SEVERITY_WARNING, reason)

    def handle_offboard(self, msg: M.MAVLink_message, peer: Peer, now: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (``autopilot.gcs.offboard``). A refused setpoint is
        dropped (the stream times out into Hold as PX4's does) and said at most once a second
        per reason, since clients stream them at 10-50 Hz."""
        state = self.status.estimate
        if state is None:
            self._refuse_offboard("Offboard: no vehicle state yet", now)
            return
        setpoint = offboard_setpoint(msg, state, self.status.settings)
        if isinstance(setpoint, str):
            self._refuse_offboard(setpoint, now)
            return
        self.port.offboard_setpoint(setpoint.position, setpoint.velocity, setpoint.yaw)

    def handle_attitude_target(self, msg: M.MAVLink_message, peer: Peer, now: float) -> None:
        """SET_ATTITUDE_TARGET (``autopilot.gcs.offboard.attitude_target``), with the same
        rules as a position target: a refused one is dropped and said at most once a second
        per reason; so is a note (a clamped thrust)."""
        if self.status.estimate is None:
            self._refuse_offboard("Offboard: no vehicle state yet", now)
            return
        target, note = attitude_target(msg)
        if target is not None:
            reason = self.port.offboard_attitude(target)
            if reason is not None:
                note = f"Offboard: {reason}"
        if note is not None:
            self._refuse_offboard(note, now)

    def handle_manual_control(self, msg: M.MAVLink_message, peer: Peer, now: float) -> None:
        """MANUAL_CONTROL (module docstring) -> the command port's ``manual_control``."""
        if msg.target not in (0, link.SYSTEM_ID):
            return
        mode = self.status.settings.rc_in_mode
        if mode in RC_IN_MODES_WITHOUT_STICKS:
            self._refuse_offboard(f"MANUAL_CONTROL ignored: COM_RC_IN_MODE is {mode} "
                                  "(1, 2 or 3 take a joystick over MAVLink)", now)
            return
        self.port.manual_control(manual_sticks(msg))

    def handle_follow_target(self, msg: M.MAVLink_message, now: float) -> None:
        """FOLLOW_TARGET (module docstring), checked at the door, to the command port."""
        if not msg.est_capabilities & FOLLOW_POS:
            self._refuse_offboard("Follow target: no position (est_capabilities POS bit)", now)
            return
        lat, lon = msg.lat * 1e-7, msg.lon * 1e-7
        reason = coordinates(lat, lon) or number(msg.alt, "altitude")
        if reason is None and abs(msg.alt - self.home.alt_m) > WORLD_HEIGHT:
            reason = f"altitude {msg.alt:.0f} m is outside the simulated world"
        velocity: Vector3 | None = None
        if reason is None and (msg.est_capabilities & FOLLOW_VEL or any(msg.vel)):
            velocity = flip(msg.vel)
            reason = None if all(math.isfinite(v) for v in velocity) else (
                f"velocity {tuple(msg.vel)} is not finite")
        position: Vector3 = (0.0, 0.0, 0.0)
        if reason is None:
            x, y, z = self.home.to_local(lat, lon, msg.alt)
            position = (float(x), float(y), float(z))
            settings = self.status.settings
            reason = distance_limit(position, settings) or altitude_limit(
                flown_height(position[2], settings), settings)  # where the vehicle flies
        if reason is not None:
            self._refuse_offboard(f"Follow target: {reason}", now)
            return
        self.port.follow_target(position, velocity)

    def _refuse_offboard(self, reason: str, now: float) -> None:
        if now - self._last_refusal.get(reason, -math.inf) < REFUSAL_REPEAT:
            return
        if len(self._last_refusal) > 64:  # reasons carry values: keep the memory bounded
            self._last_refusal.clear()
        self._last_refusal[reason] = now
        self.outbox.statustext(M.MAV_SEVERITY_WARNING, reason)

    # --- commands ----------------------------------------------------------------------------

    @staticmethod
    def _result(reason: str | None) -> tuple[int, str]:
        if reason is None:
            return M.MAV_RESULT_ACCEPTED, ""
        return M.MAV_RESULT_DENIED, reason

    def _arm_disarm(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """param1 1 arms, 0 disarms (anything else is refused, as PX4 does)."""
        if msg.param1 not in (0.0, 1.0):
            return M.MAV_RESULT_DENIED, f"Unsupported ARM_DISARM param1: {msg.param1}"
        force = whole(msg.param2) == FORCE_MAGIC
        if msg.param1 == 1.0:
            reason = self.port.arm(force)
            return self._result(None if reason is None else f"Arming denied: {reason}")
        reason = self.port.disarm(force)
        return self._result(None if reason is None else f"Disarming denied: {reason}")

    def _mode(self, main: int, sub: int) -> tuple[int, str]:
        mode = Mode.from_custom(main, sub)
        if mode is None:
            return M.MAV_RESULT_DENIED, f"Mode {main}.{sub} not available"
        reason = self.port.set_mode(mode)
        return self._result(None if reason is None else f"{mode.label} denied: {reason}")

    def _do_set_mode(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        if not whole(msg.param1) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED, "Only PX4 custom modes are supported"
        return self._mode(whole(msg.param2), whole(msg.param3))

    def _takeoff(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """NAV_TAKEOFF straight up to param7 (AMSL; COMMAND_INT: its frame's altitude; NaN or
        at most 0.5 m above home: MIS_TAKEOFF_ALT, as PX4). A given latitude and longitude
        must be valid; a multicopter here climbs where it stands."""
        target = global_target(msg, is_int, self.home, "Takeoff")
        if isinstance(target, str):
            return M.MAV_RESULT_DENIED, target
        altitude = target.altitude
        if altitude is not None and altitude < -BELOW_HOME_TOLERANCE_M:
            return M.MAV_RESULT_DENIED, (f"Takeoff denied: target {-altitude:.1f} m below "
                                         "home")  # on the ground and in the air alike
        if altitude is not None and altitude < 0.5:
            altitude = None  # PX4 treats a takeoff altitude at or below home as "default"
        if altitude is not None:
            reason = inside_limits((0.0, 0.0, altitude), self.status.settings)
            if reason is not None:
                return M.MAV_RESULT_DENIED, f"Takeoff denied: {reason}"
        if not self.status.armed:
            return M.MAV_RESULT_DENIED, "Takeoff denied: not armed"
        return self._result(self.port.takeoff(altitude))

    def _mission_start(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        first = whole(msg.param1, -1)  # NaN: from the current item, as PX4 does
        reason = self.port.start_mission(first if first >= 0 else None)
        return self._result(None if reason is None else f"Mission start denied: {reason}")

    def _reposition(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """DO_REPOSITION with PX4's semantics (module docstring), checked against the limits
        before anything changes."""
        c, state = self.port, self.status.estimate
        if state is None:
            return M.MAV_RESULT_DENIED, "Reposition denied: no state"
        target = global_target(msg, is_int, self.home, "Reposition")
        if isinstance(target, str):
            return M.MAV_RESULT_DENIED, target
        for value, name in ((msg.param1, "speed"), (msg.param4, "yaw")):
            reason = None if math.isnan(value) else number(value, name)
            if reason is not None:
                return M.MAV_RESULT_DENIED, f"Reposition: {reason}"
        position = self._local(target, state.position)
        reason = inside_limits(position, self.status.settings)
        if reason is not None:
            return M.MAV_RESULT_DENIED, f"Reposition denied: {reason}"
        if msg.param1 > 0:
            reason = c.change_speed(float(msg.param1))
            if reason is not None:
                return M.MAV_RESULT_DENIED, f"Reposition denied: {reason}"
        yaw = None if math.isnan(msg.param4) else yaw_from_ned(msg.param4)
        if yaw is None and target.lat is None and target.lon is None and target.altitude is None:
            # QGroundControl's pause (every coordinate and the yaw NaN): nothing changes but the
            # motion, so stop where the brake ends (PX4 holds at its current position) instead
            # of flying back to where the pause came
            return self._result(c.reposition(None, None))
        return self._result(c.reposition(position, yaw))

    def _local(self, target: GlobalTarget, here: Vector3) -> Vector3:
        """The paper-frame position of a global target, its unchanged parts from ``here``."""
        x, y = here[0], here[1]
        if target.lat is not None and target.lon is not None:
            x, y, _ = self.home.to_local(target.lat, target.lon, self.home.alt_m)
        z = here[2] if target.altitude is None else target.altitude
        return (float(x), float(y), float(z))

    def _orbit(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """DO_ORBIT (module docstring), every parameter checked before anything changes."""
        state = self.status.estimate
        if state is None:
            return M.MAV_RESULT_DENIED, "Orbit denied: no state"
        target = global_target(msg, is_int, self.home, "Orbit")
        if isinstance(target, str):
            return M.MAV_RESULT_DENIED, target
        for value, name in ((msg.param1, "radius"), (msg.param2, "speed"), (msg.param3, "yaw")):
            reason = None if math.isnan(value) else number(value, name)
            if reason is not None:
                return M.MAV_RESULT_DENIED, f"Orbit: {reason}"
        if msg.param1 == 0:
            return M.MAV_RESULT_DENIED, "Orbit: radius 0 has no direction"
        if msg.param2 < 0:
            return M.MAV_RESULT_DENIED, f"Orbit: speed {msg.param2} m/s is negative"
        yaw = None
        if not math.isnan(msg.param3):
            if msg.param3 not in [b.value for b in YawBehaviour]:
                return M.MAV_RESULT_DENIED, f"Orbit: yaw behaviour {msg.param3:g} is unknown"
            yaw = YawBehaviour(int(msg.param3))
        if target.altitude is not None:  # AMSL in every frame, as PX4's FlightTaskOrbit
            target = GlobalTarget(target.lat, target.lon,
                                  (msg.z if is_int else msg.param7) - self.home.alt_m)
        centre = self._local(target, state.position)
        given = target.lat is not None or target.altitude is not None
        reason = inside_limits(centre, self.status.settings) if given else None
        if reason is not None:
            return M.MAV_RESULT_DENIED, f"Orbit denied: {reason}"
        reason = self.port.orbit(
            None if math.isnan(msg.param1) else float(msg.param1),
            None if math.isnan(msg.param2) else float(msg.param2), yaw,
            None if target.lat is None else (centre[0], centre[1]),
            None if target.altitude is None else centre[2])
        return self._result(None if reason is None else f"Orbit denied: {reason}")

    def _change_speed(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """DO_CHANGE_SPEED param2 in m/s; -1: no change (MAVLink). NaN is refused: MAVLink gives
        param2 no NaN meaning."""
        if msg.param2 == -1:
            return M.MAV_RESULT_ACCEPTED, ""
        reason = number(msg.param2, "speed")
        if reason is not None:
            return M.MAV_RESULT_DENIED, f"Change speed: {reason}"
        return self._result(self.port.change_speed(float(msg.param2)))

    def _request_message(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        msg_id = whole(msg.param1, -1)
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._send_version(peer)
            return M.MAV_RESULT_ACCEPTED, ""
        reply = self.telemetry.build(msg_id)
        if reply is None:
            return M.MAV_RESULT_UNSUPPORTED, ""
        self._after_ack.append((peer, reply))
        return M.MAV_RESULT_ACCEPTED, ""

    def _set_interval(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        reason = self.telemetry.set_interval(whole(msg.param1, -1), whole(msg.param2, 0))
        return (M.MAV_RESULT_ACCEPTED, "") if reason is None else (M.MAV_RESULT_DENIED, reason)

    def _capabilities(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        self._send_version(peer)
        return M.MAV_RESULT_ACCEPTED, ""

    def _set_current(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        if self.set_mission_current is None:
            return M.MAV_RESULT_UNSUPPORTED, ""
        seq = whole(msg.param1, -1)
        ok = self.set_mission_current(seq, whole(msg.param2) == 1)
        return (M.MAV_RESULT_ACCEPTED, "") if ok else (M.MAV_RESULT_DENIED,
                                                       f"No mission item {seq}")

    def _storage(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """MAV_CMD_PREFLIGHT_STORAGE param1: 0 = load parameters from the file, 1 = save."""
        action = whole(msg.param1, -1)
        if self.param_storage is None or action not in (0, 1):
            return M.MAV_RESULT_UNSUPPORTED, ""
        reason = self.param_storage(action == 1)
        if reason is None:
            return M.MAV_RESULT_ACCEPTED, "Parameters saved" if action == 1 else "Parameters loaded"
        return M.MAV_RESULT_FAILED, reason

    def _calibrate(self, msg: M.MAVLink_message, peer: Peer, is_int: bool) -> tuple[int, str]:
        """MAV_CMD_PREFLIGHT_CALIBRATION: param1 = 1 alone runs the gyro calibration, param5 =
        2 alone the level horizon (PX4's board-offset calibration; ``autopilot.gcs.
        calibration``), one at a time; the accelerometer (6 orientations), magnetometer and the
        rest need a vehicle someone turns over: UNSUPPORTED."""
        values = [whole(v) for v in (msg.param1, msg.param2, msg.param3, msg.param4,
                                     msg.param5, msg.param6, msg.param7)]
        gyro, level = self.calibration, self.level_calibration
        chosen = (gyro if values == [1, 0, 0, 0, 0, 0, 0] else
                  level if values == [0, 0, 0, 0, 2, 0, 0] else None)
        if chosen is None:
            return M.MAV_RESULT_UNSUPPORTED, ("[cal] only gyro (param1 = 1) and level (param5 = "
                                              "2) calibrations are simulated")
        if any(c is not None and c is not chosen and c.running for c in (gyro, level)):
            return M.MAV_RESULT_TEMPORARILY_REJECTED, "[cal] calibration refused: one is running"
        return chosen.start()

    def _send_version(self, peer: Peer) -> None:
        self._after_ack.append((peer, autopilot_version(self.capabilities)))

    def _inject_failure(self, msg: M.MAVLink_message, peer: Peer, is_int: bool
                        ) -> tuple[int, str]:
        """MAV_CMD_INJECT_FAILURE (param1 FAILURE_UNIT, param2 FAILURE_TYPE, param3 instance, 0
        all; param4 the value of a ``wrong`` motor or GPS, NaN or 0 its default:
        ``autopilot.failure_injection``): DENIED while SYS_FAILURE_EN is 0, as PX4's commander
        answers; UNSUPPORTED for what is not simulated; else in force from the next step."""
        if not self.status.settings.failure_injection:
            return M.MAV_RESULT_DENIED, "Failure injection disabled (SYS_FAILURE_EN 0)"
        value = math.nan if not math.isfinite(msg.param4) or msg.param4 == 0 else msg.param4
        fault = Fault(0.0, whole(msg.param1, -1), whole(msg.param2, -1), whole(msg.param3), value)
        stack = self.telemetry.view.stack
        reason = problem(fault.unit, fault.type, fault.instance, fault.value,
                         len(stack.model.rotors))
        if reason is not None:
            return M.MAV_RESULT_UNSUPPORTED, f"Failure injection: {reason}"
        stack.inject(fault)
        if fault.unit == LINK and fault.type == OK and self.unmute is not None:
            self.unmute()  # muted from the next tick on; back now, so this ACK is heard
        return M.MAV_RESULT_ACCEPTED, ""
