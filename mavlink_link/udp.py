"""A UDP MAVLink endpoint: one socket, one parser per peer, bad data counted and dropped."""

from __future__ import annotations

import select
import socket
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

Address = tuple[str, int]


@dataclass
class EndpointStats:
    datagrams_in: int = 0
    datagrams_out: int = 0
    bad_datagrams: int = 0


class UdpEndpoint:
    """Non-blocking UDP socket speaking MAVLink 2.

    ``receive`` drains every waiting datagram and returns the decoded messages with the address
    they came from. A malformed datagram (bad CRC, garbage, truncation) is counted in
    ``stats.bad_datagrams`` and skipped: it never raises and never stops the caller.
    """

    def __init__(self, host: str, port: int, system_id: int, component_id: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address: Address = self.sock.getsockname()
        self.link = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.stats = EndpointStats()
        self._parsers: dict[Address, mavlink.MAVLink] = {}

    def close(self) -> None:
        self.sock.close()

    def send(self, data: bytes, address: Address) -> None:
        try:
            self.sock.sendto(data, address)
            self.stats.datagrams_out += 1
        except (BlockingIOError, ConnectionRefusedError):
            pass  # UDP: a full buffer or an absent peer is a lost datagram, as on a real link

    def send_message(self, message: mavlink.MAVLink_message, address: Address) -> bytes:
        data = message.pack(self.link)
        self.send(data, address)
        return data

    def wait(self, timeout: float) -> bool:
        """Block until a datagram is readable or ``timeout`` seconds pass."""
        readable, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        return bool(readable)

    def receive_from(self, peer: Address, on_foreign: Callable[[bytes, Address], None],
                     limit: int = 1000) -> list[mavlink.MAVLink_message]:
        """The messages of ``peer``'s waiting datagrams; any other sender's datagram goes to
        ``on_foreign`` unparsed (a flood costs a read, not a parse). At most ``limit``
        datagrams per call, so a flood cannot hold the caller here."""
        out: list[mavlink.MAVLink_message] = []
        for _ in range(limit):
            try:
                data, address = self.sock.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError):
                break
            self.stats.datagrams_in += 1
            if address != peer:
                on_foreign(data, address)
                continue
            messages, malformed = self._decode(data, address)
            if malformed:
                self.stats.bad_datagrams += 1
            out.extend(messages)
        return out

    def decode(self, data: bytes, address: Address) -> list[mavlink.MAVLink_message]:
        """The valid messages of one datagram (as :meth:`receive` would give them)."""
        messages, malformed = self._decode(data, address)
        if malformed:
            self.stats.bad_datagrams += 1
        return messages

    def receive(self) -> list[tuple[mavlink.MAVLink_message, Address]]:
        """Decode every datagram waiting on the socket (never blocks)."""
        out: list[tuple[mavlink.MAVLink_message, Address]] = []
        while True:
            try:
                data, address = self.sock.recvfrom(65535)
            except (BlockingIOError, ConnectionRefusedError):
                return out
            self.stats.datagrams_in += 1
            messages, malformed = self._decode(data, address)
            if malformed:
                self.stats.bad_datagrams += 1
            out.extend((m, address) for m in messages)

    def _decode(
        self, data: bytes, address: Address
    ) -> tuple[list[mavlink.MAVLink_message], bool]:
        """(the whole, valid messages in a datagram, whether anything in it was malformed).

        A datagram holds whole messages: garbage, a bad CRC, a cut-off message or an empty
        datagram marks it malformed; the valid messages before the damage are still delivered.
        """
        parser = self._parsers.get(address)
        if parser is None:
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            self._parsers[address] = parser
        try:
            messages = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed payloads even when robust
            messages, leftover = [], True
        else:
            leftover = parser.buf_len() > 0
        good = [m for m in messages if m.get_type() != "BAD_DATA"]
        malformed = not good or leftover or len(good) != len(messages)
        if malformed:  # drop any partial message so the next datagram starts clean
            parser.buf = bytearray()
            parser.buf_index = 0
        return good, malformed
