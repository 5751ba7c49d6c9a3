"""UDP channels to ground stations and API clients, and who is on them.

PX4's SITL convention: one channel sends to 127.0.0.1:14550 (ground stations such as
QGroundControl and MAVProxy listen there) and one to 127.0.0.1:14540 (MAVSDK and other API
clients). Each channel is one socket; every address that sends it a valid message becomes a
peer of that channel and gets its telemetry; replies go back on the socket the request came in
on, to the system and component that asked.

Only who belongs (DESIGN.md, "The ground-station face"):

* the sockets bind 127.0.0.1 unless told otherwise (``LinkSettings.bind_host``,
  ``--gcs-bind``), so nothing off this machine can reach them by accident;
* a learned peer stops getting telemetry after ``peer_timeout`` seconds of silence, and a
  channel learns at most ``max_peers`` (the configured address of each channel is kept);
* a datagram from port 0 cannot be answered and is dropped; a socket error on one datagram
  loses that datagram only; a flood is read ``max_datagrams`` at a time, so the simulator link
  keeps being served;
* with signing (:mod:`autopilot.gcs.signing`), an unsigned or badly signed message is dropped
  before its sender is heard at all, and the unsigned messages the spec lets through (radios)
  never make their sender a peer; without signing, a frame with the signed flag is dropped
  (it cannot be verified, and must not be read as unsigned).

Every destination has its own MAVLink sequence number, as a link has in PX4, so a ground
station's packet-loss figure (MAVProxy ``link``, QGroundControl's link statistics) is true; and
every message is fitted to its wire types first (:mod:`autopilot.gcs.wire`).
"""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from autopilot.gcs.signing import Signing, has_signature
from autopilot.gcs.wire import fit

SYSTEM_ID = 1  # PX4 SITL instance N flies as system N + 1 (set_system_id, once at start)
COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1
RECORDED = "gcs"  # the channel a ground station (QGroundControl) is on: its traffic is logged

Address = tuple[str, int]


@dataclass(frozen=True)
class Peer:
    """Who sent a message: the channel and address it came from and its MAVLink ids."""

    channel: str
    address: Address
    system_id: int
    component_id: int


def set_system_id(system_id: int) -> None:
    """This process's MAVLink system id (``python -m autopilot -i N``: N + 1, as PX4 SITL);
    set before any link is opened."""
    global SYSTEM_ID
    SYSTEM_ID = system_id


def addressed_to_us(msg: mavlink.MAVLink_message) -> bool:
    """True unless the message names another system or component as its target."""
    target_system = getattr(msg, "target_system", 0)
    target_component = getattr(msg, "target_component", 0)
    return target_system in (0, SYSTEM_ID) and target_component in (0, COMPONENT_ID)


class Outbox(Protocol):
    def reply(self, peer: Peer, msg: mavlink.MAVLink_message) -> None: ...

    def broadcast(self, msg: mavlink.MAVLink_message) -> None: ...

    def statustext(self, severity: int, text: str) -> None: ...


class FrameLog(Protocol):
    """Where the link logs the frames of its recorded channel (autopilot.gcs.tlog)."""

    def record(self, frame: bytes) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class LinkSettings:
    """Who may be a peer, and how much one poll reads."""

    bind_host: str = "127.0.0.1"  # "0.0.0.0": every interface (on purpose only)
    peer_timeout: float = 10.0  # s of silence before a learned peer gets no more telemetry
    max_peers: int = 8  # learned peers per channel
    max_datagrams: int = 256  # datagrams read per channel per poll

    def __post_init__(self) -> None:
        if not self.peer_timeout > 0:
            raise ValueError(f"peer timeout {self.peer_timeout} s must be > 0")
        if self.max_peers < 1 or self.max_datagrams < 1:
            raise ValueError("max_peers and max_datagrams must be at least 1")


