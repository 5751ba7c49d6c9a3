"""The parameter definitions, one per MAVLink name in wire order, generated from declarations.

The gains dataclass of the running controller and :class:`FlightSettings` declare their
parameters on their fields (:func:`autopilot.parameters.param`); :func:`definitions_for` turns
every declared name into a :class:`ParamDef`, so names, ranges, units and descriptions are
stated once, on the field. The few parameters that are not dataclass fields are defined here:
the HSMO controller's switches and read-only constants that ground stations read.

Wire order: the gains, the controller's switches, the flight settings, the constants.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, fields
from functools import cache
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.gains import OBSERVER_INPUTS, OBSERVER_STARTS, Gains
from autopilot.gcs.params.encoding import INT32, REAL32, TYPE_NAMES, Value
from autopilot.parameters import PARAM_ID_LEN, ParamSpec, declared
from autopilot.settings import FlightSettings


@dataclass
class ParamState:
    """Working copy of the configuration that parameter reads and writes act on.

    ``gains`` and ``settings`` hold the dataclass fields by name, so several writes can be
    combined before the gains dataclass validates the result once: an NTSM pair must change
    together (from m, n = 3, 5 no single change keeps m < n < 2m).
    """

    gains: dict[str, Any]
    settings: dict[str, Any]
    composite: bool

    @classmethod
    def of(cls, gains: Any, settings: FlightSettings, composite: bool) -> ParamState:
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
    unit: str = ""  # of the wire value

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


# --- parameters declared on dataclass fields -------------------------------------------------

Section = Literal["gains", "settings"]  # where a field's values live in a ParamState


def _declared(section: Section, cls: type) -> list[ParamDef]:
    """One definition per MAVLink name of each field of ``cls`` declared with ``param()``."""
    return [_field_param(section, f, spec, index)
            for f, spec in declared(cls) for index in range(len(spec.names))]


def _field_param(section: Section, f: dataclasses.Field[Any], spec: ParamSpec,
                 index: int) -> ParamDef:
    """The definition of ``spec.names[index]``: element ``index`` of a tuple field, or the
    field itself. Its range, unit and description are the declaration's (in wire units)."""
    is_tuple = isinstance(f.default, tuple)

    def element(value: Any) -> Any:
        return value[index] if is_tuple else value

    def read(s: ParamState) -> Value:
        return _wire(spec, element(getattr(s, section)[f.name]))

    def write(s: ParamState, v: Value) -> None:
        values = getattr(s, section)
        new: Any = spec.field_value(float(v))
        if isinstance(element(values[f.name]), int):
            new = round(new)  # an int field stays an int
        if is_tuple:
            items = list(values[f.name])
            items[index] = new
            new = tuple(items)
        values[f.name] = new

    return ParamDef(spec.names[index], INT32 if spec.integer else REAL32,
                    _wire(spec, element(f.default)), _number(spec, spec.min),
                    _number(spec, spec.max), spec.description(index), read, write,
                    odd=spec.odd, unit=spec.unit)


def _wire(spec: ParamSpec, value: float) -> Value:
    """A field element as its parameter's wire value."""
    return _number(spec, spec.wire_value(value))


def _number(spec: ParamSpec, x: float) -> Value:
    """``x`` as the parameter's type: int for INT32, float for REAL32."""
    return int(x) if spec.integer else float(x)


# --- parameters that are not dataclass fields -------------------------------------------------

def _observer_input(default: str) -> ParamDef:
    """HSMO_OBS_IN: the ``observer_input`` string of the gains as 0 (commanded) / 1 (applied)."""

    def read(s: ParamState) -> Value:
        return OBSERVER_INPUTS.index(s.gains["observer_input"])

    def write(s: ParamState, v: Value) -> None:
        s.gains["observer_input"] = OBSERVER_INPUTS[int(v)]

    return ParamDef("HSMO_OBS_IN", INT32, OBSERVER_INPUTS.index(default), 0,
                    len(OBSERVER_INPUTS) - 1, "Observer known input: 0 commanded virtual "
                    "controls, 1 applied (rotor-limited) ones (Eq. 11-13, 17-19)", read, write)


def _observer_start(default: str) -> ParamDef:
    """HSMO_OBS_START: the ``observer_start`` string of the gains as 0 (at the first
    measurement) / 1 (at zero)."""

    def read(s: ParamState) -> Value:
        return OBSERVER_STARTS.index(s.gains["observer_start"])

    def write(s: ParamState, v: Value) -> None:
        s.gains["observer_start"] = OBSERVER_STARTS[int(v)]

    return ParamDef("HSMO_OBS_START", INT32, OBSERVER_STARTS.index(default), 0,
                    len(OBSERVER_STARTS) - 1, "Observers' first state starts at: 0 the first "
                    "measurement, 1 zero (Eq. 11-13, 17-19; takes effect at the next start)",
                    read, write)


def _read_composite(s: ParamState) -> Value:
    return int(s.composite)


def _write_composite(s: ParamState, v: Value) -> None:
    s.composite = bool(v)


CTRL_COMPOSITE = ParamDef(
    "CTRL_COMPOSITE", INT32, 1, 0, 1, "1 composite HSMO controller, 0 the traditional "
    "baseline without disturbance estimates (Sec. 4.1)", _read_composite, _write_composite)


def _controller_switches(gains_type: type) -> list[ParamDef]:
    """HSMO_OBS_IN for gains with an ``observer_input`` field, CTRL_COMPOSITE for the HSMO gains
    family (the composite law and its traditional baseline share them)."""
    switches = []
    observer_input = {f.name: f for f in fields(gains_type)}.get("observer_input")
    if observer_input is not None and isinstance(observer_input.default, str):
        switches.append(_observer_input(observer_input.default))
    observer_start = {f.name: f for f in fields(gains_type)}.get("observer_start")
    if observer_start is not None and isinstance(observer_start.default, str):
        switches.append(_observer_start(observer_start.default))
    if issubclass(gains_type, Gains):
        switches.append(CTRL_COMPOSITE)
    return switches


def _constant(name: str, value: int, description: str) -> ParamDef:
    return ParamDef(name, INT32, value, value, value, description, lambda s: value, None)


# Read at connect time by ground stations; fixed, no effect on the flight.
CONSTANTS = (
    _constant("SYS_AUTOSTART", 10015, "PX4 airframe id (10015: SITL quadrotor); "
              "QGroundControl's airframe setup reads it"),
    _constant("MAV_TYPE", mavlink.MAV_TYPE_QUADROTOR, "MAV_TYPE of this vehicle "
              "(2: quadrotor), as in its HEARTBEAT"),
)


@cache
def definitions_for(gains_type: type) -> tuple[ParamDef, ...]:
    """Every parameter, in wire order, of an autopilot whose controller takes ``gains_type``
    (any dataclass declared with ``param()``)."""
    return (*_declared("gains", gains_type), *_controller_switches(gains_type),
            *_declared("settings", FlightSettings), *CONSTANTS)
