"""Telemetry: the messages a ground station expects from a PX4 vehicle, at rates it can change
with SET_MESSAGE_INTERVAL and one-off with MAV_CMD_REQUEST_MESSAGE.

Rates run on the wall clock (a ground station lives in wall time), so a lockstep run faster
than real time sends fewer messages per simulated second, never more per wall second. Each
stream keeps its phase (the next message is due one interval after the last was due, not after
it went out), so a requested rate is the delivered rate although the server ticks only every
few milliseconds.

Builders give integer fields as real numbers in the field's units (``lat * 1e7`` for degE7,
``speed * 100`` for cm/s): ``autopilot.gcs.wire.fit`` rounds and clamps them when the message
is packed, so no state, however far out of range, can crash an encoder (a NaN state skips the
message).
"""

from __future__ import annotations

import functools
import hashlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from autopilot.battery import Battery, rotor_power
from autopilot.commander.events import EventQueue
from autopilot.commander.interface import MANUAL_MODES, Mode, VehicleStatus
from autopilot.commander.land_detector import LandedState
from autopilot.estimation.interface import VehicleEstimate
from autopilot.failure_injection import BATTERY_WRONG_REMAINING, OFF, WRONG
from autopilot.flight_stack import FlightStack
from autopilot.gcs.imu_stream import BUILDERS as IMU_BUILDERS
from autopilot.gcs.imu_stream import IMU_MESSAGES, ImuStream
from sitl import __version__
from sitl_common.frames import Home, flip, flip_euler, flip_quaternion, heading_deg
from sitl_common.samples import GpsSample, ImuSample

FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255  # "1.14.0 release", as PX4 encodes
MAV_LANDED_STATE = {
    LandedState.ON_GROUND: M.MAV_LANDED_STATE_ON_GROUND,
    LandedState.IN_AIR: M.MAV_LANDED_STATE_IN_AIR,
    LandedState.TAKEOFF: M.MAV_LANDED_STATE_TAKEOFF,
    LandedState.LANDING: M.MAV_LANDED_STATE_LANDING,
}


@dataclass
class VehicleView:
    """What the ground-station face reads: the vehicle status (never the commander itself),
    its events, the flight stack's estimate, fix, battery and throttle, and the link's
    health."""

    home: Home
    stack: FlightStack
    sensors_ok: bool = False  # HIL_SENSOR arriving (set by the runner from the wall clock)

    @property
    def status(self) -> VehicleStatus:
        return self.stack.commander.status

    @property
    def events(self) -> EventQueue:
        """What happened, for STATUSTEXT (the server drains it)."""
        return self.stack.commander.events

    @property
    def battery(self) -> Battery:
        """The pack as reported: with a ``wrong`` battery failure injected, one with
        BATTERY_WRONG_REMAINING left (``autopilot.failure_injection``)."""
        b = self.stack.battery
        if self.stack.faults.battery == WRONG:
            return Battery(b.cells, b.capacity_mah, b.efficiency,
                           b.capacity_mah * (1.0 - BATTERY_WRONG_REMAINING))
        return b

    @property
    def battery_off(self) -> bool:
        """A battery ``off`` failure: nothing is reported of the pack."""
        return bool(self.stack.faults.battery == OFF)

    @property
    def state(self) -> VehicleEstimate | None:
        return self.stack.state

    @property
    def gps(self) -> GpsSample | None:
        return self.stack.gps

    @property
    def sim_time(self) -> float:
        return self.stack.time

    @property
    def rotor_fraction(self) -> float:
        return self.stack.rotor_fraction


SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | M.MAV_SYS_STATUS_SENSOR_GPS)
CONTROL = (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | M.MAV_SYS_STATUS_SENSOR_BATTERY)


def _ms(v: VehicleView) -> int:
    return int(v.sim_time * 1000) & 0xFFFFFFFF


def heartbeat(v: VehicleView) -> M.MAVLink_message:
    c = v.status
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    if c.mode is Mode.ORBIT:  # PX4: guided, not auto
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
    elif c.mode in MANUAL_MODES:
        base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    else:
        base |= M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_AUTO_ENABLED
    if c.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                       c.mode.custom_mode, system_status(c), 3)


