"""Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED as PX4 reads it, checked at the door.

Frames (``coordinate_frame``), with the yaw-only rotation PX4 applies to body-frame vectors of a
multicopter (x forward, y right, z down, level):

| frame | position | velocity |
|---|---|---|
| MAV_FRAME_LOCAL_NED | local NED, origin at home | local NED |
| MAV_FRAME_LOCAL_OFFSET_NED | offset from the vehicle, NED axes | local NED |
| MAV_FRAME_BODY_NED | local NED (MAVLink: "same as LOCAL_NED for positions") | heading frame |
| MAV_FRAME_BODY_OFFSET_NED | offset from the vehicle, heading frame | heading frame |

Position and velocity each are all three axes or none (``type_mask``); a setpoint with neither
(acceleration or force only) is refused, as is any axis that is not finite. ``yaw`` is NED yaw in
rad whatever the frame (NaN or YAW_IGNORE: keep the current yaw target); yaw rate is not
followed. Every position must lie inside GF_MAX_HOR_DIST / GF_MAX_VER_DIST and every velocity
inside the MPC_*_VEL_MAX limits (``autopilot.gcs.checks``).

SET_ATTITUDE_TARGET is read as PX4's mavlink_receiver reads it (``attitude_target``): the
attitude is flown unless ATTITUDE_IGNORE (bit 8) is set, the body rates when neither the roll
nor the pitch rate is ignored (bits 1, 2; an ignored yaw rate, bit 3, is 0), the attitude before
the rates when both are given; a message with neither is refused. ``q`` is body FRD -> NED
(normalised as PX4's attitude controller does; not finite or of zero length: refused), the rates
FRD [rad/s], ``thrust`` the collective thrust along body -z as a fraction 0..1 of the vehicle's
maximum (MAVLink's -1..1 for reversible rotors: clamped to 0..1, which PX4's allocation does to
it, and said); THROTTLE_IGNORE (bit 7) is a thrust of 0, as PX4's zero-initialised setpoint has
it. THRUST_BODY_SET (bit 6) needs the thrust_body extension, which the pinned MAVLink dialect
lacks: refused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from autopilot.estimation.interface import VehicleEstimate
from autopilot.gcs.checks import inside_limits, velocity_limits
from autopilot.navigation.attitude_target import AttitudeTarget
from autopilot.settings import FlightSettings
from sitl_common.frames import flip, flip_quaternion, heading_frd_to_world, yaw_from_ned
from sitl_common.quaternions import Quaternion, Vector3

POSITION_BITS = 0b111
VELOCITY_BITS = 0b111 << 3
YAW_IGNORE = 1 << 10
FRAMES = {
    mavlink.MAV_FRAME_LOCAL_NED: "LOCAL_NED",
    mavlink.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
    mavlink.MAV_FRAME_BODY_NED: "BODY_NED",
    mavlink.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED",
}
ROLL_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE  # 1
PITCH_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE  # 2
YAW_RATE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE  # 4
THRUST_BODY_SET = 1 << 5  # 32 (ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET, newer dialects)
THROTTLE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE  # 64
ATTITUDE_IGNORE = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128
MIN_QUATERNION_NORM = 1e-3  # a shorter q has no direction to normalise to
_OFFSET_FRAMES = {mavlink.MAV_FRAME_LOCAL_OFFSET_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED}
_HEADING_FRAMES = {mavlink.MAV_FRAME_BODY_NED, mavlink.MAV_FRAME_BODY_OFFSET_NED}


@dataclass(frozen=True)
class OffboardSetpoint:
    """What the command port's ``offboard_setpoint`` takes (paper frame; None = not given)."""

    position: Vector3 | None
    velocity: Vector3 | None
    yaw: float | None


