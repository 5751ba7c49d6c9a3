"""Flight settings a user tunes besides the controller gains (all MAVLink parameters too).

Each setting is declared once on its field (:func:`autopilot.parameters.param`): its PX4 name,
range (in the units a ground station shows), unit and description. The flight envelope is
among them: speeds, accelerations and jerk every setpoint keeps (:meth:`FlightSettings.limits`,
used by :mod:`autopilot.navigation`), and the tilt every controller's attitude reference keeps
(MPC_TILTMAX_AIR, read by the controllers through the flight stack).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from autopilot.control.interface import DEFAULT_TILT_MAX
from autopilot.navigation.smoothing import Limits
from autopilot.parameters import check_declared, declared, param
from sitl_common.config import ConfigError

SPEED_MIN, SPEED_MAX = 0.1, 20.0  # m/s
ALT_MIN, ALT_MAX = 1.0, 500.0  # m above home
# COM_RC_IN_MODE's values as used here (PX4's RcInMode; no RC here, so 1, 2 and 3 all mean the
# joystick over MAVLink): 4 disables manual control and its loss failsafe; 0 (RC only) and 4
# leave MANUAL_CONTROL unused
RC_IN_MODE_NONE = 4
RC_IN_MODES_WITHOUT_STICKS = (0, RC_IN_MODE_NONE)


@dataclass(frozen=True)
class FlightSettings:
    """Speeds, altitudes and timeouts of missions, offboard control and disarming, the flight
    envelope and the geofence (PX4 names)."""

    cruise_speed: float = param(5.0, "MPC_XY_CRUISE", min=SPEED_MIN, max=SPEED_MAX, unit="m/s",
                                doc="Horizontal speed on mission legs [m/s]")
    max_speed: float = param(12.0, "MPC_XY_VEL_MAX", min=SPEED_MIN, max=SPEED_MAX, unit="m/s",
                             doc="Maximum horizontal speed [m/s]")
    max_acceleration: float = param(3.0, "MPC_ACC_HOR", min=0.1, max=20.0, unit="m/s^2",
                                    doc="Maximum horizontal acceleration of setpoints [m/s^2]")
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
                                     doc="Horizontal distance within which an item counts as "
                                     "reached [m]")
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
    # PX4's geofence distances, 0 (off) by default as in PX4's geofence_params.c: when set, a
    # commanded target or mission item beyond them is refused at the door
    # (autopilot.gcs.checks, as PX4's navigator refuses a reposition outside the fence) and
    # flying beyond them is a breach (autopilot.commander.geofence, GF_ACTION).
    max_distance: float = param(
        0.0, "GF_MAX_HOR_DIST", min=0.0, max=100_000.0, unit="m",
        doc="Farthest from home a commanded target or mission item may be, and the geofence's "
        "horizontal limit [m] (0: no limit)")
    max_altitude: float = param(
        0.0, "GF_MAX_VER_DIST", min=0.0, max=10_000.0, unit="m",
        doc="Highest above home a commanded target or mission item may be, and the geofence's "
        "height limit [m] (0: no limit)")

    # The flight envelope's and the geofence's parameters, after the older ones (new
    # parameters go at the end so the wire indices of the others stay).
    acc_up: float = param(4.0, "MPC_ACC_UP_MAX", min=0.1, max=15.0, unit="m/s^2",
                          doc="Maximum upward acceleration of setpoints [m/s^2]")
    acc_down: float = param(3.0, "MPC_ACC_DOWN_MAX", min=0.1, max=15.0, unit="m/s^2",
                            doc="Maximum downward acceleration of setpoints [m/s^2]")
    jerk: float = param(4.0, "MPC_JERK_AUTO", min=0.5, max=80.0, unit="m/s^3",
                        doc="Maximum jerk of setpoints, per axis [m/s^3]")
    # rad in the field, deg on the wire
    tilt_max: float = param(
        DEFAULT_TILT_MAX, "MPC_TILTMAX_AIR", min=20.0, max=89.0, unit="deg",
        to_wire=math.degrees, from_wire=math.radians,
        doc="Maximum tilt of every controller's attitude reference [deg]")
    altitude_radius: float = param(0.8, "NAV_MC_ALT_RAD", min=0.05, max=200.0, unit="m",
                                   doc="Vertical distance within which an item counts as "
                                   "reached [m]")
    geofence_action: int = param(
        2, "GF_ACTION", min=0, max=5, integer=True,
        doc="Geofence breach action: 0 none, 1 warning, 2 hold, 3 return, 4 terminate "
        "(rotors off), 5 land")
    # The failure detector (autopilot.commander.failure_detector) and its response, PX4 1.14's
    # parameters; CBRK_FLIGHTTERM's default differs from PX4's 121212 (README, "Failure
    # detector"): here a vehicle past the limits is terminated, so a crash ends as one.
    fail_roll: int = param(60, "FD_FAIL_R", min=0, max=180, integer=True, unit="deg",
                           doc="Failure detector: maximum roll before an attitude failure "
                           "(0: off) [deg]")
    fail_pitch: int = param(60, "FD_FAIL_P", min=0, max=180, integer=True, unit="deg",
                            doc="Failure detector: maximum pitch before an attitude failure "
                            "(0: off) [deg]")
    fail_roll_time: float = param(0.3, "FD_FAIL_R_TTRI", min=0.02, max=5.0, unit="s",
                                  doc="Time the roll must exceed FD_FAIL_R to be a failure [s]")
    fail_pitch_time: float = param(0.3, "FD_FAIL_P_TTRI", min=0.02, max=5.0, unit="s",
                                   doc="Time the pitch must exceed FD_FAIL_P to be a failure "
                                   "[s]")
    flight_termination_breaker: int = param(
        0, "CBRK_FLIGHTTERM", min=0, max=121212, integer=True,
        doc="Circuit breaker for flight termination: 121212 disables it (an attitude failure "
        "in flight then only warns); any other value terminates (rotors off)")
    # The gyro calibration (issue 20), appended: MAV_CMD_PREFLIGHT_CALIBRATION's gyro offsets,
    # body FRD as PX4 stores them, subtracted from every gyro sample before the estimator.
    gyro_offset: tuple[float, float, float] = param(
        (0.0, 0.0, 0.0), "CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF", "CAL_GYRO0_ZOFF",
        min=-1.0, max=1.0, unit="rad/s",
        doc=("Gyro X offset (FRD) [rad/s]", "Gyro Y offset (FRD) [rad/s]",
             "Gyro Z offset (FRD) [rad/s]"))
    # The level-horizon calibration (issue 20), appended: MAV_CMD_PREFLIGHT_CALIBRATION
    # param5 = 2's board offsets, the IMU's roll and pitch in the body (FRD, deg, as PX4 stores
    # them), taken out of every IMU sample before the estimator.
    board_offset: tuple[float, float] = param(
        (0.0, 0.0), "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF", min=-45.0, max=45.0, unit="deg",
        doc=("Board rotation X (roll) offset [deg]", "Board rotation Y (pitch) offset [deg]"))
    # Manual control (issue 20), appended: PX4's stick mapping of Position, Altitude and
    # Stabilized modes (autopilot.navigation.manual) and its manual-control-loss failsafe
    # (autopilot.commander.commander), with PX4's names, ranges and defaults.
    manual_speed: float = param(10.0, "MPC_VEL_MANUAL", min=3.0, max=20.0, unit="m/s",
                                doc="Horizontal speed at full stick in Position mode [m/s]")
    # deg/s in the field too (its range starts at 0, which a radian field would blur)
    manual_yaw_rate: float = param(
        150.0, "MPC_MAN_Y_MAX", min=0.0, max=400.0, unit="deg/s",
        doc="Yaw rate at full stick in Stabilized, Altitude and Position mode [deg/s]")
    manual_yaw_tau: float = param(0.08, "MPC_MAN_Y_TAU", min=0.0, max=5.0, unit="s",
                                  doc="Time constant of the yaw stick's filter (0: none; not "
                                  "in Stabilized) [s]")
    stick_deadzone: float = param(0.1, "MPC_HOLD_DZ", min=0.0, max=1.0,
                                  doc="Stick deadzone in Position and Altitude mode (not the "
                                  "tilt and throttle of Stabilized)")
    xy_expo: float = param(0.6, "MPC_XY_MAN_EXPO", min=0.0, max=1.0,
                           doc="Horizontal stick expo in Position mode (0 linear, 1 cubic)")
    z_expo: float = param(0.6, "MPC_Z_MAN_EXPO", min=0.0, max=1.0,
                          doc="Throttle stick expo in Position and Altitude mode (0 linear, "
                          "1 cubic)")
    yaw_expo: float = param(0.6, "MPC_YAW_EXPO", min=0.0, max=1.0,
                            doc="Yaw stick expo in Position and Altitude mode (0 linear, "
                            "1 cubic)")
    # rad in the field, deg on the wire
    manual_tilt_max: float = param(
        math.radians(35.0), "MPC_MAN_TILT_MAX", min=1.0, max=70.0, unit="deg",
        to_wire=math.degrees, from_wire=math.radians,
        doc="Tilt at full stick in Stabilized and Altitude mode [deg]")
    manual_thrust_min: float = param(0.08, "MPC_MANTHR_MIN", min=0.0, max=1.0, unit="norm",
                                     doc="Collective thrust at the lowest throttle stick in "
                                     "Stabilized mode, a share of the maximum [norm]")
    rc_loss_timeout: float = param(0.5, "COM_RC_LOSS_T", min=0.0, max=35.0, unit="s",
                                   doc="Time without MANUAL_CONTROL before manual control "
                                   "counts as lost [s]")
    rc_loss_action: int = param(
        2, "NAV_RCL_ACT", min=1, max=6, integer=True,
        doc="Manual control loss action: 1 hold, 2 return, 3 land, 5 terminate (rotors "
        "off), 6 disarm (lockdown); 4 (not a PX4 value) none")
    rc_in_mode: int = param(
        3, "COM_RC_IN_MODE", min=0, max=4, integer=True,
        doc="Manual control input: 0 RC only (MANUAL_CONTROL ignored: no RC here), 1 joystick "
        "only, 2 RC and joystick with fallback, 3 RC or joystick keep first, 4 none")
    rc_loss_exceptions: int = param(
        0, "COM_RCL_EXCEPT", min=0, max=7, integer=True,
        doc="Modes where manual control loss is ignored (bits): 0 Mission, 1 Hold (and "
        "Takeoff), 2 Offboard")
    # Follow Me (issue 20), appended: PX4 1.13+'s FLW_TGT_* parameters with PX4's defaults
    # and ranges (autopilot.navigation.follow); PX4 gives FLW_TGT_HT and FLW_TGT_DST no
    # maximum: here RTL's altitude range and PX4's 100 m follow-distance ceiling.
    follow_height: float = param(8.0, "FLW_TGT_HT", min=8.0, max=ALT_MAX, unit="m",
                                 doc="Follow Me: height above home (FLW_TGT_ALT_M 2: above the "
                                 "target) [m]")
    follow_distance: float = param(8.0, "FLW_TGT_DST", min=1.0, max=100.0, unit="m",
                                   doc="Follow Me: horizontal distance from the target [m]")
    # rad in the field, deg on the wire
    follow_angle: float = param(
        math.pi, "FLW_TGT_FA", min=-180.0, max=180.0, unit="deg", to_wire=math.degrees,
        from_wire=math.radians,
        doc="Follow Me: angle from the target's course, clockwise (0 in front, 90 right, "
        "180 behind) [deg]")
    follow_responsiveness: float = param(
        0.1, "FLW_TGT_RS", min=0.0, max=1.0,
        doc="Follow Me: target filter; lower follows the target's positions more closely "
        "and filters less noise (used within [0.1, 1])")
    follow_altitude_mode: int = param(
        0, "FLW_TGT_ALT_M", min=0, max=2, integer=True,
        doc="Follow Me height: 0 above home, 1 above the terrain (flat: as 0), 2 above the "
        "target's altitude")
    follow_max_speed: float = param(
        5.0, "FLW_TGT_MAX_VEL", min=0.0, max=20.0, unit="m/s",
        doc="Follow Me: fastest tangential speed round the target when the angle or course "
        "changes [m/s]")
    # Failure injection (issue 20), appended: MAV_CMD_INJECT_FAILURE is DENIED while 0, as in
    # PX4 (autopilot.failure_injection); a scenario's [[autopilot.faults]] fly whatever it is.
    failure_injection: int = param(
        0, "SYS_FAILURE_EN", min=0, max=1, integer=True,
        doc="Enable failure injection (MAV_CMD_INJECT_FAILURE): 0 disabled, 1 enabled")
    # offboard loss (issue 20), appended: PX4's offboard loss action (failsafe.cpp
    # fromOffboardLossActParam), PX4's range and default
    offboard_loss_action: int = param(
        0, "COM_OBL_RC_ACT", min=0, max=7, integer=True,
        doc="Offboard loss action: 0 Position, 1 Altitude, 2 Stabilized (each Hold without "
        "manual control), 3 Return, 4 Land, 5 Hold, 6 terminate, 7 disarm")

    def __post_init__(self) -> None:
        check_declared(self)

    @property
    def limits(self) -> Limits:
        """The envelope the setpoint generators keep."""
        return Limits(self.max_speed, self.climb_speed, self.descent_speed,
                      self.max_acceleration, self.acc_up, self.acc_down, self.jerk,
                      self.max_yaw_rate)


def settings_from_params(values: Mapping[str, object], where: str,
                         base: FlightSettings | None = None) -> FlightSettings:
    """``base`` (default: the defaults) with the parameters ``values`` set, by their PX4 names
    in wire units (as a scenario's ``[autopilot.params]`` writes them). A ConfigError names
    ``where`` and the key for an unknown name or a value out of its range."""
    by_name = {spec.names[0]: (f.name, spec) for f, spec in declared(FlightSettings)}
    changes: dict[str, Any] = {}  # field name -> value, each checked against its field
    for key, value in values.items():
        if key not in by_name:
            raise ConfigError(f"{where}: unknown flight parameter {key!r} (expected one of: "
                              f"{', '.join(by_name)})")
        attr, spec = by_name[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: {key} must be a number, got {value!r}")
        field_value = spec.field_value(float(value))
        reason = spec.problem(field_value)
        if reason is not None:
            raise ConfigError(f"{where}: {key}: {reason}")
        changes[attr] = round(field_value) if spec.integer else field_value
    try:
        return replace(base or FlightSettings(), **changes)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from exc