def system_status(c: VehicleStatus) -> int:
    """HEARTBEAT.system_status as PX4's HEARTBEAT stream sets it: FLIGHT_TERMINATION after a
    termination or lockdown (until the autopilot restarts), CRITICAL while armed with a
    failure the failsafe acts on (here the failure detector's attitude failure, which only
    warns with CBRK_FLIGHTTERM), ACTIVE armed, STANDBY disarmed."""
    if c.terminated:
        return int(M.MAV_STATE_FLIGHT_TERMINATION)
    if c.armed:
        return int(M.MAV_STATE_CRITICAL if c.failure else M.MAV_STATE_ACTIVE)
    return int(M.MAV_STATE_STANDBY)


def sys_status(v: VehicleView) -> M.MAVLink_message:
    """SYS_STATUS: the simulated sensors, the control loops, the estimator (AHRS, healthy while
    the estimate may be flown on) and the pre-arm check."""
    present = SENSORS | CONTROL | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_AHRS
    healthy = (SENSORS if v.sensors_ok else 0) | CONTROL
    if v.stack.estimator.status.healthy:
        healthy |= M.MAV_SYS_STATUS_AHRS
    if v.status.pre_flight_checks_pass:
        healthy |= M.MAV_SYS_STATUS_PREARM_CHECK
    if v.gps is None:
        healthy &= ~M.MAV_SYS_STATUS_SENSOR_GPS
    b = v.battery
    voltage, current, remaining = ((65535, -1, -1) if v.battery_off else
                                   (b.voltage * 1000, b.current(_rotor_power(v)) * 100,
                                    b.remaining * 100))
    return M.MAVLink_sys_status_message(
        present, present, healthy, 200, voltage, current, remaining, 0, 0, 0, 0, 0, 0,
    )


def estimator_status(v: VehicleView) -> M.MAVLink_message:
    """ESTIMATOR_STATUS: PX4's estimator flags, innovation test ratios and accuracies."""
    s = v.stack.estimator.status

    def finite(x: float) -> float:
        return x if math.isfinite(x) else 0.0

    return M.MAVLink_estimator_status_message(
        int(v.sim_time * 1e6), s.flags, finite(s.vel_ratio), finite(s.pos_horiz_ratio),
        finite(s.pos_vert_ratio), finite(s.mag_ratio), 0.0, 0.0, finite(s.pos_horiz_accuracy),
        finite(s.pos_vert_accuracy))


def _rotor_power(v: VehicleView) -> float:
    return rotor_power(v.rotor_fraction, v.status.armed)


def attitude(v: VehicleView) -> M.MAVLink_message | None:
    s = v.state
    if s is None:
        return None
    roll, pitch, yaw = flip_euler(*s.euler)
    p, q, r = flip(s.angular_rate)
    return M.MAVLink_attitude_message(_ms(v), roll, pitch, yaw, p, q, r)


def attitude_quaternion(v: VehicleView) -> M.MAVLink_message | None:
    s = v.state
    if s is None:
        return None
    p, q, r = flip(s.angular_rate)
    return M.MAVLink_attitude_quaternion_message(_ms(v), *flip_quaternion(s.attitude), p, q, r,
                                                 [0.0, 0.0, 0.0, 0.0])


def local_position_ned(v: VehicleView) -> M.MAVLink_message | None:
    s = v.state
    if s is None:
        return None
    return M.MAVLink_local_position_ned_message(_ms(v), *flip(s.position), *flip(s.velocity))


def global_position_int(v: VehicleView) -> M.MAVLink_message | None:
    s = v.state
    if s is None:
        return None
    lat, lon, alt = v.home.to_geodetic(s.position)
    vn, ve, vd = flip(s.velocity)
    return M.MAVLink_global_position_int_message(
        _ms(v), float(lat) * 1e7, float(lon) * 1e7, float(alt) * 1000, s.position[2] * 1000,
        vn * 100, ve * 100, vd * 100, _centidegrees(heading_deg(s.euler[2])),
    )


def _centidegrees(heading: float) -> int:
    """A compass heading in cdeg, 0..35999, or UINT16_MAX ("unknown") if it is not finite."""
    return round(heading * 100) % 36000 if math.isfinite(heading) else 65535


def gps_raw_int(v: VehicleView) -> M.MAVLink_message | None:
    g = v.gps
    if g is None:
        return None
    vn, ve, vd = flip(g.velocity)
    speed = math.hypot(vn, ve)
    cog = _centidegrees(math.degrees(math.atan2(ve, vn)) % 360) if speed > 0.05 else 65535
    return M.MAVLink_gps_raw_int_message(
        g.time_usec, g.fix_type, g.lat_deg * 1e7, g.lon_deg * 1e7, g.alt_m * 1000, 30, 40,
        speed * 100, cog, g.satellites,
    )


