"""The lockstep protocol of the simulator link (DESIGN.md, "Lockstep").

The plant sends step k and waits for the HIL_ACTUATOR_CONTROLS whose ``time_usec`` echoes it,
re-sending step k after a timeout; replies for any other step are ignored. The autopilot
answers a repeated step from its cached reply without running its controllers again.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from mavlink_link.codec import ActuatorCommand, decode_actuators
from mavlink_link.udp import Address, UdpEndpoint


class LinkTimeout(RuntimeError):
    """The peer did not answer within the give-up time."""


@dataclass
class LockstepStats:
    steps: int = 0
    resends: int = 0
    stale_replies: int = 0  # answers for another step, ignored
    late_replies: int = 0  # free-run: no answer before the next step was due


MessageHandler = Callable[[mavlink.MAVLink_message, Address], None]


class PlantLockstep:
    """Plant side: send a step, wait for its answer, re-send on timeout."""

    def __init__(
        self,
        endpoint: UdpEndpoint,
        resend_timeout: float = 0.05,
        give_up_after: float = 10.0,
        on_other_message: MessageHandler | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.resend_timeout = resend_timeout
        self.give_up_after = give_up_after
        self.on_other_message = on_other_message or (lambda msg, addr: None)
        self.stats = LockstepStats()

    def exchange(self, datagram: bytes, time_usec: int, peer: Address) -> ActuatorCommand:
        """Send step ``time_usec`` until the matching HIL_ACTUATOR_CONTROLS arrives."""
        endpoint = self.endpoint
        endpoint.send(datagram, peer)
        started = last_sent = time.monotonic()
        while True:
            now = time.monotonic()
            if now - last_sent >= self.resend_timeout:
                if now - started > self.give_up_after:
                    raise LinkTimeout(
                        f"no HIL_ACTUATOR_CONTROLS for t={time_usec} us within "
                        f"{self.give_up_after:.1f} s"
                    )
                endpoint.send(datagram, peer)
                self.stats.resends += 1
                last_sent = now
            if not endpoint.wait(self.resend_timeout - (now - last_sent)):
                continue
            for msg, address in endpoint.receive():
                if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    if msg.time_usec == time_usec:
                        self.stats.steps += 1
                        command = decode_actuators(msg)
                        self.last_reply = msg
                        return command
                    self.stats.stale_replies += 1
                else:
                    self.on_other_message(msg, address)


class ReplyCache:
    """Autopilot side: the last answered step and its reply datagram."""

    def __init__(self) -> None:
        self.time_usec: int | None = None
        self.datagram: bytes = b""
        self.repeats = 0

    def lookup(self, time_usec: int) -> bytes | None:
        if time_usec == self.time_usec:
            self.repeats += 1
            return self.datagram
        return None

    def store(self, time_usec: int, datagram: bytes) -> None:
        self.time_usec = time_usec
        self.datagram = datagram