@dataclass
class LinkStats:
    datagrams_in: int = 0
    bad_datagrams: int = 0  # not MAVLink, a bad CRC, cut off
    port_zero: int = 0  # from UDP source port 0: cannot be answered
    receive_errors: int = 0
    send_errors: int = 0  # a socket error on sending (that datagram is lost)
    peers_refused: int = 0  # messages from new addresses while a channel was full
    peers_expired: int = 0
    unsendable: int = 0  # messages skipped: a field could not be represented
    signed_unverifiable: int = 0  # signed frames on a link without signing: dropped


class _Destination:
    """Where datagrams go, with its own sequence number; ``heard`` is None for the configured
    peer (it never expires)."""

    def __init__(self, signing: Signing | None, heard: float | None) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        if signing is not None:
            self.mav.signing = signing.state
        self.heard = heard


@dataclass
class Channel:
    """One socket (on ``LinkSettings.bind_host``) and its peers."""

    name: str
    default_peer: Address | None  # where telemetry goes before anyone has spoken to us
    port: int = 0  # local port (0: any free port)
    sock: socket.socket | None = None
    peers: dict[Address, _Destination] = field(default_factory=dict)

    @property
    def address(self) -> Address:
        """The address the socket is bound to."""
        assert self.sock is not None
        address: Address = self.sock.getsockname()
        return address


