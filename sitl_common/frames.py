"""Frames and units: the one module that knows how the project's frame maps to MAVLink's.

Internal convention (both processes, all files except MAVLink messages): the paper's frame.

* World: x north, y west, z up ("NWU"), metres, origin at home on the ground.
* Body: x forward, y left, z up ("FLU").
* Euler angles ZYX (yaw psi, pitch theta, roll phi), yaw counter-clockwise from north seen from
  above, as in Zhao et al. (2020), Eq. 2-3.

MAVLink speaks NED (world) and FRD (body). NWU -> NED and FLU -> FRD are the same flip,
F = diag(1, -1, -1), a rotation by pi about x. So for vectors v_ned = F v_nwu, for rotations
R_ned = F R_nwu F, which for a quaternion (w, x, y, z) is (w, x, -y, -z) and for Euler angles is
(phi, -theta, -psi). Everything here is its own inverse.

Yaw crosses the link in three forms, each with a named conversion here: NED yaw in rad
(ATTITUDE, SET_POSITION_TARGET_LOCAL_NED, DO_REPOSITION param4 as PX4 and MAVSDK send it),
yaw parameters in degrees clockwise from north (MISSION_ITEM param4) and compass headings in
degrees 0..360
(GLOBAL_POSITION_INT, VFR_HUD). No other module negates a yaw or a z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sitl_common.imports import without
from sitl_common.quaternions import Quaternion, Vector3

with without("dateutil.parser"):  # pymap3d's parser of time strings, for sidereal times we never
    import pymap3d  # ask (7 ms of a process's start-up; sitl_common/imports.py)

RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)


def flip(v: Sequence[float]) -> Vector3:
    """NWU <-> NED for world vectors and FLU <-> FRD for body vectors (same flip, self-inverse)."""
    return (v[0], -v[1], -v[2])


def flip_quaternion(q: Sequence[float]) -> Quaternion:
    """Body-to-world quaternion FLU->NWU <-> FRD->NED (conjugation by F, self-inverse)."""
    return (q[0], q[1], -q[2], -q[3])


def flip_euler(roll: float, pitch: float, yaw: float) -> Vector3:
    """ZYX Euler angles paper <-> NED/FRD: roll keeps its sign, pitch and yaw change sign."""
    return (roll, -pitch, -yaw)


def yaw_to_ned(yaw: float) -> float:
    """Paper-frame yaw (counter-clockwise from north) -> NED yaw (clockwise from north), rad."""
    return -yaw


def yaw_from_ned(yaw_ned: float) -> float:
    """NED yaw (clockwise from north) -> paper-frame yaw (counter-clockwise from north), rad."""
    return -yaw_ned


def yaw_from_mavlink_deg(degrees: float) -> float:
    """A MAVLink yaw parameter in degrees clockwise from north (MISSION_ITEM param4) ->
    paper-frame yaw in rad."""
    return yaw_from_ned(math.radians(degrees))


def heading_deg(yaw: float) -> float:
    """Compass heading in degrees, [0, 360), of a paper-frame yaw (GLOBAL_POSITION_INT.hdg,
    VFR_HUD.heading)."""
    return math.degrees(yaw_to_ned(yaw)) % 360.0


def heading_frd_to_world(v_frd: Sequence[float], yaw: float) -> Vector3:
    """A vector in the vehicle's heading frame as MAVLink's body frames carry it (x forward,
    y right, z down, turned by the yaw only: MAV_FRAME_BODY_NED, BODY_OFFSET_NED, as PX4 reads
    offboard velocities) -> paper-frame world vector, for the paper-frame ``yaw`` in rad."""
    x, y, z = flip(v_frd)  # forward, left, up
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * x - s * y, s * x + c * y, z)


@dataclass(frozen=True)
class Home:
    """Geodetic origin of the local frame: WGS-84 latitude/longitude in degrees, altitude AMSL.

    ``to_geodetic`` is pymap3d's exact NED -> geodetic conversion (its bits in about 5 us
    instead of 60: :class:`_Geodetic`); ``to_geodetic_linear`` is its first-order expansion
    about home, taken from pymap3d once, for messages sent every physics step. The two differ
    by terms of order d^2 / R: about 1 mm at 100 m from home and 10 cm at 1 km (altitude
    d^2 / 2R, plus meridian convergence horizontally), below HIL_STATE_QUATERNION's 1e-7 deg
    (1.1 cm) resolution near home.
    """

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0

    def __post_init__(self) -> None:
        h = 1.0  # metre steps for the Jacobian
        lat_n, lon_n, _ = pymap3d.ned2geodetic(h, 0.0, 0.0, self.lat_deg, self.lon_deg, self.alt_m)
        lat_e, lon_e, _ = pymap3d.ned2geodetic(0.0, h, 0.0, self.lat_deg, self.lon_deg, self.alt_m)
        object.__setattr__(self, "_jacobian", (
            (float(lat_n) - self.lat_deg) / h, (float(lon_n) - self.lon_deg) / h,
            (float(lat_e) - self.lat_deg) / h, (float(lon_e) - self.lon_deg) / h,
        ))
        object.__setattr__(self, "_geodetic", _Geodetic(self.lat_deg, self.lon_deg, self.alt_m))

    def to_geodetic_linear(self, position_nwu: Sequence[float]) -> tuple[float, float, float]:
        """First-order (tangent-plane) version of :meth:`to_geodetic`, for per-step messages."""
        dlat_n, dlon_n, dlat_e, dlon_e = self._jacobian  # type: ignore[attr-defined]
        n, e = position_nwu[0], -position_nwu[1]
        return (self.lat_deg + dlat_n * n + dlat_e * e, self.lon_deg + dlon_n * n + dlon_e * e,
                self.alt_m + position_nwu[2])

    def to_geodetic(self, position_nwu: Sequence[float]) -> tuple[float, float, float]:
        """Local paper-frame position -> (lat deg, lon deg, alt m AMSL): pymap3d's
        ``ned2geodetic``, bit for bit."""
        n, e, d = flip(position_nwu)
        return self._geodetic.ned2geodetic(n, e, d)  # type: ignore[attr-defined, no-any-return]

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vector3:
        """(lat deg, lon deg, alt m AMSL) -> local paper-frame position, via pymap3d."""
        n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg,
                                       self.alt_m)
        return flip((float(n), float(e), float(d)))


class _Geodetic:
    """pymap3d's ``ned2geodetic`` about one home (WGS-84, degrees), for one point at a time:
    ``enu2ecef`` (home's ECEF position and the rotation to it, computed once here with
    pymap3d's own calls), then ``ecef2geodetic`` (You 2000, eqn. 4, 7, 13) written out for a
    scalar. It makes the same floating-point operations on the same values in the same order
    and calls the same numpy functions where pymap3d calls numpy (``hypot``, ``arctan``,
    ``sin`` ...; numpy's may round differently from ``math``'s), so it returns the same bits
    (``tests/unit/test_geodetic.py`` holds it to pymap3d) without pymap3d's array handling:
    about 5 us a call instead of 60 (the GPS converts each fix). Near the poles or the Earth's
    centre, where pymap3d takes special branches, it calls pymap3d itself."""

    def __init__(self, lat0: float, lon0: float, h0: float) -> None:
        self.home = (lat0, lon0, h0)
        ell = pymap3d.Ellipsoid.from_name("wgs84")
        a, b = ell.semimajor_axis, ell.semiminor_axis
        x0, y0, z0 = pymap3d.geodetic2ecef(lat0, lon0, h0)
        lat, lon = np.radians(lat0), np.radians(lon0)
        self.origin = (float(x0), float(y0), float(z0))
        self.rotation = (float(np.cos(lat)), float(np.sin(lat)), float(np.cos(lon)),
                         float(np.sin(lon)))
        e = np.sqrt(a**2 - b**2)  # as ecef2geodetic computes it: a, b Python floats, E numpy
        self.ellipsoid = (a, b, float(e), float(e**2), a / b, a**2, b**2)
        self.beta_limit = math.pi / 2 - float(np.finfo(np.float64).eps)

    def ned2geodetic(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        # enu2ecef(e, n, -d, home): home's ECEF position + enu2uvw
        east, north, up = e, n, -d
        cos_lat, sin_lat, cos_lon, sin_lon = self.rotation
        t = cos_lat * up - sin_lat * north
        w = sin_lat * up + cos_lat * north
        u = cos_lon * t - sin_lon * east
        v = sin_lon * t + cos_lon * east
        x0, y0, z0 = self.origin
        x, y, z = x0 + u, y0 + v, z0 + w
        # ecef2geodetic: x**2 of an array is x * x, of a numpy scalar libm pow
        a, b, big_e, e2, a_over_b, a2, b2 = self.ellipsoid
        r2 = float(np.float64(math.sqrt(x * x + y * y + z * z)) ** 2)
        u = math.sqrt(0.5 * (r2 - e2) + 0.5 * float(np.hypot(r2 - e2, 2 * big_e * z)))  # 4a
        hxy = float(np.hypot(x, y))
        hue = float(np.hypot(u, big_e))
        if abs(u) <= 1e-8 or abs(hxy) <= 1e-8:  # pymap3d's isclose(u or hxy, 0) branch
            return self._pymap3d(n, e, d)
        beta = float(np.arctan(hue / u * z / hxy))  # 4b
        cos_beta = float(np.cos(beta))
        beta += ((b * u - a * hue + e2) * float(np.sin(beta))) / (
            a * hue * 1 / cos_beta - e2 * cos_beta)  # 13
        if not -self.beta_limit < beta < self.beta_limit:  # pymap3d's float32 patch
            return self._pymap3d(n, e, d)
        lat = float(np.arctan(a_over_b * float(np.tan(beta))))  # 4c
        lon = float(np.arctan2(y, x))
        alt = float(np.hypot(z - b * float(np.sin(beta)), hxy - a * float(np.cos(beta))))  # 7
        if x * x / a2 + y * y / a2 + z * z / b2 < 1:  # inside the ellipsoid
            alt = -alt
        return float(np.degrees(lat)), float(np.degrees(lon)), alt

    def _pymap3d(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        lat, lon, alt = pymap3d.ned2geodetic(n, e, d, *self.home)
        return float(lat), float(lon), float(alt)
