"""The HIL message codec: typed samples in the project frame <-> MAVLink messages in NED/FRD.

This is the MAVLink boundary of the simulator link (DESIGN.md, "The simulator link"). Vector
and attitude flips go through :mod:`sitl.common.frames`; nothing else in the project converts
frames for this link.

Per physics step the plant sends one datagram: ODOMETRY and HIL_STATE_QUATERNION (ground
truth, unless the plant is told not to send it), HIL_GPS when a fix arrives, ATT_POS_MOCAP when
a motion-capture pose arrives (PX4's mocap input), and HIL_SENSOR last (it marks the step).
ODOMETRY is there because HIL_STATE_QUATERNION carries position as integer 1e-7 degrees
(about 1.1 cm) and velocity as integer cm/s: too coarse for the millimetre steady-state errors
the paper reports, so the truth estimator reads the float32 ODOMETRY (local NED, as PX4's
external-vision input).

:func:`as_received` gives a frame exactly as the far side decodes it (float32 and integer
rounding included), so the in-process loop can fly the same numbers as the pair without
packing a message; a unit test holds it to the real encode/decode round trip.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink

from sitl.common.frames import Home, flip, flip_quaternion
from sitl.common.samples import (
    ActuatorCommand,
    GpsSample,
    ImuSample,
    PoseSample,
    SensorFrame,
    TruthSample,
)

_NAN_COVARIANCE = [math.nan] + [0.0] * 20  # MAVLink: first element NaN = covariance unknown
_F32 = struct.Struct("<f")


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


def _dop_cm(metres: float) -> int:
    """eph/epv in cm as HIL_GPS carries them (uint16; 65535 means unknown, so never sent)."""
    return max(0, min(65534, int(round(metres * 100)))) if math.isfinite(metres) else 65535


def _dop_m(cm: int) -> float:
    return math.nan if cm == 65535 else cm * 0.01


def encode_gps(s: GpsSample) -> mavlink.MAVLink_message:
    vn, ve, vd = flip(s.velocity)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) if speed > 0.05 else 65535
    return mavlink.MAVLink_hil_gps_message(
        s.time_usec, s.fix_type, int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)),
        int(round(s.alt_m * 1000)), _dop_cm(s.eph_m), _dop_cm(s.epv_m), int(round(speed * 100)),
        _clamp_int16(vn * 100), _clamp_int16(ve * 100), _clamp_int16(vd * 100), cog,
        s.satellites, 0, 0,
    )


def decode_gps(msg: mavlink.MAVLink_hil_gps_message) -> GpsSample:
    return GpsSample(
        msg.time_usec, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3,
        flip((msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01)), msg.satellites_visible,
        msg.fix_type, _dop_m(msg.eph), _dop_m(msg.epv),
    )


def encode_mocap(s: PoseSample) -> mavlink.MAVLink_message:
    """ATT_POS_MOCAP: the pose a motion-capture system gives PX4 (local NED, FRD->NED)."""
    x, y, z = flip(s.position)
    return mavlink.MAVLink_att_pos_mocap_message(s.time_usec, flip_quaternion(s.attitude),
                                                 x, y, z, _NAN_COVARIANCE)


def decode_mocap(msg: mavlink.MAVLink_att_pos_mocap_message) -> PoseSample:
    return PoseSample(msg.time_usec, flip((msg.x, msg.y, msg.z)), flip_quaternion(msg.q))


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


def encode_frame(frame: SensorFrame, home: Home) -> list[mavlink.MAVLink_message]:
    """One physics step's messages in wire order: ODOMETRY, HIL_STATE_QUATERNION (if truth is
    sent), HIL_GPS (if a fix arrives), ATT_POS_MOCAP (if a pose arrives), HIL_SENSOR last."""
    messages = []
    if frame.truth is not None:
        messages += [encode_odometry(frame.truth), encode_state_quaternion(frame.truth, home)]
    if frame.gps is not None:
        messages.append(encode_gps(frame.gps))
    if frame.mocap is not None:
        messages.append(encode_mocap(frame.mocap))
    messages.append(encode_imu(frame.imu))
    return messages


class FrameAssembler:
    """Autopilot side: collects a step's messages and hands out the frame HIL_SENSOR completes.

    Truth is attached only to the step it belongs to (same ``time_usec``: it is that step's
    state). A GPS fix or a mocap pose is delivered once, with the first frame handed out at or
    after it arrived: in lockstep that is its own step's, and in free-run, when the autopilot
    answers only the newest of several waiting steps, a fix that came with a dropped step is
    not lost (its ``time_usec`` still says when it was measured).
    """

    def __init__(self) -> None:
        self.truth: TruthSample | None = None
        self.gps: GpsSample | None = None
        self.mocap: PoseSample | None = None
        self._gps_delivered = -1  # time_usec of the last fix and pose handed out
        self._mocap_delivered = -1

    def add(self, msg: mavlink.MAVLink_message) -> ImuSample | None:
        """Take one message; returns the IMU sample when it is HIL_SENSOR (the step is whole)."""
        msg_id = msg.get_msgId()
        if msg_id == mavlink.MAVLINK_MSG_ID_HIL_SENSOR:
            return decode_imu(msg)
        if msg_id == mavlink.MAVLINK_MSG_ID_ODOMETRY:
            self.truth = decode_odometry(msg)
        elif msg_id == mavlink.MAVLINK_MSG_ID_HIL_GPS:
            self.gps = decode_gps(msg)
        elif msg_id == mavlink.MAVLINK_MSG_ID_ATT_POS_MOCAP:
            self.mocap = decode_mocap(msg)
        return None

    def frame(self, imu: ImuSample) -> SensorFrame:
        """The frame of ``imu``'s step: its truth, and the newest GPS fix and mocap pose not yet
        handed out (none from a later step)."""
        t = imu.time_usec
        truth = self.truth if self.truth is not None and self.truth.time_usec == t else None
        gps, mocap = self.gps, self.mocap
        if gps is None or not self._gps_delivered < gps.time_usec <= t:
            gps = None
        else:
            self._gps_delivered = gps.time_usec
        if mocap is None or not self._mocap_delivered < mocap.time_usec <= t:
            mocap = None
        else:
            self._mocap_delivered = mocap.time_usec
        return SensorFrame(imu, gps, truth, mocap)


def heartbeat(system_status: int = mavlink.MAV_STATE_ACTIVE) -> mavlink.MAVLink_message:
    """The autopilot's HEARTBEAT on the simulator link (PX4 identity)."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, system_status, 3
    )


