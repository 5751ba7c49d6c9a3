"""MAVLink parameters of the autopilot: the HSMO/CNDI/NTSM gains, the controller choice and the
flight settings as PX4-style parameters, served over the parameter protocol and kept in
QGroundControl / MAVProxy parameter files.

Encoding of INT32 values in the float ``param_value`` field: **bytewise**, as PX4 does (the
int32's four bytes reinterpreted as a float32; advertise :data:`PARAM_ENCODING_CAPABILITY` in
AUTOPILOT_VERSION). The clients agree as long as our HEARTBEAT says ``MAV_AUTOPILOT_PX4``:

* QGroundControl decodes PARAM_VALUE through ``mavlink_param_union_t`` (bytewise); only its
  ArduPilot plugin rewrites C-cast values first.
* MAVSDK's parameter client uses bitwise conversion unless the autopilot is ArduPilot, both for
  PARAM_VALUE and PARAM_SET.
* MAVProxy (``mavproxy_param.handle_px4_param_value``) decodes bytewise when component 1's
  HEARTBEAT said ``MAV_AUTOPILOT_PX4``, remembers the INT32 type and then encodes its PARAM_SETs
  bytewise too; before it knows the type it sends REAL32 with the plain number. So a PARAM_SET
  typed REAL32 (or any non-integer type) for an INT32 parameter is read as a C cast.

REAL32 values from the wire are float32; they are stored as the shortest decimal that gives the
same float32 (0.1, not 0.10000000149011612), so parameter files stay readable.
"""

from __future__ import annotations

import math
import numbers
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.gains import Gains
from autopilot.gcs.link import COMPONENT_ID, SYSTEM_ID, Outbox, Peer, addressed_to_us
from autopilot.settings import FlightSettings
from sitl.common.config import ConfigError

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32  # 9
INT32 = mavlink.MAV_PARAM_TYPE_INT32  # 6
# The MAV_PROTOCOL_CAPABILITY bit for AUTOPILOT_VERSION.capabilities (16), see module docstring.
PARAM_ENCODING_CAPABILITY = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
PARAM_ID_LEN = 16  # param_id field size; a 16-character name has no NUL

Value = int | float
ChangeCallback = Callable[[Gains, FlightSettings, bool], None]

# Integer MAV_PARAM_TYPEs that fit in the 4-byte field: struct format of the low bytes.
_INT_FORMATS = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}
_TYPE_NAMES = {REAL32: "REAL32", INT32: "INT32"}


# --- value encoding ---------------------------------------------------------------------------

def encode_value(value: Value, param_type: int) -> float:
    """The float ``param_value`` that carries ``value`` (bytewise for integer types)."""
    if param_type not in _INT_FORMATS:
        return float(value)
    fmt = _INT_FORMATS[param_type]
    raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


def decode_value(param_value: float, param_type: int) -> Value:
    """The value a bytewise-encoded ``param_value`` carries (float32 types: the number itself).

    Integers whose bit pattern is a signalling NaN do not survive Python's float; none of this
    table's ranges come near them.
    """
    if param_type not in _INT_FORMATS:
        return float(param_value)
    fmt = _INT_FORMATS[param_type]
    raw = struct.pack("<f", param_value)[: struct.calcsize(fmt)]
    return struct.unpack(fmt, raw)[0]


def float32_decimal(x: float) -> float:
    """The shortest decimal with the same float32 as ``x`` (what a REAL32 parameter really is)."""
    if not math.isfinite(x):
        return x
    target = struct.pack("<f", x)
    for digits in range(1, 10):
        candidate = float(f"{x:.{digits}g}")
        if struct.pack("<f", candidate) == target:
            return candidate
    return struct.unpack("<f", target)[0]


def decode_param_id(param_id: str | bytes) -> str:
    """A parameter name from a 16-byte param_id, NUL-terminated or (16 long) not."""
    if isinstance(param_id, bytes | bytearray):
        param_id = bytes(param_id).split(b"\0", 1)[0].decode("ascii", errors="replace")
    return param_id.split("\0", 1)[0][:PARAM_ID_LEN]


def _fmt(value: Value) -> str:
    """A number for a short message: 1e9, 0.001, 10000, 7."""
    if isinstance(value, int):
        return str(value)
    text = f"{value:g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}e{int(exponent)}"
    return text


def _as_number(raw: object) -> Value | None:
    """``raw`` as an int or float (strings parsed, hex allowed), None if it is not a number."""
    if isinstance(raw, bool):
        return None
    if isinstance(raw, numbers.Integral):
        return int(raw)
    if isinstance(raw, numbers.Real):
        return float(raw)
    if isinstance(raw, str):
        text = raw.strip()
        try:
            return int(text, 0)
        except ValueError:
            pass
        try:
            return float(text)
        except ValueError:
            return None
    return None