def home_position(v: VehicleView) -> M.MAVLink_message:
    h = v.home
    return M.MAVLink_home_position_message(
        h.lat_deg * 1e7, h.lon_deg * 1e7, h.alt_m * 1000, 0.0, 0.0, 0.0,
        [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(v.sim_time * 1e6),
    )


def extended_sys_state(v: VehicleView) -> M.MAVLink_message:
    return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED,
                                                MAV_LANDED_STATE[v.status.landed_state])


def vfr_hud(v: VehicleView) -> M.MAVLink_message | None:
    s = v.state
    if s is None:
        return None
    speed = math.hypot(s.velocity[0], s.velocity[1])
    heading = heading_deg(s.euler[2])
    degrees = round(heading) % 360 if math.isfinite(heading) else 0
    return M.MAVLink_vfr_hud_message(speed, speed, degrees, 100 * v.rotor_fraction,
                                     v.home.alt_m + s.position[2], s.velocity[2])


def battery_status(v: VehicleView) -> M.MAVLink_message | None:
    if v.battery_off:
        return None  # a battery ``off`` failure: not sent
    b = v.battery
    cells = [b.cell_voltage * 1000] * b.cells + [65535] * (10 - b.cells)
    return M.MAVLink_battery_status_message(
        0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
        b.current(_rotor_power(v)) * 100, b.consumed_mah, -1, b.remaining * 100,
    )


def system_time(v: VehicleView) -> M.MAVLink_message:
    return M.MAVLink_system_time_message(int(time.time() * 1e6), _ms(v))


def autopilot_version(capabilities: int) -> M.MAVLink_message:
    """AUTOPILOT_VERSION as PX4 fills it: the git hash in flight_custom_version and
    middleware_custom_version (``software_hash``), the OS's zero."""
    git = software_hash()
    return M.MAVLink_autopilot_version_message(
        capabilities, FLIGHT_SW_VERSION, 0, 0, 0, git, git, b"\0" * 8, 0, 0,
        0x4853_4D4F_5349_544C,  # "HSMOSITL"
    )


@functools.cache
def software_hash() -> bytes:
    """The first 8 bytes of this software's git commit hash, packed as PX4 packs its own
    (``px4_firmware_version_binary``: the hash's first 16 hex digits as a uint64, sent
    little-endian), so QGroundControl and MAVSDK (``flight_sw_git_hash``) show them back as
    the hash's hex. Outside a git checkout (an installed wheel): a hash of the version."""
    text = _git_head() or hashlib.sha1(f"hsmo-sitl {__version__}".encode()).hexdigest()
    return int(text[:16], 16).to_bytes(8, "little")


def _git_head() -> str | None:
    """The checkout's HEAD commit (40 hex digits) read from its git files (a worktree's
    ``.git`` file too), or None where there is no repository. Files, not a git process: the
    autopilot starts no program to say its version."""
    root = Path(__file__).resolve().parents[2]
    try:
        git = root / ".git"
        if git.is_file():  # a worktree: "gitdir: <path>", refs in its common dir
            git = Path(git.read_text().removeprefix("gitdir:").strip())
        common = git / (git / "commondir").read_text().strip() if (
            git / "commondir").exists() else git
        head = (git / "HEAD").read_text().strip()
        if head.startswith("ref:"):
            ref = head.removeprefix("ref:").strip()
            loose = common / ref
            head = loose.read_text().strip() if loose.exists() else _packed(common, ref)
    except (OSError, UnicodeDecodeError):
        return None
    return head if len(head) == 40 and _is_hex(head) else None


def _packed(common: Path, ref: str) -> str:
    """A ref's commit from ``packed-refs`` ("" when it is not there)."""
    for line in (common / "packed-refs").read_text().splitlines():
        commit, _, name = line.partition(" ")
        if name == ref:
            return commit
    return ""


def _is_hex(text: str) -> bool:
    return all(c in "0123456789abcdef" for c in text)


Builder = Callable[[VehicleView], M.MAVLink_message | None]


def _latest_imu(build: Callable[[ImuSample], M.MAVLink_message]) -> Builder:
    """A builder of ``build`` from the flight stack's latest IMU sample (None before one)."""
    def latest(v: VehicleView) -> M.MAVLink_message | None:
        sample = v.stack.imu
        return None if sample is None else build(sample)
    return latest

