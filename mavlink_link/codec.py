"""The HIL message codec: typed samples in the project frame <-> MAVLink payloads in NED/FRD.

This is the MAVLink boundary of the simulator link (DESIGN.md, "The simulator link"). Vector
and attitude flips go through :mod:`sitl_common.frames`; nothing else in the project converts
frames for this link. Each per-step message is one precompiled ``struct`` call on the
dialect's wire format (:mod:`mavlink_link.wire` frames it), because the link sends these every
physics step; the bytes are pymavlink's (``tests/unit/test_wire.py``).

Per sensor step the plant sends one datagram (:class:`FrameEncoder`): ODOMETRY (ground truth,
float32, for the truth estimator) and HIL_STATE_QUATERNION (ground truth in PX4's integer
units) when asked for, HIL_GPS when a fix arrives, ATT_POS_MOCAP when a motion-capture pose
arrives (PX4's mocap input), and HIL_SENSOR last (it marks the step). ODOMETRY is there because
HIL_STATE_QUATERNION carries position as integer 1e-7 degrees (about 1.1 cm) and velocity as
integer cm/s: too coarse for the millimetre steady-state errors the paper reports.

:func:`as_received` gives a frame exactly as the far side decodes it (float32 and integer
rounding included), so the in-process loop can fly the same numbers as the pair without
packing a message; a unit test holds it to the encode/decode round trip.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from typing import overload

from pymavlink.dialects.v20 import common as mavlink

from mavlink_link.wire import Framer, MessageType, Received, fields
from sitl_common.frames import Home, flip, flip_quaternion
from sitl_common.quaternions import Quaternion, Vector3
from sitl_common.samples import (
    ActuatorCommand,
    GpsSample,
    ImuSample,
    PoseSample,
    SensorFrame,
    TruthSample,
)

HIL_SENSOR = MessageType.of(mavlink.MAVLink_hil_sensor_message)
ODOMETRY = MessageType.of(mavlink.MAVLink_odometry_message)
HIL_STATE_QUATERNION = MessageType.of(mavlink.MAVLink_hil_state_quaternion_message)
HIL_GPS = MessageType.of(mavlink.MAVLink_hil_gps_message)
ATT_POS_MOCAP = MessageType.of(mavlink.MAVLink_att_pos_mocap_message)
HIL_ACTUATOR_CONTROLS = MessageType.of(mavlink.MAVLink_hil_actuator_controls_message)
HEARTBEAT = MessageType.of(mavlink.MAVLink_heartbeat_message)

_NAN_COVARIANCE = (math.nan,) + (0.0,) * 20  # MAVLink: first element NaN = covariance unknown
# ODOMETRY after its 14 varying fields: covariances unknown, local NED, as PX4's vision input
_ODOMETRY_HEAD = struct.Struct("<Q13f")
_ODOMETRY_TAIL = struct.pack("<21f21fBBBBb", *_NAN_COVARIANCE, *_NAN_COVARIANCE,
                             mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, 0,
                             mavlink.MAV_ESTIMATOR_TYPE_NAIVE, 100)
_MOCAP_HEAD = struct.Struct("<Q7f")
_MOCAP_TAIL = struct.pack("<21f", *_NAN_COVARIANCE)
_CONTROLS_HEAD = struct.Struct("<QQ4f")  # time, flags, controls 1-4 ...
_CONTROLS_TAIL = struct.Struct("<12fB")  # ... controls 5-16 (zero), mode
_F32 = struct.Struct("<f")
# The leading fields a decoder reads, unpacked alone (MAVLink 2 cuts a payload's trailing zeros:
# a payload shorter than them is padded with its zeros first).
_IMU_HEAD = struct.Struct("<Q13fI")  # HIL_SENSOR up to fields_updated (the id extension after)
_ACTUATORS_MODE_AT = 80  # offset of ``mode`` (after time, flags and 16 controls)
_TIME = struct.Struct("<Q")
# The per-step samples are built with tuple.__new__(Type, fields): a named tuple's own __new__
# is a Python call around it, as much again (about 0.1 us a sample on this path).
_new = tuple.__new__
_NO_ACCELERATION = (0.0, 0.0, 0.0)  # TruthSample's default (ODOMETRY carries none)
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # 128, in HIL_ACTUATOR_CONTROLS.mode and base_mode
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # 1: PX4 sets it in every mode it sends
LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP


def encode_imu(s: ImuSample, offset_usec: int = 0) -> bytes:
    f, w, m = flip(s.specific_force), flip(s.angular_rate), flip(s.magnetic_field)
    return HIL_SENSOR.payload.pack(
        s.time_usec + offset_usec, f[0], f[1], f[2], w[0], w[1], w[2], m[0], m[1], m[2],
        s.pressure_hpa, 0.0, s.pressure_altitude, s.temperature, s.fields_updated, 0)


def decode_imu(payload: bytes, offset_usec: int = 0) -> ImuSample:
    if len(payload) < _IMU_HEAD.size:  # fields_updated's high bytes are zero and cut, mostly
        payload = payload.ljust(_IMU_HEAD.size, b"\0")
    (t, xa, ya, za, xg, yg, zg, xm, ym, zm, pressure, _, altitude, temperature,
     updated) = _IMU_HEAD.unpack_from(payload)
    return _new(ImuSample, (t - offset_usec, flip((xa, ya, za)), flip((xg, yg, zg)),
                            flip((xm, ym, zm)), pressure, altitude, temperature, updated))


def encode_odometry(s: TruthSample, offset_usec: int = 0) -> bytes:
    p, v, w = flip(s.position), flip(s.velocity), flip(s.angular_rate)
    q = flip_quaternion(s.attitude)
    return _ODOMETRY_HEAD.pack(s.time_usec + offset_usec, p[0], p[1], p[2], q[0], q[1], q[2],
                               q[3], v[0], v[1], v[2], w[0], w[1], w[2]) + _ODOMETRY_TAIL


def decode_odometry(payload: bytes, offset_usec: int = 0) -> TruthSample:
    if len(payload) < _ODOMETRY_HEAD.size:
        payload = payload.ljust(_ODOMETRY_HEAD.size, b"\0")
    f = _ODOMETRY_HEAD.unpack_from(payload)
    return _new(TruthSample, (f[0] - offset_usec, flip(f[1:4]), flip(f[8:11]),
                              flip_quaternion(f[4:8]), flip(f[11:14]), _NO_ACCELERATION))


def _clamp_int16(value: float) -> int:
    return max(-32768, min(32767, int(round(value))))


def encode_state_quaternion(s: TruthSample, home: Home, offset_usec: int = 0) -> bytes:
    """HIL_STATE_QUATERNION: the ground truth PX4 simulators send, in its integer units."""
    lat, lon, alt = home.to_geodetic_linear(s.position)
    v, w, a = flip(s.velocity), flip(s.angular_rate), flip(s.acceleration)
    q = flip_quaternion(s.attitude)
    return HIL_STATE_QUATERNION.payload.pack(
        s.time_usec + offset_usec, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
        _clamp_int16(v[0] * 100), _clamp_int16(v[1] * 100), _clamp_int16(v[2] * 100), 0, 0,
        _clamp_int16(a[0] / 9.80665 * 1000), _clamp_int16(a[1] / 9.80665 * 1000),
        _clamp_int16(a[2] / 9.80665 * 1000))


def _dop_cm(metres: float) -> int:
    """eph/epv in cm as HIL_GPS carries them (uint16; 65535 means unknown, so never sent)."""
    return max(0, min(65534, int(round(metres * 100)))) if math.isfinite(metres) else 65535


def _dop_m(cm: int) -> float:
    return math.nan if cm == 65535 else cm * 0.01


def encode_gps(s: GpsSample, offset_usec: int = 0) -> bytes:
    vn, ve, vd = flip(s.velocity)
    speed = math.hypot(vn, ve)
    cog = int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100)) if speed > 0.05 else 65535
    return HIL_GPS.payload.pack(
        s.time_usec + offset_usec, int(round(s.lat_deg * 1e7)), int(round(s.lon_deg * 1e7)),
        int(round(s.alt_m * 1000)), _dop_cm(s.eph_m), _dop_cm(s.epv_m), int(round(speed * 100)),
        _clamp_int16(vn * 100), _clamp_int16(ve * 100), _clamp_int16(vd * 100), cog, s.fix_type,
        s.satellites, 0, 0)


def decode_gps(payload: bytes, offset_usec: int = 0) -> GpsSample:
    (t, lat, lon, alt, eph, epv, _, vn, ve, vd, _, fix_type, satellites, _,
     _) = fields(HIL_GPS, payload)
    return GpsSample(t - offset_usec, lat * 1e-7, lon * 1e-7, alt * 1e-3,
                     flip((vn * 0.01, ve * 0.01, vd * 0.01)), satellites, fix_type, _dop_m(eph),
                     _dop_m(epv))


def encode_mocap(s: PoseSample, offset_usec: int = 0) -> bytes:
    """ATT_POS_MOCAP: the pose a motion-capture system gives PX4 (local NED, FRD->NED)."""
    x, y, z = flip(s.position)
    q = flip_quaternion(s.attitude)
    return _MOCAP_HEAD.pack(s.time_usec + offset_usec, q[0], q[1], q[2], q[3], x, y,
                            z) + _MOCAP_TAIL


def decode_mocap(payload: bytes, offset_usec: int = 0) -> PoseSample:
    f = fields(ATT_POS_MOCAP, payload)
    return PoseSample(f[0] - offset_usec, flip(f[5:8]), flip_quaternion(f[1:5]))


_ZERO_CONTROLS = (0.0,) * 12


def encode_actuators(c: ActuatorCommand, offset_usec: int = 0) -> bytes:
    """HIL_ACTUATOR_CONTROLS: ``controls[0:4]`` the command's four controls, the other twelve 0;
    ``mode`` is PX4's (SimulatorMavlink's ``mode_flag_custom``, 1, always; the armed bit 128
    while armed), ``flags`` the lockstep bit."""
    f1, f2, f3, f4 = c.rotor_fractions
    return (_CONTROLS_HEAD.pack(c.time_usec + offset_usec, LOCKSTEP if c.lockstep else 0, f1,
                                f2, f3, f4)
            + _CONTROLS_TAIL.pack(*_ZERO_CONTROLS, CUSTOM | ARMED if c.armed else CUSTOM))


def decode_actuators(payload: bytes, offset_usec: int = 0) -> ActuatorCommand:
    mode = payload[_ACTUATORS_MODE_AT] if len(payload) > _ACTUATORS_MODE_AT else 0
    if len(payload) < _CONTROLS_HEAD.size:
        payload = payload.ljust(_CONTROLS_HEAD.size, b"\0")
    t, flags, f1, f2, f3, f4 = _CONTROLS_HEAD.unpack_from(payload)
    return _new(ActuatorCommand, (t - offset_usec, (f1, f2, f3, f4), bool(mode & ARMED),
                                  bool(flags & LOCKSTEP)))


def actuators_time(payload: bytes) -> int:
    """HIL_ACTUATOR_CONTROLS' ``time_usec`` alone (which step it answers), as sent."""
    time_usec: int = (_TIME.unpack_from(payload)[0] if len(payload) >= _TIME.size
                      else fields(HIL_ACTUATOR_CONTROLS, payload)[0])
    return time_usec