# --- definitions ------------------------------------------------------------------------------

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
        if self.type not in _TYPE_NAMES:
            raise ValueError(f"{self.name}: type must be REAL32 or INT32, got {self.type}")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default} outside "
                             f"[{self.min}, {self.max}]")

    @property
    def read_only(self) -> bool:
        return self.write is None

    @property
    def type_name(self) -> str:
        return _TYPE_NAMES[self.type]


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


# --- the table --------------------------------------------------------------------------------

class ParameterTable:
    """The parameter definitions in wire order and the configuration they expose and change.

    Every accepted change rebuilds the typed Gains / FlightSettings (``dataclasses.replace``,
    so Gains validates it) and calls each ``on_change`` callback with the new
    (gains, settings, composite), so the autopilot can apply them on its next control tick.
    """

    def __init__(self, gains: Gains | None = None, settings: FlightSettings | None = None,
                 composite: bool = True,
                 definitions: tuple[ParamDef, ...] = PARAMETERS) -> None:
        self.definitions = tuple(definitions)
        self._index = {d.name: i for i, d in enumerate(self.definitions)}
        if len(self._index) != len(self.definitions):
            raise ValueError("duplicate parameter names")
        self._gains = gains if gains is not None else Gains()
        self._settings = settings if settings is not None else FlightSettings()
        self._composite = composite
        self.on_change: list[ChangeCallback] = []

    def __len__(self) -> int:
        return len(self.definitions)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def names(self) -> list[str]:
        return [d.name for d in self.definitions]

    def index_of(self, name: str) -> int:
        """The wire index of ``name`` (KeyError if unknown)."""
        return self._index[name]

    def definition(self, name: str) -> ParamDef:
        return self.definitions[self._index[name]]

    def get(self, name: str) -> Value:
        """The current value of ``name`` in wire units (int for INT32; KeyError if unknown)."""
        return self.definition(name).read(self._state())

    def values(self) -> dict[str, Value]:
        state = self._state()
        return {d.name: d.read(state) for d in self.definitions}

    def gains(self) -> Gains:
        return self._gains

    def settings(self) -> FlightSettings:
        return self._settings

    def composite(self) -> bool:
        return self._composite

    def check(self, name: str, value: object) -> str | None:
        """Why ``set(name, value)`` would fail on this value alone (None if it would not).

        Cross-parameter rules (NTSM m < n < 2m) are left to :meth:`set_many`.
        """
        if name not in self._index:
            return f"{name}: unknown parameter"
        _, reason = self._coerce(self.definition(name), value, self._state())
        return None if reason is None else f"{name}: {reason}"

    def set(self, name: str, value: object) -> str | None:
        """Set one parameter: None on success, else the reason it was rejected (unchanged)."""
        return self.set_many({name: value})

    def set_many(self, values: Mapping[str, object]) -> str | None:
        """Set several parameters at once, all or none: None on success, else the first reason.

        The combined result is validated once, so an NTSM pair (m, n) can move together.
        """
        draft = self._state()
        for name, raw in values.items():
            if name not in self._index:
                return f"{name}: unknown parameter"
            defn = self.definition(name)
            value, reason = self._coerce(defn, raw, draft)
            if reason is not None:
                return f"{name}: {reason}"
            if defn.write is not None:
                defn.write(draft, value)
        built = self._build(draft)
        if isinstance(built, str):
            return f"{', '.join(values)}: {built}"
        self._gains, self._settings, self._composite = built
        for callback in self.on_change:
            callback(*built)
        return None

    def _state(self) -> ParamState:
        return ParamState.of(self._gains, self._settings, self._composite)

    @staticmethod
    def _coerce(defn: ParamDef, raw: object, state: ParamState) -> tuple[Value, str | None]:
        """``raw`` as the parameter's type, or the reason it does not fit (no cross checks)."""
        number = _as_number(raw)
        if number is None or not math.isfinite(number):
            shown = _fmt(number) if number is not None else repr(raw)[:16]
            return 0, f"{shown} is not a number"
        if defn.type == INT32:
            if isinstance(number, float):
                if not number.is_integer():
                    return 0, f"{_fmt(number)} is not an integer (INT32)"
                number = int(number)
        else:
            number = float(number)
        if defn.read_only:
            if number != defn.read(state):
                return 0, "read-only"
            return number, None
        if not defn.min <= number <= defn.max:
            return 0, f"{_fmt(number)} out of range [{_fmt(defn.min)}, {_fmt(defn.max)}]"
        if defn.odd and int(number) % 2 == 0:
            return 0, f"{_fmt(number)} must be odd"
        return number, None

    def _build(self, draft: ParamState) -> tuple[Gains, FlightSettings, bool] | str:
        """The typed objects for ``draft``, or why they are invalid."""
        for m, n in zip(draft.gains["m"], draft.gains["n"], strict=True):
            if not m < n < 2 * m:
                return f"need m < n < 2m, got m={_fmt(m)} n={_fmt(n)}"
        gain_changes = {k: v for k, v in draft.gains.items() if v != getattr(self._gains, k)}
        setting_changes = {k: v for k, v in draft.settings.items()
                           if v != getattr(self._settings, k)}
        try:
            gains = replace(self._gains, **gain_changes)
            settings = replace(self._settings, **setting_changes)
        except (ConfigError, TypeError, ValueError) as exc:
            return str(exc)
        return gains, settings, draft.composite