def orbit_execution_status(v: VehicleView) -> M.MAVLink_message | None:
    """ORBIT_EXECUTION_STATUS while in Orbit, as PX4's FlightTaskOrbit reports it: the signed
    radius (> 0 clockwise), MAV_FRAME_GLOBAL, the centre in degE7 and its altitude AMSL."""
    orbit = v.status.orbit
    if orbit is None:
        return None
    lat, lon, alt = v.home.to_geodetic(orbit.centre)
    return M.MAVLink_orbit_execution_status_message(
        int(v.sim_time * 1e6), orbit.signed_radius, M.MAV_FRAME_GLOBAL, round(lat * 1e7),
        round(lon * 1e7), alt)

# message id -> (builder, default interval in seconds; 0 = only on request)
STREAMS: dict[int, tuple[Builder, float]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: (heartbeat, 1.0),
    M.MAVLINK_MSG_ID_SYS_STATUS: (sys_status, 1.0),
    M.MAVLINK_MSG_ID_ATTITUDE: (attitude, 0.1),
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: (attitude_quaternion, 0.1),
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: (local_position_ned, 0.1),
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: (global_position_int, 0.2),
    M.MAVLINK_MSG_ID_GPS_RAW_INT: (gps_raw_int, 0.5),
    M.MAVLINK_MSG_ID_HOME_POSITION: (home_position, 2.0),
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: (extended_sys_state, 0.5),
    M.MAVLINK_MSG_ID_VFR_HUD: (vfr_hud, 0.25),
    M.MAVLINK_MSG_ID_BATTERY_STATUS: (battery_status, 1.0),
    M.MAVLINK_MSG_ID_SYSTEM_TIME: (system_time, 1.0),
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: (estimator_status, 1.0),
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: (orbit_execution_status, 0.5),  # PX4: 2 Hz
}


class Telemetry:
    """Sends each stream at its interval; intervals are per vehicle (as PX4 does per link)."""

    def __init__(self, view: VehicleView, extra: dict[int, Builder] | None = None) -> None:
        self.view = view
        self.builders: dict[int, Builder] = {k: b for k, (b, _) in STREAMS.items()}
        self.builders.update(extra or {})
        self.intervals: dict[int, float] = {k: i for k, (_, i) in STREAMS.items()}
        self._next: dict[int, float] = {}
        self.failures = 0  # builder calls that raised
        self.imu = ImuStream()  # HIGHRES_IMU and SCALED_IMU, from every IMU sample
        self.imu_samples: list[ImuSample] = []  # the samples the last ``due`` took
        for msg_id, build in IMU_BUILDERS.items():  # one-offs (REQUEST_MESSAGE): the last
            self.builders.setdefault(msg_id, _latest_imu(build))

    def set_interval(self, msg_id: int, interval_us: float) -> str | None:
        """MAV_CMD_SET_MESSAGE_INTERVAL semantics: -1 stops, 0 restores the default."""
        if msg_id not in self.builders:
            return f"message {msg_id} is not one this vehicle sends"
        if msg_id in IMU_MESSAGES:  # from every sample, up to the sensor rate
            if interval_us < -1:
                return f"interval {interval_us} us is not valid"
            self.imu.set_interval(msg_id, interval_us)
            return None
        if interval_us == -1:
            self.intervals[msg_id] = 0.0
        elif interval_us == 0:
            self.intervals[msg_id] = STREAMS.get(msg_id, (None, 0.0))[1]
        elif interval_us > 0:
            self.intervals[msg_id] = max(interval_us * 1e-6, 0.01)  # at most 100 Hz
        else:
            return f"interval {interval_us} us is not valid"
        self._next.pop(msg_id, None)
        return None

    def build(self, msg_id: int) -> M.MAVLink_message | None:
        """The message now, or None (no builder, nothing to say yet, or the builder failed:
        counted in ``failures``, and the vehicle flies on)."""
        builder = self.builders.get(msg_id)
        if builder is None:
            return None
        try:
            return builder(self.view)
        except Exception:  # a state no builder foresaw must cost one message, not the vehicle
            self.failures += 1
            return None

    def due(self, now: float) -> list[M.MAVLink_message]:
        """The messages whose interval has elapsed at wall time ``now``.

        The next one is due an interval after this one was due (the phase is kept); after a
        stall of more than an interval it is due at once, so at most one catches up.
        """
        self.imu_samples = samples = self.imu.drain()
        out = self.imu.messages(samples) if samples else []
        for msg_id, interval in self.intervals.items():
            if interval <= 0:
                continue
            due_at = self._next.get(msg_id, now)
            if now < due_at:
                continue
            self._next[msg_id] = max(due_at + interval, now)
            msg = self.build(msg_id)
            if msg is not None:
                out.append(msg)
        return out