def offboard_setpoint(msg: mavlink.MAVLink_message, state: VehicleEstimate,
                      settings: FlightSettings) -> OffboardSetpoint | str:
    """The setpoint ``msg`` asks for, in the paper frame, or why it is refused."""
    frame = msg.coordinate_frame
    if frame not in FRAMES:
        return f"Offboard: frame {frame} not supported (use {', '.join(FRAMES.values())})"
    mask = msg.type_mask
    position = _axes(mask, POSITION_BITS, (msg.x, msg.y, msg.z), "position")
    velocity = _axes(mask, VELOCITY_BITS, (msg.vx, msg.vy, msg.vz), "velocity")
    for given in (position, velocity):
        if isinstance(given, str):
            return f"Offboard: {given}"
    if position is None and velocity is None:
        return "Offboard: no position or velocity (acceleration setpoints are not supported)"
    yaw_now = state.euler[2]
    world_position = world_velocity = None
    if isinstance(position, tuple):
        world_position = _position(frame, position, state.position, yaw_now)
        reason = inside_limits(world_position, settings)
        if reason is not None:
            return f"Offboard: {reason}"
    if isinstance(velocity, tuple):
        world_velocity = (heading_frd_to_world(velocity, yaw_now) if frame in _HEADING_FRAMES
                          else flip(velocity))
        reason = velocity_limits(world_velocity, settings)
        if reason is not None:
            return f"Offboard: {reason}"
    if mask & YAW_IGNORE or math.isnan(msg.yaw):
        yaw = None
    elif math.isfinite(msg.yaw):
        yaw = yaw_from_ned(msg.yaw)
    else:
        return f"Offboard: yaw {msg.yaw} is not finite"
    return OffboardSetpoint(world_position, world_velocity, yaw)


def _axes(mask: int, bits: int, values: Vector3, name: str) -> Vector3 | None | str:
    """The three axes if none is masked out, None if all are, else why not."""
    ignored = mask & bits
    if ignored == bits:
        return None
    if ignored:
        return f"{name} axes must all be given or all ignored (type_mask {mask:#06x})"
    if not all(math.isfinite(v) for v in values):
        return f"{name} {values} is not finite"
    return values


def _position(frame: int, p: Vector3, here: Vector3, yaw: float) -> Vector3:
    """A position of ``frame`` as a paper-frame world position."""
    turned = frame == mavlink.MAV_FRAME_BODY_OFFSET_NED  # BODY_NED positions are LOCAL_NED
    offset = heading_frd_to_world(p, yaw) if turned else flip(p)
    if frame not in _OFFSET_FRAMES:
        return offset
    return (here[0] + offset[0], here[1] + offset[1], here[2] + offset[2])


def attitude_target(msg: mavlink.MAVLink_message) -> tuple[AttitudeTarget | None, str | None]:
    """What a SET_ATTITUDE_TARGET asks for, in the paper frame (module docstring): (target,
    None), (target, a note to say: the thrust was clamped) or (None, why it is refused)."""
    mask = msg.type_mask
    fly_attitude = not mask & ATTITUDE_IGNORE
    fly_rates = not mask & (ROLL_RATE_IGNORE | PITCH_RATE_IGNORE)
    if not fly_attitude and not fly_rates:
        return None, f"Offboard: no attitude nor body rates (mask {mask:#04x})"
    if mask & THRUST_BODY_SET:
        return None, "Offboard: thrust_body (mask bit 6) not supported"
    thrust, note = _thrust(mask, msg.thrust)
    if thrust is None:
        return None, note
    if fly_attitude:
        q = _attitude(msg.q)
        if isinstance(q, str):
            return None, q
        return AttitudeTarget(q, (0.0, 0.0, 0.0), thrust), note
    yaw_rate = 0.0 if mask & YAW_RATE_IGNORE else msg.body_yaw_rate
    rates = (msg.body_roll_rate, msg.body_pitch_rate, yaw_rate)
    if not all(math.isfinite(r) for r in rates):
        return None, f"Offboard: body rates ({_short(rates)}) not finite"
    return AttitudeTarget(None, flip(rates), thrust), note  # FRD -> FLU


def _thrust(mask: int, thrust: float) -> tuple[float | None, str | None]:
    """The collective thrust 0..1, and a note if it was clamped; (None, why) if not finite."""
    if mask & THROTTLE_IGNORE:
        return 0.0, None
    if not math.isfinite(thrust):
        return None, f"Offboard: thrust {thrust:g} not finite"
    clamped = min(max(thrust, 0.0), 1.0)
    if clamped != thrust:
        return clamped, f"Offboard: thrust {thrust:.3g} clamped to {clamped:g}"
    return clamped, None


def _attitude(q: Sequence[float]) -> Quaternion | str:
    """``q`` (w, x, y, z), body FRD -> NED, as a unit body FLU -> NWU quaternion, or why not."""
    if not all(math.isfinite(c) for c in q):
        return f"Offboard: quaternion ({_short(q)}) not finite"
    n = math.sqrt(sum(c * c for c in q))
    if n < MIN_QUATERNION_NORM:
        return f"Offboard: quaternion of length {n:.2g}: no attitude"
    return flip_quaternion((q[0] / n, q[1] / n, q[2] / n, q[3] / n))


def _short(values: Sequence[float]) -> str:
    """Numbers for a STATUSTEXT (50 characters): 3 significant digits each."""
    return ", ".join(f"{v:.3g}" for v in values)
