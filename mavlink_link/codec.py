"""The HIL message codec: typed values in the paper frame <-> MAVLink messages in NED/FRD.

This is the MAVLink boundary of the simulator link (DESIGN.md, "The simulator link"); the frame
flip happens here and nowhere else (through :mod:`sitl.common.frames`).

Per physics step the plant sends, in one datagram, ODOMETRY and HIL_STATE_QUATERNION (ground
truth), HIL_GPS when a fix is due, and HIL_SENSOR last. ODOMETRY is there because
HIL_STATE_QUATERNION carries position as integer 1e-7 degrees (about 1.1 cm) and velocity as
integer cm/s: too coarse for the millimetre steady-state errors the paper reports, so the
truth estimator reads the float32 ODOMETRY (local NED, as PX4's external-vision input).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from sitl.common.frames import Home, Quaternion, Vector3, flip, flip_quaternion

# HIL_SENSOR fields_updated bits, PX4's grouping: accel 0-2, gyro 3-5, mag 6-8, baro 9, 11, 12.
SENSOR_ACCEL = 0b111
SENSOR_GYRO = 0b111 << 3
SENSOR_MAG = 0b111 << 6
SENSOR_BARO = (1 << 9) | (1 << 11) | (1 << 12)
SENSOR_ALL = SENSOR_ACCEL | SENSOR_GYRO | SENSOR_MAG | SENSOR_BARO

_NAN_COVARIANCE = [math.nan] + [0.0] * 20  # MAVLink: first element NaN = covariance unknown


@dataclass(frozen=True)
class ImuSample:
    """What HIL_SENSOR carries, in body FLU: specific force, rates, field, barometer."""

    time_usec: int
    specific_force: Vector3  # m/s^2
    angular_rate: Vector3  # rad/s
    magnetic_field: Vector3  # gauss
    pressure_hpa: float
    pressure_altitude: float  # m
    temperature: float  # deg C
    fields_updated: int = SENSOR_ALL


@dataclass(frozen=True)
class TruthSample:
    """The true vehicle state: position/velocity (NWU), attitude (FLU->NWU), rates (FLU)."""

    time_usec: int
    position: Vector3
    velocity: Vector3
    attitude: Quaternion
    angular_rate: Vector3
    acceleration: Vector3 = (0.0, 0.0, 0.0)  # world, m/s^2 (HIL_STATE_QUATERNION only)


@dataclass(frozen=True)
class GpsSample:
    """A GPS fix: geodetic position and NWU velocity."""

    time_usec: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    velocity: Vector3
    satellites: int = 12
    fix_type: int = 3  # 3D fix


@dataclass(frozen=True)
class ActuatorCommand:
    """HIL_ACTUATOR_CONTROLS: rotor i+1 speed as omega_i / omega_max in [0, 1]."""

    time_usec: int
    rotor_fractions: tuple[float, float, float, float]
    armed: bool
    lockstep: bool = True


def encode_imu(s: ImuSample) -> mavlink.MAVLink_message:
    f, w, m = flip(s.specific_force), flip(s.angular_rate), flip(s.magnetic_field)
    return mavlink.MAVLink_hil_sensor_message(
        s.time_usec, f[0], f[1], f[2], w[0], w[1], w[2], m[0], m[1], m[2],
        s.pressure_hpa, 0.0, s.pressure_altitude, s.temperature, s.fields_updated, 0,
    )


def decode_imu(msg: mavlink.MAVLink_hil_sensor_message) -> ImuSample:
    return ImuSample(
        msg.time_usec,
        flip((msg.xacc, msg.yacc, msg.zacc)),
        flip((msg.xgyro, msg.ygyro, msg.zgyro)),
        flip((msg.xmag, msg.ymag, msg.zmag)),
        msg.abs_pressure, msg.pressure_alt, msg.temperature, msg.fields_updated,
    )


def encode_odometry(s: TruthSample) -> mavlink.MAVLink_message:
    p, v, w = flip(s.position), flip(s.velocity), flip(s.angular_rate)
    return mavlink.MAVLink_odometry_message(
        s.time_usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED,
        p[0], p[1], p[2], flip_quaternion(s.attitude), v[0], v[1], v[2], w[0], w[1], w[2],
        _NAN_COVARIANCE, _NAN_COVARIANCE, 0, mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100,
    )


def decode_odometry(msg: mavlink.MAVLink_odometry_message) -> TruthSample:
    return TruthSample(
        msg.time_usec,
        flip((msg.x, msg.y, msg.z)),
        flip((msg.vx, msg.vy, msg.vz)),
        flip_quaternion(msg.q),
        flip((msg.rollspeed, msg.pitchspeed, msg.yawspeed)),
    )


def _clamp_int16(value: float) -> int:
    return max(-32768, min(32767, int(round(value))))


def encode_state_quaternion(s: TruthSample, home: Home) -> mavlink.MAVLink_message:
    """HIL_STATE_QUATERNION: the ground truth PX4 simulators send, in its integer units."""
    lat, lon, alt = home.to_geodetic_linear(s.position)
    v, w, a = flip(s.velocity), flip(s.angular_rate), flip(s.acceleration)
    return mavlink.MAVLink_hil_state_quaternion_message(
        s.time_usec, flip_quaternion(s.attitude), w[0], w[1], w[2],
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        _clamp_int16(v[0] * 100), _clamp_int16(v[1] * 100), _clamp_int16(v[2] * 100),
        0, 0, _clamp_int16(a[0] / 9.80665 * 1000), _clamp_int16(a[1] / 9.80665 * 1000),
        _clamp_int16(a[2] / 9.80665 * 1000),
    )


def encode_gps(s: GpsSample) -> mavlink.MAVLink_message:
    vn, ve, vd = flip(s.velocity)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) if speed > 0.05 else 65535
    return mavlink.MAVLink_hil_gps_message(
        s.time_usec, s.fix_type, int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)),
        int(round(s.alt_m * 1000)), 30, 40, int(round(speed * 100)),
        _clamp_int16(vn * 100), _clamp_int16(ve * 100), _clamp_int16(vd * 100), cog,
        s.satellites, 0, 0,
    )


def decode_gps(msg: mavlink.MAVLink_hil_gps_message) -> GpsSample:
    return GpsSample(
        msg.time_usec, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3,
        flip((msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01)), msg.satellites_visible,
        msg.fix_type,
    )


def encode_actuators(c: ActuatorCommand) -> mavlink.MAVLink_message:
    controls = [float(x) for x in c.rotor_fractions] + [0.0] * 12
    mode = mavlink.MAV_MODE_FLAG_SAFETY_ARMED if c.armed else 0
    flags = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP if c.lockstep else 0
    return mavlink.MAVLink_hil_actuator_controls_message(c.time_usec, controls, mode, flags)


def decode_actuators(msg: mavlink.MAVLink_hil_actuator_controls_message) -> ActuatorCommand:
    return ActuatorCommand(
        msg.time_usec,
        tuple(float(x) for x in msg.controls[:4]),  # type: ignore[arg-type]
        bool(msg.mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        bool(msg.flags & mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP),
    )


def heartbeat(system_status: int = mavlink.MAV_STATE_ACTIVE) -> mavlink.MAVLink_message:
    """The autopilot's HEARTBEAT on the simulator link (PX4 identity)."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, system_status, 3
    )


def pack_all(link: mavlink.MAVLink, messages: Sequence[mavlink.MAVLink_message]) -> bytes:
    """Serialise messages back to back into one datagram (MAVLink allows several per datagram)."""
    return b"".join(m.pack(link) for m in messages)
