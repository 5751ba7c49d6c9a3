"""Rotor-speed allocation, Eq. 25 of Zhao et al. (2020): the inverse of Eq. 1.

The inverse is exact while every omega_i^2 lies in [0, omega_max^2]; outside that the squared
speeds are clipped per rotor (no priority scheme), and the autopilot feeds the wrench the clipped
rotors really produce (Eq. 1, :func:`sitl.common.airframe.rotor_wrench`) to its observers.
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
    """Eq. 25 with limits: rotor speeds [rad/s] in [0, omega_max]."""
    w_max_sq = vehicle.max_rotor_speed**2
    return tuple(  # type: ignore[return-value]
        math.sqrt(min(max(w2, 0.0), w_max_sq))
        for w2 in rotor_speeds_squared(vehicle, lift, tx, ty, tz)
    )