def heartbeat(system_status: int = mavlink.MAV_STATE_ACTIVE, armed: bool = False) -> bytes:
    """The autopilot's HEARTBEAT on the simulator link: PX4's identity (a quadrotor flown by
    MAV_AUTOPILOT_PX4) and, as PX4's SimulatorMavlink sends it, only the armed bit (128) in
    ``base_mode``: simulators read it to run or stop the motors."""
    return HEARTBEAT.payload.pack(0, mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                  ARMED if armed else 0, system_status, 3)


def next_due(time_usec: int, period_usec: int) -> int:
    """When a message sent every ``period_usec`` (0: every step) is due after ``time_usec``:
    the next multiple of the period, so the rate asked for is kept on average whatever the
    sensor period (200 Hz asked with 250 Hz sensor steps: 4 of every 5 steps, not every
    second); it is never sent more often than the sensor steps."""
    return (time_usec // period_usec + 1) * period_usec if period_usec > 0 else time_usec


class FrameEncoder:
    """Plant side: one sensor step's frame as the step's messages in wire order, each framed
    by ``framer``. ODOMETRY goes with a frame that has truth when ``odometry`` is set;
    HIL_STATE_QUATERNION every ``state_quaternion_period_usec`` (None: never; 0: every step;
    on the period's grid, :func:`next_due`),
    as the autopilot asked (MAV_CMD_SET_MESSAGE_INTERVAL). ``offset_usec`` is added to every
    time stamp: the clock the plant shows the autopilot (0: simulated time)."""

    def __init__(self, framer: Framer, home: Home, *, odometry: bool = True,
                 state_quaternion_period_usec: int | None = None, offset_usec: int = 0) -> None:
        self.framer = framer
        self.home = home
        self.odometry = odometry
        self.state_quaternion_period_usec = state_quaternion_period_usec
        self.offset_usec = offset_usec
        self._next_state_quaternion = 0

    def encode(self, frame: SensorFrame) -> list[bytes]:
        """ODOMETRY, HIL_STATE_QUATERNION, HIL_GPS, ATT_POS_MOCAP (each when due) and
        HIL_SENSOR last."""
        framer, offset, truth = self.framer, self.offset_usec, frame.truth
        out = []
        if truth is not None:
            if self.odometry:
                out.append(framer.frame(ODOMETRY, encode_odometry(truth, offset)))
            period = self.state_quaternion_period_usec
            if period is not None and truth.time_usec >= self._next_state_quaternion:
                self._next_state_quaternion = next_due(truth.time_usec, period)
                out.append(framer.frame(HIL_STATE_QUATERNION,
                                        encode_state_quaternion(truth, self.home, offset)))
        if frame.gps is not None:
            out.append(framer.frame(HIL_GPS, encode_gps(frame.gps, offset)))
        if frame.mocap is not None:
            out.append(framer.frame(ATT_POS_MOCAP, encode_mocap(frame.mocap, offset)))
        out.append(framer.frame(HIL_SENSOR, encode_imu(frame.imu, offset)))
        return out


class FrameAssembler:
    """Autopilot side: collects a step's messages and hands out the frame HIL_SENSOR completes.

    Truth is attached only to the step it belongs to (same ``time_usec``: it is that step's
    state). A GPS fix or a mocap pose is delivered once, with the first frame handed out at or
    after it arrived: in lockstep that is its own step's, and in free-run, when the autopilot
    answers only the newest of several waiting steps, a fix that came with a dropped step is
    not lost (its ``time_usec`` still says when it was measured).

    Times are shifted by ``offset_usec`` (subtracted): the autopilot's clock starts at the
    simulator's first step (see :mod:`autopilot.runner`).
    """

    def __init__(self) -> None:
        self.truth: TruthSample | None = None
        self.gps: GpsSample | None = None
        self.mocap: PoseSample | None = None
        self.offset_usec = 0
        self._gps_delivered = -(1 << 62)  # time_usec of the last fix and pose handed out
        self._mocap_delivered = -(1 << 62)

    def add(self, msg: Received) -> ImuSample | None:
        """Take one message; returns the IMU sample when it is HIL_SENSOR (the step is whole)."""
        msg_id, offset = msg.msg_id, self.offset_usec
        if msg_id == HIL_SENSOR.id:
            return decode_imu(msg.payload, offset)
        if msg_id == ODOMETRY.id:
            self.truth = decode_odometry(msg.payload, offset)
        elif msg_id == HIL_GPS.id:
            self.gps = decode_gps(msg.payload, offset)
        elif msg_id == ATT_POS_MOCAP.id:
            self.mocap = decode_mocap(msg.payload, offset)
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
        return _new(SensorFrame, (imu, gps, truth, mocap))


# --- what the far side decodes, without packing ------------------------------------------------


@overload
def _f32v(v: Vector3) -> Vector3: ...
@overload
def _f32v(v: Quaternion) -> Quaternion: ...
def _f32v(v: Sequence[float]) -> tuple[float, ...]:
    """Each component rounded to float32 (a vector keeps its length)."""
    return tuple(_F32.unpack(_F32.pack(c))[0] for c in v)


_F32X12 = struct.Struct("<12f")
_F32X13 = struct.Struct("<13f")


def _received_imu(s: ImuSample) -> ImuSample:
    # float32 fields (all twelve rounded in one pack); the flip is exact in floating point, so
    # rounding commutes with it
    (f1, f2, f3), (w1, w2, w3), (m1, m2, m3) = s.specific_force, s.angular_rate, s.magnetic_field
    f1, f2, f3, w1, w2, w3, m1, m2, m3, pressure, altitude, temperature = _F32X12.unpack(
        _F32X12.pack(f1, f2, f3, w1, w2, w3, m1, m2, m3, s.pressure_hpa, s.pressure_altitude,
                     s.temperature))
    # built by tuple.__new__ (here and below, every step): a named tuple's own __new__ costs as
    # much again
    return tuple.__new__(ImuSample, (s.time_usec, (f1, f2, f3), (w1, w2, w3), (m1, m2, m3),
                                     pressure, altitude, temperature, s.fields_updated))


def _received_truth(s: TruthSample) -> TruthSample:
    # ODOMETRY: float32 position, quaternion, velocity and rates; no acceleration
    (p1, p2, p3), (v1, v2, v3), (q0, q1, q2, q3), (w1, w2, w3) = (
        s.position, s.velocity, s.attitude, s.angular_rate)
    p1, p2, p3, v1, v2, v3, q0, q1, q2, q3, w1, w2, w3 = _F32X13.unpack(
        _F32X13.pack(p1, p2, p3, v1, v2, v3, q0, q1, q2, q3, w1, w2, w3))
    return tuple.__new__(TruthSample, (s.time_usec, (p1, p2, p3), (v1, v2, v3), (q0, q1, q2, q3),
                                       (w1, w2, w3), (0.0, 0.0, 0.0)))  # acceleration: default


def gps_as_received(s: GpsSample) -> GpsSample:
    """A GPS fix as the autopilot decodes it after :class:`FrameEncoder` (HIL_GPS: integer
    degrees e7, mm, cm/s, cm), bit for bit."""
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
    return PoseSample(s.time_usec, _f32v(s.position), _f32v(s.attitude))


def as_received(frame: SensorFrame) -> SensorFrame:
    """``frame`` as the autopilot decodes it after :class:`FrameEncoder` (bit for bit)."""
    imu, gps, truth, mocap = frame
    return tuple.__new__(SensorFrame, (
        _received_imu(imu),
        None if gps is None else gps_as_received(gps),
        None if truth is None else _received_truth(truth),
        None if mocap is None else _received_mocap(mocap),
    ))


_F32X4 = struct.Struct("<4f")


def command_as_received(c: ActuatorCommand) -> ActuatorCommand:
    """``c`` as the plant decodes it after :func:`encode_actuators` (controls are float32)."""
    time_usec, (f1, f2, f3, f4), armed, lockstep = c
    return tuple.__new__(ActuatorCommand, (time_usec, _F32X4.unpack(_F32X4.pack(f1, f2, f3, f4)),
                                           armed, lockstep))
