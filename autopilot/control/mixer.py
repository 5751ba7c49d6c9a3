"""Rotor-speed allocation, Eq. 25 of Zhao et al. (2020): the inverse of Eq. 1, and what gives
way when the rotors cannot deliver.

The inverse is exact while every omega_i^2 lies in [0, omega_max^2]. When it does not, the
demand is desaturated in a fixed order, as PX4's control allocation does (yaw has the lowest
priority there too):

1. the yaw torque is reduced (to zero if need be): a heading error is harmless;
2. the collective lift is shifted, as little as possible, up or down, so the roll and pitch
   torques fit (PX4's MC_AIRMODE 1, "roll/pitch"; its default 0 only lowers the thrust): the
   attitude is held before the height;
3. if the roll and pitch torques alone span more than the rotors' range, they are scaled down
   together (the direction of the tilt correction is kept) and the lift centred in the range.

The squared speeds are then clipped to the range (only rounding is left to clip), and the
autopilot feeds the wrench the limited rotors really produce (Eq. 1,
:func:`sitl.common.airframe.rotor_wrench`) to its observers. In the paper's experiment no rotor
ever saturates, so this never changes it.
"""

from __future__ import annotations

import math

from sitl.common.airframe import VehicleParams

Rotors = tuple[float, float, float, float]


def rotor_speeds_squared(vehicle: VehicleParams, lift: float, tx: float, ty: float,
                         tz: float) -> Rotors:
    """Eq. 25 before limits: (U_L, tau) -> omega_i^2 [rad^2/s^2] (may be negative)."""
    s = lift / vehicle.lift_coefficient
    a = tx / (vehicle.arm_length * vehicle.lift_coefficient)
    c = ty / (vehicle.arm_length * vehicle.lift_coefficient)
    d = tz / vehicle.yaw_coefficient
    return (
        0.25 * s - 0.5 * c - 0.25 * d,
        0.25 * s + 0.5 * a + 0.25 * d,
        0.25 * s + 0.5 * c - 0.25 * d,
        0.25 * s - 0.5 * a + 0.25 * d,
    )


def allocate(vehicle: VehicleParams, lift: float, tx: float, ty: float, tz: float) -> Rotors:
    """Eq. 25 with limits: rotor speeds [rad/s] in [0, omega_max], giving up yaw first, then
    height, then roll and pitch together (see the module docstring)."""
    top = vehicle.max_rotor_speed**2
    w2 = rotor_speeds_squared(vehicle, lift, tx, ty, tz)
    if not _fits(w2, top):
        w2 = _desaturate(vehicle, lift, tx, ty, tz, top)
    return tuple(math.sqrt(min(max(w, 0.0), top)) for w in w2)  # type: ignore[return-value]


def _fits(w2: Rotors, top: float) -> bool:
    return all(0.0 <= w <= top for w in w2)


def _desaturate(vehicle: VehicleParams, lift: float, tx: float, ty: float, tz: float,
                top: float) -> Rotors:
    """The squared speeds for a demand that does not fit, in the order of the docstring."""
    tilt = rotor_speeds_squared(vehicle, lift, tx, ty, 0.0)  # lift, roll and pitch
    yaw = [w - t for w, t in zip(rotor_speeds_squared(vehicle, lift, tx, ty, tz), tilt,
                                 strict=True)]
    if _fits(tilt, top):  # 1. only the yaw does not fit: keep as much of it as fits
        keep = min(_room(t, y, top) for t, y in zip(tilt, yaw, strict=True))
        return tuple(t + keep * y for t, y in zip(tilt, yaw, strict=True))  # type: ignore
    low, high = min(tilt), max(tilt)
    if high - low <= top:  # 2. roll and pitch fit once the lift moves: move it the least
        shift = -low if low < 0.0 else top - high
        return tuple(t + shift for t in tilt)  # type: ignore[return-value]
    # 3. scale roll and pitch about the mean (the lift), then centre the mean in the range
    mean = sum(tilt) / 4.0
    scale = top / (high - low)
    return tuple(top / 2.0 + (t - mean) * scale for t in tilt)  # type: ignore[return-value]


def _room(base: float, extra: float, top: float) -> float:
    """The largest k in [0, 1] with base + k extra in [0, top] (base is inside)."""
    if extra > 0.0:
        return min(1.0, (top - base) / extra)
    if extra < 0.0:
        return min(1.0, base / -extra)
    return 1.0