def pack_all(link: mavlink.MAVLink, messages: Sequence[mavlink.MAVLink_message]) -> bytes:
    """Serialise messages back to back into one datagram (MAVLink allows several per datagram)."""
    return b"".join(m.pack(link) for m in messages)


# --- what the far side decodes, without packing ------------------------------------------------


def _f32(x: float) -> float:
    """x rounded to float32, as a MAVLink float field carries it."""
    return _F32.unpack(_F32.pack(x))[0]


def _f32v(v: Sequence[float]) -> tuple[float, ...]:
    return tuple(_F32.unpack(_F32.pack(c))[0] for c in v)


def _received_imu(s: ImuSample) -> ImuSample:
    # float32 fields; the flip is exact in floating point, so rounding commutes with it
    return ImuSample(s.time_usec, _f32v(s.specific_force), _f32v(s.angular_rate),  # type: ignore
                     _f32v(s.magnetic_field), _f32(s.pressure_hpa),  # type: ignore[arg-type]
                     _f32(s.pressure_altitude), _f32(s.temperature), s.fields_updated)


def _received_truth(s: TruthSample) -> TruthSample:
    # ODOMETRY: float32 position, quaternion, velocity and rates; no acceleration
    return TruthSample(s.time_usec, _f32v(s.position), _f32v(s.velocity),  # type: ignore
                       _f32v(s.attitude), _f32v(s.angular_rate))  # type: ignore[arg-type]


def _received_gps(s: GpsSample) -> GpsSample:
    vn, ve, vd = flip(s.velocity)
    return GpsSample(
        s.time_usec, int(round(s.lat_deg * 1e7)) * 1e-7, int(round(s.lon_deg * 1e7)) * 1e-7,
        int(round(s.alt_m * 1000)) * 1e-3,
        flip((_clamp_int16(vn * 100) * 0.01, _clamp_int16(ve * 100) * 0.01,
              _clamp_int16(vd * 100) * 0.01)), s.satellites, s.fix_type,
        _dop_m(_dop_cm(s.eph_m)), _dop_m(_dop_cm(s.epv_m)),
    )


def _received_mocap(s: PoseSample) -> PoseSample:
    # ATT_POS_MOCAP: float32 quaternion and position
    return PoseSample(s.time_usec, _f32v(s.position), _f32v(s.attitude))  # type: ignore


def as_received(frame: SensorFrame) -> SensorFrame:
    """``frame`` as the autopilot decodes it after :func:`encode_frame` (bit for bit)."""
    return SensorFrame(
        _received_imu(frame.imu),
        None if frame.gps is None else _received_gps(frame.gps),
        None if frame.truth is None else _received_truth(frame.truth),
        None if frame.mocap is None else _received_mocap(frame.mocap),
    )


def command_as_received(c: ActuatorCommand) -> ActuatorCommand:
    """``c`` as the plant decodes it after :func:`encode_actuators` (controls are float32)."""
    return ActuatorCommand(c.time_usec, _f32v(c.rotor_fractions), c.armed,  # type: ignore
                           c.lockstep)
