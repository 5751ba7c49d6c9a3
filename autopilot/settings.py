"""Flight settings a user tunes besides the controller gains (all MAVLink parameters too).

Each setting is declared once on its field (:func:`autopilot.parameters.param`): its PX4 name,
range (in the units a ground station shows), unit and description.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.parameters import check_declared, param

SPEED_MIN, SPEED_MAX = 0.1, 20.0  # m/s
ALT_MIN, ALT_MAX = 1.0, 500.0  # m above home


@dataclass(frozen=True)
class FlightSettings:
    """Speeds, altitudes and timeouts of missions, offboard control and disarming (PX4 names)."""

    cruise_speed: float = param(5.0, "MPC_XY_CRUISE", min=SPEED_MIN, max=SPEED_MAX, unit="m/s",
                                doc="Horizontal speed on mission legs [m/s]")
    max_speed: float = param(12.0, "MPC_XY_VEL_MAX", min=SPEED_MIN, max=SPEED_MAX, unit="m/s",
                             doc="Maximum horizontal speed [m/s]")
    max_acceleration: float = param(3.0, "MPC_ACC_HOR", min=0.1, max=20.0, unit="m/s^2",
                                    doc="Horizontal acceleration along a leg [m/s^2]")
    climb_speed: float = param(3.0, "MPC_Z_VEL_MAX_UP", min=SPEED_MIN, max=SPEED_MAX,
                               unit="m/s", doc="Maximum climb speed [m/s]")
    descent_speed: float = param(1.5, "MPC_Z_VEL_MAX_DN", min=SPEED_MIN, max=SPEED_MAX,
                                 unit="m/s", doc="Maximum descent speed [m/s]")
    land_speed: float = param(0.7, "MPC_LAND_SPEED", min=SPEED_MIN, max=SPEED_MAX, unit="m/s",
                              doc="Final descent speed when landing [m/s]")
    takeoff_altitude: float = param(2.5, "MIS_TAKEOFF_ALT", min=ALT_MIN, max=ALT_MAX, unit="m",
                                    doc="Takeoff altitude above home [m]")
    rtl_altitude: float = param(15.0, "RTL_RETURN_ALT", min=ALT_MIN, max=ALT_MAX, unit="m",
                                doc="Return-to-launch altitude above home [m]")
    acceptance_radius: float = param(0.5, "NAV_ACC_RAD", min=0.05, max=200.0, unit="m",
                                     doc="Default waypoint acceptance radius [m]")
    offboard_timeout: float = param(
        0.5, "COM_OF_LOSS_T", min=0.1, max=60.0, unit="s",
        doc="Time without offboard setpoints before leaving offboard [s]")
    # rad/s in the field, deg/s on the wire
    max_yaw_rate: float = param(
        math.radians(45.0), "MPC_YAWRAUTO_MAX", min=1.0, max=360.0, unit="deg/s",
        to_wire=math.degrees, from_wire=math.radians,
        doc="Maximum yaw rate in missions [deg/s] (radians inside)")
    auto_disarm_delay: float = param(
        2.0, "COM_DISARM_LAND", min=0.0, max=60.0, unit="s",
        doc="Time landed after a flight before disarming [s]")
    preflight_disarm_delay: float = param(
        10.0, "COM_DISARM_PRFLT", min=0.0, max=600.0, unit="s",
        doc="Time armed on the ground without taking off before disarming [s]")
    # What a ground station may ask for, checked at the door (autopilot.gcs.checks); PX4's
    # geofence distances, but always on (PX4's 0 = unlimited is not offered).
    max_distance: float = param(
        1000.0, "GF_MAX_HOR_DIST", min=1.0, max=100_000.0, unit="m",
        doc="Farthest from home a commanded target or mission item may be [m]")
    max_altitude: float = param(
        500.0, "GF_MAX_VER_DIST", min=1.0, max=10_000.0, unit="m",
        doc="Highest above home a commanded target or mission item may be [m]")

    def __post_init__(self) -> None:
        check_declared(self)
