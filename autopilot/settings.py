"""Flight settings a user tunes besides the controller gains (all MAVLink parameters too)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class FlightSettings:
    cruise_speed: float = 5.0  # m/s, mission legs (MPC_XY_CRUISE)
    max_speed: float = 12.0  # m/s (MPC_XY_VEL_MAX)
    max_acceleration: float = 3.0  # m/s^2 along a leg (MPC_ACC_HOR)
    climb_speed: float = 3.0  # m/s (MPC_Z_VEL_MAX_UP)
    descent_speed: float = 1.5  # m/s (MPC_Z_VEL_MAX_DN)
    land_speed: float = 0.7  # m/s, final descent (MPC_LAND_SPEED)
    takeoff_altitude: float = 2.5  # m above home (MIS_TAKEOFF_ALT)
    rtl_altitude: float = 15.0  # m above home (RTL_RETURN_ALT)
    acceptance_radius: float = 0.5  # m, default waypoint acceptance (NAV_ACC_RAD)
    offboard_timeout: float = 0.5  # s without setpoints before leaving offboard (COM_OF_LOSS_T)
    max_yaw_rate: float = math.radians(45.0)  # rad/s, mission yaw turns (MPC_YAWRAUTO_MAX)
    auto_disarm_delay: float = 2.0  # s landed after a flight before disarming (COM_DISARM_LAND)
    preflight_disarm_delay: float = 10.0  # s armed without taking off (COM_DISARM_PRFLT)
