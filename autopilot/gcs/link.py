"""UDP channels to ground stations and API clients.

PX4's SITL convention: one channel sends to 127.0.0.1:14550 (ground stations such as
QGroundControl and MAVProxy listen there) and one to 127.0.0.1:14540 (MAVSDK and other API
clients). Each channel is one socket; every address that sends to it becomes a peer of that
channel and gets its telemetry; replies go back on the socket the request came in on, to the
system and component that asked.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from mavlink_link.udp import Address, UdpEndpoint

SYSTEM_ID = 1
COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1


@dataclass(frozen=True)
class Peer:
    """Who sent a message: the channel and address it came from and its MAVLink ids."""

    channel: str
    address: Address
    system_id: int
    component_id: int


def addressed_to_us(msg: mavlink.MAVLink_message) -> bool:
    """True unless the message names another system or component as its target."""
    target_system = getattr(msg, "target_system", 0)
    target_component = getattr(msg, "target_component", 0)
    return target_system in (0, SYSTEM_ID) and target_component in (0, COMPONENT_ID)


class Outbox(Protocol):
    def reply(self, peer: Peer, msg: mavlink.MAVLink_message) -> None: ...

    def broadcast(self, msg: mavlink.MAVLink_message) -> None: ...

    def statustext(self, severity: int, text: str) -> None: ...


@dataclass
class Channel:
    name: str
    bind: Address  # local address (port 0: any free port)
    default_peer: Address | None  # where telemetry goes before anyone has spoken to us
    endpoint: UdpEndpoint | None = None
    peers: set[Address] = field(default_factory=set)


class GcsLink:
    """The vehicle's side of the ground-station and API links (implements :class:`Outbox`)."""

    def __init__(self, channels: list[Channel]) -> None:
        self.channels = {c.name: c for c in channels}
        # one MAVLink object for every outgoing message, so sequence numbers are per vehicle
        self.mav = mavlink.MAVLink(None, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        self._statustext_id = 0  # id shared by the chunks of one long STATUSTEXT
        for c in channels:
            c.endpoint = UdpEndpoint(c.bind[0], c.bind[1], SYSTEM_ID, COMPONENT_ID)
            if c.default_peer is not None:
                c.peers.add(c.default_peer)

    @property
    def sockets(self) -> list:
        return [c.endpoint.sock for c in self.channels.values() if c.endpoint]

    def close(self) -> None:
        for c in self.channels.values():
            if c.endpoint:
                c.endpoint.close()

    def poll(self) -> list[tuple[mavlink.MAVLink_message, Peer]]:
        """Every message waiting on every channel, with who sent it (never blocks)."""
        out = []
        for c in self.channels.values():
            assert c.endpoint is not None
            for msg, address in c.endpoint.receive():
                c.peers.add(address)
                out.append((msg, Peer(c.name, address, msg.get_srcSystem(),
                                      msg.get_srcComponent())))
        return out

    def reply(self, peer: Peer, msg: mavlink.MAVLink_message) -> None:
        c = self.channels[peer.channel]
        assert c.endpoint is not None
        c.endpoint.send(msg.pack(self.mav), peer.address)

    def broadcast(self, msg: mavlink.MAVLink_message) -> None:
        data = msg.pack(self.mav)
        for c in self.channels.values():
            assert c.endpoint is not None
            for address in c.peers:
                c.endpoint.send(data, address)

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

    @property
    def bad_datagrams(self) -> int:
        return sum(c.endpoint.stats.bad_datagrams for c in self.channels.values() if c.endpoint)