# --- the protocol -----------------------------------------------------------------------------

def param_value_message(table: ParameterTable, index: int) -> mavlink.MAVLink_param_value_message:
    """PARAM_VALUE for the parameter at ``index`` (INT32 encoded bytewise)."""
    defn = table.definitions[index]
    return mavlink.MAVLink_param_value_message(
        defn.name.encode("ascii"), encode_value(table.get(defn.name), defn.type), defn.type,
        len(table), index)


def decode_set_value(defn: ParamDef, param_value: float,
                     param_type: int) -> tuple[Value, str | None]:
    """The value a PARAM_SET carries for ``defn``, or why its type does not fit.

    INT32 parameter: integer param_type -> bytewise; if that lands outside the range but the
    float itself is a whole number inside it, the sender C-cast (the two never overlap:
    bytewise small ints are denormals, whole numbers are not). Other param_types -> C cast.
    REAL32 parameter: float param_type -> the float32 value; an integer type is a wrong type.
    """
    integer_type = param_type in _INT_FORMATS
    if defn.type == REAL32:
        if integer_type:
            return 0, f"{defn.name}: is REAL32, not an integer type"
        return float32_decimal(param_value), None
    if integer_type:
        value = decode_value(param_value, param_type)
        in_range = defn.min <= value <= defn.max
        cast_ok = (math.isfinite(param_value) and float(param_value).is_integer()
                   and defn.min <= param_value <= defn.max)
        if not in_range and cast_ok:
            value = int(param_value)
        return value, None
    return float32_decimal(param_value), None


class ParameterServer:
    """The parameter protocol (PARAM_REQUEST_LIST / _READ, PARAM_SET -> PARAM_VALUE) over a table.

    A list request is streamed by :meth:`tick`, at most ``batch`` PARAM_VALUEs per call (and a
    call at most every ``interval`` seconds), round-robin over the requesters, so a full list
    never floods the socket and other traffic keeps flowing.
    """

    def __init__(self, table: ParameterTable, outbox: Outbox, *, batch: int = 50,
                 interval: float = 0.0) -> None:
        if batch < 1:
            raise ValueError("batch must be at least 1")
        self.table = table
        self.outbox = outbox
        self.batch = batch
        self.interval = interval
        self._streams: dict[Peer, int] = {}  # requester -> next index to send
        self._last_batch = -math.inf

    @property
    def streaming(self) -> bool:
        return bool(self._streams)

    def handle(self, msg: mavlink.MAVLink_message, peer: Peer) -> bool:
        """Take a parameter message; True if consumed (False for others and ones not for us)."""
        kind = msg.get_type()
        if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
            return False
        if not addressed_to_us(msg):
            return False
        if kind == "PARAM_REQUEST_LIST":
            self._streams.pop(peer, None)  # a repeated request restarts, at the back
            self._streams[peer] = 0
        elif kind == "PARAM_REQUEST_READ":
            self._read(msg, peer)
        else:
            self._set(msg, peer)
        return True

    def tick(self, now: float) -> int:
        """Send the next batch of any list being streamed; returns how many were sent."""
        if not self._streams or now - self._last_batch < self.interval:
            return 0
        self._last_batch = now
        sent = 0
        while self._streams and sent < self.batch:
            for peer in list(self._streams):
                if sent >= self.batch:
                    break
                index = self._streams[peer]
                self.outbox.reply(peer, param_value_message(self.table, index))
                sent += 1
                if index + 1 >= len(self.table):
                    del self._streams[peer]
                else:
                    self._streams[peer] = index + 1
        return sent

    def announce(self, name: str) -> None:
        """Broadcast the current value of ``name`` (after a change made other than by PARAM_SET)."""
        self.outbox.broadcast(param_value_message(self.table, self.table.index_of(name)))

    def _read(self, msg: mavlink.MAVLink_message, peer: Peer) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(self.table):
                self.outbox.reply(peer, param_value_message(self.table, msg.param_index))
            else:
                self.outbox.statustext(mavlink.MAV_SEVERITY_INFO,
                                       f"[pm] unknown param index: {msg.param_index}")
            return
        name = decode_param_id(msg.param_id)
        if name in self.table:
            self.outbox.reply(peer, param_value_message(self.table, self.table.index_of(name)))
        else:  # as PX4: no PARAM_VALUE, a STATUSTEXT
            self.outbox.statustext(mavlink.MAV_SEVERITY_INFO, f"[pm] unknown param: {name}")

    def _set(self, msg: mavlink.MAVLink_message, peer: Peer) -> None:
        name = decode_param_id(msg.param_id)
        if name not in self.table:
            self.outbox.statustext(mavlink.MAV_SEVERITY_WARNING, f"{name}: unknown parameter")
            return
        index = self.table.index_of(name)
        value, reason = decode_set_value(self.table.definition(name), msg.param_value,
                                         msg.param_type)
        if reason is None:
            reason = self.table.set(name, value)
        if reason is None:
            self.outbox.broadcast(param_value_message(self.table, index))
        else:
            self.outbox.reply(peer, param_value_message(self.table, index))
            self.outbox.statustext(mavlink.MAV_SEVERITY_WARNING, reason)


