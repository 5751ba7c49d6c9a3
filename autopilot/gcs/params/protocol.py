"""The MAVLink parameter protocol: PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET answered
with PARAM_VALUE, over a :class:`~autopilot.gcs.params.table.ParameterTable`."""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink

from autopilot.gcs.link import Outbox, Peer, addressed_to_us
from autopilot.gcs.params.definitions import ParamDef
from autopilot.gcs.params.encoding import (
    REAL32,
    Value,
    decode_param_id,
    decode_value,
    encode_value,
    float32_decimal,
    is_integer_type,
)
from autopilot.gcs.params.table import ParameterTable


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
    integer_type = is_integer_type(param_type)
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
    never floods the socket and other traffic keeps flowing. That is also the bound on what
    PARAM_REQUEST_LIST can make the vehicle send (one small request buys a whole list): at most
    ``batch / interval`` PARAM_VALUEs a second however many ask, and at most ``max_streams``
    requesters at once (another one's request is dropped; it asks again, as for a lost reply).
    """

    def __init__(self, table: ParameterTable, outbox: Outbox, *, batch: int = 50,
                 interval: float = 0.0, max_streams: int = 8) -> None:
        if batch < 1 or max_streams < 1:
            raise ValueError("batch and max_streams must be at least 1")
        self.table = table
        self.outbox = outbox
        self.batch = batch
        self.interval = interval
        self.max_streams = max_streams
        self.refused_lists = 0  # list requests dropped: max_streams were streaming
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
            if peer not in self._streams and len(self._streams) >= self.max_streams:
                self.refused_lists += 1
                return True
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
            for notice in self.table.take_notices():  # a pair waiting for its partner
                self.outbox.statustext(mavlink.MAV_SEVERITY_INFO, notice)
        else:
            self.outbox.reply(peer, param_value_message(self.table, index))
            self.outbox.statustext(mavlink.MAV_SEVERITY_WARNING, reason)

