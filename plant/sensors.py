"""Sensor models. Ideal for now: exact specific force and body rates, a fixed magnetic field,
barometric pressure from altitude (ISA), and an exact GPS fix at its own rate.

A noisy model replaces one of these by offering the same ``measure`` method.
"""

from __future__ import annotations

from dataclasses import dataclass

from plant.rigid_body import RigidBodyState
from sitl.common.frames import Home, Vector3, flip, rotate_inverse
from sitl.common.samples import GpsSample, ImuSample

# Earth field at PX4's default SITL home (Zurich), NED [gauss], flipped once to NWU.
EARTH_FIELD_NWU: Vector3 = flip((0.2145, 0.0064, 0.4301))


def isa_pressure_hpa(altitude_amsl: float) -> float:
    """International Standard Atmosphere pressure [hPa] below 11 km."""
    return 1013.25 * (1.0 - 2.25577e-5 * altitude_amsl) ** 5.25588


def isa_temperature_c(altitude_amsl: float) -> float:
    return 15.0 - 0.0065 * altitude_amsl


@dataclass(frozen=True)
class IdealImu:
    """Accelerometer, gyroscope, magnetometer and barometer without noise or bias."""

    home: Home
    gravity: float

    def measure(self, time_usec: int, s: RigidBodyState, acceleration: Vector3) -> ImuSample:
        ax, ay, az = acceleration
        specific_force = rotate_inverse(s.attitude, (ax, ay, az + self.gravity))
        altitude = self.home.alt_m + s.position[2]
        return ImuSample(
            time_usec,
            specific_force,
            s.angular_rate,
            rotate_inverse(s.attitude, EARTH_FIELD_NWU),
            isa_pressure_hpa(altitude),
            altitude,
            isa_temperature_c(altitude),
        )


@dataclass(frozen=True)
class IdealGps:
    """An exact 3-D fix at ``rate_hz``."""

    home: Home
    rate_hz: float = 10.0

    def measure(self, time_usec: int, s: RigidBodyState) -> GpsSample:
        lat, lon, alt = self.home.to_geodetic(s.position)
        return GpsSample(time_usec, float(lat), float(lon), float(alt), s.velocity)
