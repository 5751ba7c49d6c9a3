"""Failure injection as PX4 SITL has it: MAV_CMD_INJECT_FAILURE, gated by SYS_FAILURE_EN
(DESIGN.md, "Failure injection").

Where PX4 enacts a failure: on the autopilot's side of the simulator link. Its
``simulator_mavlink`` module (and the failure-injection module behind it) blocks or freezes
what it reads from the simulator before the estimator sees it, and the motor failure is
applied to what goes out to the actuators; the simulator (jMAVSim, Gazebo) knows nothing of it.
So here too: :class:`FailureInjector` sits at the two ends of :class:`autopilot.flight_stack.
FlightStack` - :meth:`FailureInjector.sensed` corrupts the sensor frame as it arrives,
:meth:`FailureInjector.actuated` the rotor commands as they leave. The plant then flies
the failed command (its rotor model enacts a stopped, stuck or weak motor) and any simulator
that speaks the simulator link (jMAVSim) can stand in for ours. The controller never knows.

What each failure does (PX4's ``failure <unit> <type>`` names; instance 0 = every instance,
as PX4; the sensors here have one instance, 1):

* ``gyro``, ``accel``, ``mag``, ``baro``: ``off`` clears the sensor's HIL_SENSOR
  ``fields_updated`` bits (no new sample); ``stuck`` repeats the sample it had when the failure
  came, flagged as new.
* ``gps``: ``off`` drops every fix; ``stuck`` repeats the last fix (position and velocity) at
  the receiver's rate; ``wrong`` shifts every fix ``value`` m north (default
  :data:`GPS_WRONG_OFFSET_M`; PX4's newest build reports a degraded fix type instead).
* ``motor`` (instance i: the vehicle file's wire output i, 1-based as PX4's ``-i``): ``off``
  commands 0; ``stuck`` holds the command it had when the failure came; ``wrong`` (not a PX4
  motor type) scales the motor's *thrust* to ``value`` (0-1, default 0.5: a 50 % loss), i.e. a
  rotor-speed command by sqrt(value) (Eq. 1: T = k_L omega^2), a thrust command by value.
* ``battery``: ``off`` stops BATTERY_STATUS (SYS_STATUS reports the pack unknown); ``wrong``
  reports :data:`BATTERY_WRONG_REMAINING` left (PX4: just below the critical threshold).
* ``mavlink_signal`` (not implemented in PX4, which answers UNSUPPORTED): ``off`` silences the
  ground-station link; the autopilot still listens, so an ``ok`` restores it.

``ok`` clears a failure. Other units and types are UNSUPPORTED. A scenario schedules failures
in ``[[autopilot.faults]]`` (:func:`load_faults`), flown at their time whatever SYS_FAILURE_EN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from pymavlink.dialects.v20 import common as M

from sitl_common.config import ConfigError, check_keys, check_number, read_number, read_string
from sitl_common.samples import (
    SENSOR_ACCEL,
    SENSOR_BARO,
    SENSOR_GYRO,
    SENSOR_MAG,
    GpsSample,
    ImuSample,
    SensorFrame,
)

GPS_WRONG_OFFSET_M = 50.0  # default shift of a ``wrong`` GPS fix, north [m]
MOTOR_WRONG_THRUST = 0.5  # default thrust fraction of a ``wrong`` (weak) motor
BATTERY_WRONG_REMAINING = 0.06  # reported by a ``wrong`` battery (PX4's BAT_CRIT_THR is 0.07)
NEVER = 1 << 62  # us: a time after any flight's
METRES_PER_DEG_LAT = 111_320.0

GYRO, ACCEL, MAG, BARO = (M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_UNIT_SENSOR_ACCEL,
                          M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_UNIT_SENSOR_BARO)
GPS, BATTERY = M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_UNIT_SYSTEM_BATTERY
MOTOR, LINK = M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
OK, OFF, STUCK, WRONG = (M.FAILURE_TYPE_OK, M.FAILURE_TYPE_OFF, M.FAILURE_TYPE_STUCK,
                         M.FAILURE_TYPE_WRONG)

# PX4's console names (``failure <unit> <type>``), as a scenario file writes them
UNIT_NAMES = {"gyro": GYRO, "accel": ACCEL, "mag": MAG, "baro": BARO, "gps": GPS,
              "battery": BATTERY, "motor": MOTOR, "mavlink_signal": LINK}
TYPE_NAMES = {"ok": OK, "off": OFF, "stuck": STUCK, "wrong": WRONG}
SUPPORTED = {GYRO: {OFF, STUCK}, ACCEL: {OFF, STUCK}, MAG: {OFF, STUCK}, BARO: {OFF, STUCK},
             GPS: {OFF, STUCK, WRONG}, BATTERY: {OFF, WRONG}, MOTOR: {OFF, STUCK, WRONG},
             LINK: {OFF}}
IMU_BITS = {GYRO: SENSOR_GYRO, ACCEL: SENSOR_ACCEL, MAG: SENSOR_MAG, BARO: SENSOR_BARO}
FAULT_KEYS = {"t", "unit", "type", "instance", "value"}
VALUED_UNITS = (MOTOR, GPS)  # whose ``wrong`` failure takes a value (a scenario's ``value``)


def unit_name(unit: int) -> str:
    return next((n for n, u in UNIT_NAMES.items() if u == unit), f"unit {unit}")


def type_name(kind: int) -> str:
    return next((n for n, t in TYPE_NAMES.items() if t == kind), f"type {kind}")


class Fault(NamedTuple):
    """One failure (or its end, type ``ok``) at ``t`` s: MAV_CMD_INJECT_FAILURE's param1-3 and
    the value of the types that take one (NaN: the default)."""

    t: float
    unit: int
    type: int
    instance: int = 0
    value: float = math.nan

    def describe(self) -> str:
        which = f" {self.instance}" if self.instance else ""
        value = "" if math.isnan(self.value) else f" ({self.value:g})"
        return f"{unit_name(self.unit)}{which} {type_name(self.type)}{value}"


def problem(unit: int, kind: int, instance: int, value: float, motors: int) -> str | None:
    """Why this failure cannot be injected into a vehicle of ``motors`` rotors (the command is
    UNSUPPORTED), or None."""
    types = SUPPORTED.get(unit)
    if types is None:
        return f"failure unit {unit} not supported"
    if kind != OK and kind not in types:
        return f"{unit_name(unit)} failure {type_name(kind)} not supported"
    instances = motors if unit == MOTOR else 1
    if not 0 <= instance <= instances:
        return f"{unit_name(unit)} has no instance {instance} (0: all, 1-{instances})"
    if kind == WRONG and not math.isnan(value):
        low, high = ((0.0, 1.0) if unit == MOTOR else (-1e4, 1e4) if unit == GPS
                     else (-math.inf, math.inf))
        if not (math.isfinite(value) and low <= value <= high):
            return f"{unit_name(unit)} wrong value {value:g} outside [{low:g}, {high:g}]"
    return None


class FailureInjector:
    """The failures in force and the scheduled ones; the flight stack's two ends call
    :meth:`sensed` and :meth:`actuated` while :attr:`due_usec` says there is work (one integer
    comparison per step otherwise)."""

    def __init__(self, motors: int, thrust_command: bool = False,
                 schedule: Sequence[Fault] = ()) -> None:
        self.thrust_command = thrust_command  # the wire's controls are T / T_max
        self.schedule = sorted(schedule, key=lambda f: f.t)
        self.imu: dict[int, int] = {}  # gyro/accel/mag/baro -> OFF or STUCK
        self.gps = OK
        self.gps_offset_m = GPS_WRONG_OFFSET_M
        self.motors: list[tuple[int, float]] = [(OK, 1.0)] * motors  # (type, thrust fraction)
        self.battery = OK
        self.link_off = False
        self.motor_failed = False
        self.due_usec = NEVER  # the stack calls :meth:`sensed` from this time on
        self._stuck_imu: dict[int, ImuSample] = {}  # a stuck sensor's held sample
        self._stuck_gps: GpsSample | None = None
        self._stuck_motor: list[float | None] = [None] * motors
        self._update_due()

    @property
    def sensors_failed(self) -> bool:
        return bool(self.imu) or self.gps != OK

    def inject(self, fault: Fault) -> None:
        """Put a checked failure (:func:`problem` None) in force, or end it (``ok``)."""
        unit, kind = fault.unit, fault.type
        if unit in IMU_BITS:
            if kind == OK:
                self.imu.pop(unit, None)
            else:
                self.imu[unit] = kind
            self._stuck_imu.pop(unit, None)  # a stuck sensor freezes at the next sample
        elif unit == GPS:
            self.gps = kind
            self._stuck_gps = None
            self.gps_offset_m = GPS_WRONG_OFFSET_M if math.isnan(fault.value) else fault.value
        elif unit == MOTOR:
            self._inject_motor(fault)
        elif unit == BATTERY:
            self.battery = kind
        elif unit == LINK:
            self.link_off = kind == OFF
        self._update_due()

    def _inject_motor(self, fault: Fault) -> None:
        thrust = (MOTOR_WRONG_THRUST if math.isnan(fault.value) else fault.value
                  ) if fault.type == WRONG else 0.0 if fault.type == OFF else 1.0
        which = range(len(self.motors)) if fault.instance == 0 else (fault.instance - 1,)
        for i in which:
            self.motors[i] = (fault.type, thrust)
            self._stuck_motor[i] = None
        self.motor_failed = any(kind != OK for kind, _ in self.motors)

    def _update_due(self) -> None:
        if self.sensors_failed or self.motor_failed:
            self.due_usec = -1
        else:
            self.due_usec = round(self.schedule[0].t * 1e6) if self.schedule else NEVER

    def run_schedule(self, time_usec: int) -> list[Fault]:
        """Inject the scheduled failures due by ``time_usec``; those injected."""
        done = []
        while self.schedule and round(self.schedule[0].t * 1e6) <= time_usec:
            fault = self.schedule.pop(0)
            self.inject(fault)
            done.append(fault)
        self._update_due()
        return done

    # --- the two ends of the flight stack ----------------------------------------------------

    def sensed(self, frame: SensorFrame) -> SensorFrame:
        """The frame as the failed sensors deliver it."""
        imu = frame.imu
        if self.imu:
            imu = self._imu(imu)
        gps = frame.gps
        if gps is not None and self.gps != OK:
            gps = self._gps(gps)
        if imu is frame.imu and gps is frame.gps:
            return frame
        return frame._replace(imu=imu, gps=gps)

    def _imu(self, imu: ImuSample) -> ImuSample:
        bits = imu.fields_updated
        force, rate, field = imu.specific_force, imu.angular_rate, imu.magnetic_field
        pressure, altitude, temperature = imu.pressure_hpa, imu.pressure_altitude, imu.temperature
        for unit, kind in self.imu.items():
            if kind == OFF:
                bits &= ~IMU_BITS[unit]
                continue
            bits |= IMU_BITS[unit]  # stuck: reported as new, with the held value
            held = self._stuck_imu.setdefault(unit, imu)
            if unit == ACCEL:
                force = held.specific_force
            elif unit == GYRO:
                rate = held.angular_rate
            elif unit == MAG:
                field = held.magnetic_field
            else:
                pressure, altitude, temperature = (held.pressure_hpa, held.pressure_altitude,
                                                   held.temperature)
        return ImuSample(imu.time_usec, force, rate, field, pressure, altitude, temperature,
                         bits)

    def _gps(self, fix: GpsSample) -> GpsSample | None:
        if self.gps == OFF:
            return None
        if self.gps == STUCK:
            if self._stuck_gps is None:
                self._stuck_gps = fix
            return self._stuck_gps._replace(time_usec=fix.time_usec)
        return fix._replace(lat_deg=fix.lat_deg + self.gps_offset_m / METRES_PER_DEG_LAT)

    def actuated(self, controls: tuple[float, float, float, float]
                 ) -> tuple[float, float, float, float]:
        """The wire's controls as the failed motors take them."""
        out = list(controls)
        for i, (kind, thrust) in enumerate(self.motors):
            if kind == OK:
                continue
            if kind == STUCK:
                held = self._stuck_motor[i]
                if held is None:
                    held = self._stuck_motor[i] = controls[i]
                out[i] = held
            elif self.thrust_command:
                out[i] = controls[i] * thrust
            else:
                out[i] = controls[i] * math.sqrt(thrust)  # Eq. 1: T = k_L omega^2
        return (out[0], out[1], out[2], out[3])