# --- parameter files --------------------------------------------------------------------------

def _file_value(value: Value) -> str:
    return str(value) if isinstance(value, int) else repr(float(value))


def save_params(table: ParameterTable, path: str | Path,
                fmt: Literal["qgc", "mavproxy"] = "qgc") -> None:
    """Write every parameter: QGroundControl's format (default) or MAVProxy's ``param save``."""
    values = table.values()
    if fmt == "qgc":
        lines = [f"# Onboard parameters for Vehicle {SYSTEM_ID}", "#",
                 "# Stack: PX4 Pro (hsmo-sitl)", "# Vehicle: Multi-Rotor", "#",
                 "# Vehicle-Id Component-Id Name Value Type"]
        lines += [f"{SYSTEM_ID}\t{COMPONENT_ID}\t{d.name}\t{_file_value(values[d.name])}\t{d.type}"
                  for d in table.definitions]
    elif fmt == "mavproxy":
        lines = ["# hsmo-sitl parameters (MAVProxy param file: NAME value)"]
        lines += [f"{d.name:<16} {_file_value(values[d.name])}" for d in table.definitions]
    else:
        raise ValueError(f"unknown parameter file format {fmt!r}")
    Path(path).write_text("\n".join(lines) + "\n")


def _parse_line(table: ParameterTable, body: str) -> tuple[str, str] | str:
    """(name, value text) from one non-comment line, or what is wrong with it."""
    parts = body.replace(",", " ").split()
    if len(parts) == 2:  # MAVProxy: NAME value
        return parts[0], parts[1]
    if len(parts) != 5:  # QGroundControl: vehicle component name value type
        return ("expected 'NAME value' (MAVProxy) or 'vehicle component NAME value type' "
                f"(QGroundControl), got {len(parts)} fields")
    _, component, name, value, ptype = parts
    try:
        component_id, param_type = int(component), int(ptype)
    except ValueError:
        return "component id and type must be integers"
    if component_id != COMPONENT_ID:
        return f"component {component_id} is not the autopilot ({COMPONENT_ID})"
    if name in table and param_type != table.definition(name).type:
        defn = table.definition(name)
        shown = _TYPE_NAMES.get(param_type, "unsupported")
        return (f"{name}: type {param_type} ({shown}) in file, parameter is "
                f"{defn.type_name} ({defn.type})")
    return name, value


def load_params(table: ParameterTable, path: str | Path) -> list[str]:
    """Apply a QGroundControl or MAVProxy parameter file; the problems, one per bad line.

    Bad lines are reported with their line number and skipped; the good ones are applied
    together (one validation, one ``on_change``), or, if their combination is invalid, one by
    one in file order with each failure reported. A name given twice: the last line wins.
    """
    try:
        text = Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        return [f"{path}: cannot read parameter file: {exc}"]
    errors: list[tuple[int, str]] = []
    entries: dict[str, tuple[int, str]] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parsed = _parse_line(table, body)
        if isinstance(parsed, str):
            errors.append((lineno, parsed))
            continue
        name, value = parsed
        reason = table.check(name, value)
        if reason is not None:
            errors.append((lineno, reason))
            continue
        entries.pop(name, None)
        entries[name] = (lineno, value)
    ordered = sorted(entries.items(), key=lambda item: item[1][0])
    if ordered and table.set_many({name: value for name, (_, value) in ordered}) is not None:
        for name, (lineno, value) in ordered:
            reason = table.set(name, value)
            if reason is not None:
                errors.append((lineno, reason))
    return [f"line {lineno}: {reason}" for lineno, reason in sorted(errors)]