class GcsLink:
    """The vehicle's side of the ground-station and API links (implements :class:`Outbox`)."""

    def __init__(self, channels: list[Channel], settings: LinkSettings | None = None,
                 signing: Signing | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.settings = settings or LinkSettings()
        self.signing = signing
        self.clock = clock
        self.stats = LinkStats()
        self.channels = {c.name: c for c in channels}
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._spare = _Destination(signing, None)  # for replies to peers we do not keep
        self._statustext_id = 0  # id shared by the chunks of one long STATUSTEXT
        # the ground-station tlog (autopilot.gcs.tlog): every frame of the RECORDED channel,
        # closed with the link
        self.log: FrameLog | None = None
        self.muted = False  # a mavlink_signal ``off`` failure: nothing is sent, all is heard
        for c in channels:
            c.sock = _bind(self.settings.bind_host, c.port)
            if c.default_peer is not None:
                c.peers[c.default_peer] = _Destination(signing, None)

    @property
    def sockets(self) -> list[socket.socket]:
        return [c.sock for c in self.channels.values() if c.sock is not None]

    def close(self) -> None:
        if self.signing is not None:
            self.signing.save()  # the streams' timestamps survive a restart
        for c in self.channels.values():
            if c.sock is not None:
                c.sock.close()
        if self.log is not None:
            self.log.close()
            self.log = None

    # --- receiving ---------------------------------------------------------------------------

    def poll(self) -> list[tuple[mavlink.MAVLink_message, Peer]]:
        """The valid messages waiting on every channel, with who sent them (never blocks)."""
        now = self.clock()
        out: list[tuple[mavlink.MAVLink_message, Peer]] = []
        for c in self.channels.values():
            log = self.log if c.name == RECORDED else None
            for data, address in self._read(c):
                for msg in self._decode(data):
                    if log is not None:
                        log.record(bytes(msg.get_msgbuf()))
                    if self.signing is None:
                        if has_signature(msg):  # no key to verify it: never read as unsigned
                            self.stats.signed_unverifiable += 1
                            continue
                    elif not self.signing.accept(msg):
                        continue
                    if self.signing is None or self.signing.trusted(msg):
                        self._heard(c, address, now)  # unsigned exceptions earn no peer slot
                    out.append((msg, Peer(c.name, address, msg.get_srcSystem(),
                                          msg.get_srcComponent())))
        return out

    def expire(self, now: float) -> None:
        """Forget learned peers silent for longer than ``peer_timeout``."""
        timeout = self.settings.peer_timeout
        for c in self.channels.values():
            silent = [a for a, d in c.peers.items() if d.heard is not None
                      and now - d.heard > timeout]
            for address in silent:
                del c.peers[address]
            self.stats.peers_expired += len(silent)

    def _read(self, c: Channel) -> list[tuple[bytes, Address]]:
        """Up to ``max_datagrams`` datagrams from ``c``; port 0 and socket errors dropped."""
        assert c.sock is not None
        datagrams = []
        for _ in range(self.settings.max_datagrams):
            try:
                data, address = c.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # an ICMP "port unreachable" for an earlier send: nothing to read
            except OSError:
                self.stats.receive_errors += 1
                break
            self.stats.datagrams_in += 1
            if address[1] == 0:
                self.stats.port_zero += 1
                continue
            datagrams.append((data, (address[0], address[1])))
        return datagrams

    def _decode(self, data: bytes) -> list[mavlink.MAVLink_message]:
        """The whole, valid messages of one datagram (a datagram holds whole messages, so
        the parser starts clean on each; anything malformed is counted and dropped)."""
        parser = self._parser
        parser.buf, parser.buf_index = bytearray(), 0
        try:
            messages = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some malformed payloads even when robust
            messages = [mavlink.MAVLink_bad_data(bytearray(data), "unparsable")]
        good = [m for m in messages if m.get_type() != "BAD_DATA"]
        if not good or len(good) != len(messages) or parser.buf_len() > 0:
            self.stats.bad_datagrams += 1
        parser.buf, parser.buf_index = bytearray(), 0
        return good

    def _heard(self, c: Channel, address: Address, now: float) -> None:
        """``address`` spoke: refresh it, or learn it if the channel has room."""
        known = c.peers.get(address)
        if known is not None:
            if known.heard is not None:
                known.heard = now
            return
        learned = sum(1 for d in c.peers.values() if d.heard is not None)
        if learned >= self.settings.max_peers:
            self.stats.peers_refused += 1
            return
        c.peers[address] = _Destination(self.signing, now)

    # --- sending -----------------------------------------------------------------------------

    def reply(self, peer: Peer, msg: mavlink.MAVLink_message) -> None:
        c = self.channels[peer.channel]
        destination = c.peers.get(peer.address, self._spare)
        self._send(c, msg, peer.address, destination)

    def broadcast(self, msg: mavlink.MAVLink_message) -> None:
        for c in self.channels.values():
            for i, (address, destination) in enumerate(list(c.peers.items())):
                self._send(c, msg, address, destination, record=i == 0)  # logged once

    def statustext(self, severity: int, text: str) -> None:
        """STATUSTEXT to everyone; text longer than the message's 50 characters goes out in
        chunks sharing an ``id`` (MAVLink 2), which ground stations join again."""
        data = text.encode()[:50 * 20]
        if len(data) <= 50:
            self.broadcast(mavlink.MAVLink_statustext_message(severity, data))
            return
        self._statustext_id = self._statustext_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        for seq, chunk in enumerate(chunks):
            self.broadcast(mavlink.MAVLink_statustext_message(severity, chunk,
                                                              self._statustext_id, seq))

    def _send(self, c: Channel, msg: mavlink.MAVLink_message, address: Address,
              destination: _Destination, record: bool = True) -> None:
        """Pack ``msg`` with the destination's sequence number and send it (and log it, if
        ``record`` and ``c`` is the recorded channel); a value that cannot be packed skips the
        message, a socket error loses the datagram; nothing goes out while :attr:`muted`."""
        if self.muted:
            return
        if not fit(msg):
            self.stats.unsendable += 1
            return
        try:
            data = msg.pack(destination.mav)
        except (struct.error, OverflowError, ValueError, TypeError):
            self.stats.unsendable += 1
            return
        destination.mav.seq = (destination.mav.seq + 1) % 256
        if record and self.log is not None and c.name == RECORDED:
            self.log.record(data)
        assert c.sock is not None
        try:
            c.sock.sendto(data, address)
        except (BlockingIOError, ConnectionRefusedError):
            pass  # UDP: a full buffer or an absent peer is a lost datagram, as on a real link
        except OSError:
            self.stats.send_errors += 1

    @property
    def bad_datagrams(self) -> int:
        return self.stats.bad_datagrams


def _bind(host: str, port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind((host, port))
    sock.setblocking(False)
    return sock