def load_faults(items: object, where: str, motors: int) -> tuple[Fault, ...]:
    """A scenario's ``[[autopilot.faults]]`` for a vehicle of ``motors`` rotors: each ``{t,
    unit, type, instance, value}`` with PX4's unit and type names. Raises ConfigError naming
    the file and key."""
    if not isinstance(items, list):
        raise ConfigError(f"{where} must be a list of tables ([[autopilot.faults]])")
    return tuple(_fault(item, f"{where}[{i}]", motors) for i, item in enumerate(items))


def _fault(item: object, where: str, motors: int) -> Fault:
    if not isinstance(item, Mapping):
        raise ConfigError(f"{where} must be a table, got {item!r}")
    table: Mapping[str, Any] = item
    check_keys(table, FAULT_KEYS, where)
    t = read_number(table, "t", where, low=0.0)
    unit = _named(read_string(table, "unit", where), UNIT_NAMES, f"{where} 'unit'")
    kind = _named(read_string(table, "type", where), TYPE_NAMES, f"{where} 'type'")
    instance = int(read_number(table, "instance", where, default=0, low=0, integer=True))
    if "value" in table and not (kind == WRONG and unit in VALUED_UNITS):
        raise ConfigError(f"{where} 'value': a {unit_name(unit)} {type_name(kind)} failure "
                          "takes no value (only a wrong motor or gps does)")
    value = (check_number(table["value"], f"{where} 'value'") if "value" in table
             else math.nan)
    reason = problem(unit, kind, instance, value, motors)
    if reason is not None:
        raise ConfigError(f"{where}: {reason}")
    return Fault(t, unit, kind, instance, value)


def _named(name: str, names: Mapping[str, int], where: str) -> int:
    if name not in names:
        raise ConfigError(f"{where}: {name!r} is not one of {', '.join(names)}")
    return names[name]
