"""The parameter definitions: one per MAVLink name, in wire order, with where each lives in the
configuration (the gains, the flight settings, the controller choice) and its range."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.gains import Gains
from autopilot.gcs.params.encoding import INT32, REAL32, TYPE_NAMES, Value
from autopilot.parameters import PARAM_ID_LEN
from autopilot.settings import FlightSettings


@dataclass
class ParamState:
    """Working copy of the configuration that parameter reads and writes act on.

    ``gains`` and ``settings`` hold the dataclass fields by name, so several writes can be
    combined before :class:`Gains` validates the result once: an NTSM pair must change
    together (from m, n = 3, 5 no single change keeps m < n < 2m).
    """

    gains: dict[str, Any]
    settings: dict[str, Any]
    composite: bool

    @classmethod
    def of(cls, gains: Gains, settings: FlightSettings, composite: bool) -> ParamState:
        return cls({f.name: getattr(gains, f.name) for f in fields(gains)},
                   {f.name: getattr(settings, f.name) for f in fields(settings)}, composite)


Reader = Callable[[ParamState], Value]
Writer = Callable[[ParamState, Value], None]


@dataclass(frozen=True)
class ParamDef:
    """One parameter: wire name and type, default and range, and where it lives in the state."""

    name: str  # at most 16 ASCII characters
    type: int  # MAV_PARAM_TYPE_REAL32 or MAV_PARAM_TYPE_INT32
    default: Value
    min: Value
    max: Value
    description: str
    read: Reader  # the wire value (units as on the wire) from the state
    write: Writer | None = None  # stores a checked wire value into the state; None: read-only
    odd: bool = False  # integer that must be odd (NTSM exponents)

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= PARAM_ID_LEN or not self.name.isascii():
            raise ValueError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if self.type not in TYPE_NAMES:
            raise ValueError(f"{self.name}: type must be REAL32 or INT32, got {self.type}")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default} outside "
                             f"[{self.min}, {self.max}]")

    @property
    def read_only(self) -> bool:
        return self.write is None

    @property
    def type_name(self) -> str:
        return TYPE_NAMES[self.type]


_DEFAULT_STATE = ParamState.of(Gains(), FlightSettings(), True)
GAIN_MIN, GAIN_MAX = 1e-3, 1e4
SPEED_MIN, SPEED_MAX = 0.1, 20.0
ALT_MIN, ALT_MAX = 1.0, 500.0


def _param(name: str, ptype: int, lo: Value, hi: Value, description: str, read: Reader,
           write: Writer | None, odd: bool = False) -> ParamDef:
    """A definition whose default is its value in the default Gains and FlightSettings."""
    return ParamDef(name, ptype, read(_DEFAULT_STATE), lo, hi, description, read, write, odd)


def _gain(name: str, attr: str, axis: int, description: str, ptype: int = REAL32,
          lo: Value = GAIN_MIN, hi: Value = GAIN_MAX, odd: bool = False) -> ParamDef:
    def read(s: ParamState) -> Value:
        v = s.gains[attr][axis]
        return int(v) if ptype == INT32 else float(v)

    def write(s: ParamState, v: Value) -> None:
        triple = list(s.gains[attr])
        triple[axis] = float(v)
        s.gains[attr] = tuple(triple)

    return _param(name, ptype, lo, hi, description, read, write, odd)


def _setting(name: str, attr: str, lo: float, hi: float, description: str,
             to_wire: Callable[[float], float] = float,
             from_wire: Callable[[float], float] = float) -> ParamDef:
    def read(s: ParamState) -> Value:
        return to_wire(s.settings[attr])

    def write(s: ParamState, v: Value) -> None:
        s.settings[attr] = from_wire(float(v))

    return _param(name, REAL32, lo, hi, description, read, write)


def _constant(name: str, value: int, description: str) -> ParamDef:
    return ParamDef(name, INT32, value, value, value, description, lambda s: value, None)


def _read_observer_input(s: ParamState) -> Value:
    return 0 if s.gains["observer_input"] == "commanded" else 1


def _write_observer_input(s: ParamState, v: Value) -> None:
    s.gains["observer_input"] = ("commanded", "applied")[int(v)]


def _read_composite(s: ParamState) -> Value:
    return int(s.composite)


def _write_composite(s: ParamState, v: Value) -> None:
    s.composite = bool(v)


def _definitions() -> tuple[ParamDef, ...]:
    xyz, rpy = "XYZ", "RPY"
    defs: list[ParamDef] = []
    defs += [_gain(f"HSMO_LPO_{a}", "l_po", i, f"Position HSMO gain L_po along {a} (Eq. 11-13)")
             for i, a in enumerate(xyz)]
    defs += [_gain(f"CNDI_K1_{a}", "k_p1", i, f"CNDI position gain k_{a.lower()}1 (Eq. 21)")
             for i, a in enumerate(xyz)]
    defs += [_gain(f"CNDI_K2_{a}", "k_p2", i, f"CNDI velocity gain k_{a.lower()}2 (Eq. 21)")
             for i, a in enumerate(xyz)]
    defs += [_gain(f"HSMO_LAO_{a}", "l_ao", i, f"Attitude HSMO gain L_ao, axis {a} (Eq. 17-19)")
             for i, a in enumerate(rpy)]
    defs += [_gain(f"NTSM_M_{a}", "m", i, f"NTSM exponent numerator m, axis {a}: odd, "
                   "m < n < 2m (Eq. 22)", INT32, 1, 99, odd=True) for i, a in enumerate(rpy)]
    defs += [_gain(f"NTSM_N_{a}", "n", i, f"NTSM exponent denominator n, axis {a}: odd, "
                   "m < n < 2m (Eq. 22)", INT32, 1, 99, odd=True) for i, a in enumerate(rpy)]
    defs += [_gain(f"NTSM_C_{a}", "c", i, f"NTSM sliding-surface weight c, axis {a} (Eq. 22)")
             for i, a in enumerate(rpy)]
    defs += [_gain(f"NTSM_K_{a}", "k", i, f"NTSM switching gain k, axis {a} (Eq. 23)")
             for i, a in enumerate(rpy)]
    defs += [
        _param("HSMO_OBS_IN", INT32, 0, 1, "Observer known input: 0 commanded virtual controls, "
               "1 applied (rotor-limited) ones (Eq. 11-13, 17-19)",
               _read_observer_input, _write_observer_input),
        _param("CTRL_COMPOSITE", INT32, 0, 1, "1 composite HSMO controller, 0 the traditional "
               "baseline without disturbance estimates (Sec. 4.1)",
               _read_composite, _write_composite),
        _setting("MPC_XY_CRUISE", "cruise_speed", SPEED_MIN, SPEED_MAX,
                 "Horizontal speed on mission legs [m/s]"),
        _setting("MPC_XY_VEL_MAX", "max_speed", SPEED_MIN, SPEED_MAX,
                 "Maximum horizontal speed [m/s]"),
        _setting("MPC_ACC_HOR", "max_acceleration", 0.1, 20.0,
                 "Horizontal acceleration along a leg [m/s^2]"),
        _setting("MPC_Z_VEL_MAX_UP", "climb_speed", SPEED_MIN, SPEED_MAX,
                 "Maximum climb speed [m/s]"),
        _setting("MPC_Z_VEL_MAX_DN", "descent_speed", SPEED_MIN, SPEED_MAX,
                 "Maximum descent speed [m/s]"),
        _setting("MPC_LAND_SPEED", "land_speed", SPEED_MIN, SPEED_MAX,
                 "Final descent speed when landing [m/s]"),
        _setting("MIS_TAKEOFF_ALT", "takeoff_altitude", ALT_MIN, ALT_MAX,
                 "Takeoff altitude above home [m]"),
        _setting("RTL_RETURN_ALT", "rtl_altitude", ALT_MIN, ALT_MAX,
                 "Return-to-launch altitude above home [m]"),
        _setting("NAV_ACC_RAD", "acceptance_radius", 0.05, 200.0,
                 "Default waypoint acceptance radius [m]"),
        _setting("COM_OF_LOSS_T", "offboard_timeout", 0.1, 60.0,
                 "Time without offboard setpoints before leaving offboard [s]"),
        _setting("MPC_YAWRAUTO_MAX", "max_yaw_rate", 1.0, 360.0,
                 "Maximum yaw rate in missions [deg/s] (radians inside)",
                 math.degrees, math.radians),
        _setting("COM_DISARM_LAND", "auto_disarm_delay", 0.0, 60.0,
                 "Time landed after a flight before disarming [s]"),
        _setting("COM_DISARM_PRFLT", "preflight_disarm_delay", 0.0, 600.0,
                 "Time armed on the ground without taking off before disarming [s]"),
        # Read at connect time by ground stations; fixed, no effect on the flight.
        _constant("SYS_AUTOSTART", 10015, "PX4 airframe id (10015: SITL quadrotor); "
                  "QGroundControl's airframe setup reads it"),
        _constant("MAV_TYPE", mavlink.MAV_TYPE_QUADROTOR, "MAV_TYPE of this vehicle "
                  "(2: quadrotor), as in its HEARTBEAT"),
        _constant("COM_RC_IN_MODE", 4, "Stick input source (4: none; there is no RC input, "
                  "control comes from missions, commands and offboard setpoints)"),
    ]
    return tuple(defs)


PARAMETERS: tuple[ParamDef, ...] = _definitions()
