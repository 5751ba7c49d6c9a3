"""The lockstep protocol of the simulator link (DESIGN.md, "Lockstep").

The plant sends step k and waits for the HIL_ACTUATOR_CONTROLS whose ``time_usec`` echoes it,
re-sending step k after a timeout; replies for any other step are ignored. The autopilot
answers a repeated step from its cached reply without running its controllers again.
:class:`RemoteAutopilot` is the autopilot as the plant's simulation loop sees it.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from mavlink_link.codec import decode_actuators, encode_frame
from mavlink_link.tlog import TlogWriter
from mavlink_link.udp import Address, UdpEndpoint
from sitl.common.frames import Home
from sitl.common.samples import ActuatorCommand, SensorFrame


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


def wait_for_heartbeat(endpoint: UdpEndpoint,
                       timeout: float) -> tuple[Address, mavlink.MAVLink_message]:
    """Plant side: the address of the first peer that sends HEARTBEAT, and that message."""
    print(f"plant: listening on udp {endpoint.address[0]}:{endpoint.address[1]}, "
          "waiting for the autopilot's HEARTBEAT", file=sys.stderr, flush=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        endpoint.wait(0.2)
        for msg, address in endpoint.receive():
            if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                print(f"plant: autopilot at {address[0]}:{address[1]}, starting",
                      file=sys.stderr, flush=True)
                return address, msg
    raise TimeoutError(f"no HEARTBEAT within {timeout:.0f} s")


class RemoteAutopilot:
    """The autopilot process as the plant's loop sees it: each step goes out as one datagram
    (:func:`mavlink_link.codec.encode_frame`) and the answer comes back as
    HIL_ACTUATOR_CONTROLS. Lockstep waits for the answer to this step (re-sending); free-run
    paces the loop to the wall clock times ``speed`` and holds the last answer when late."""

    def __init__(self, endpoint: UdpEndpoint, peer: Address, home: Home, dt_usec: int, *,
                 lockstep: bool = True, speed: float = 1.0, resend_timeout: float = 0.05,
                 give_up_after: float = 10.0, tlog: TlogWriter | None = None) -> None:
        self.endpoint = endpoint
        self.peer = peer
        self.home = home
        self.dt_usec = dt_usec
        self.lockstep = lockstep
        self.speed = speed
        self.tlog = tlog
        self.protocol = PlantLockstep(endpoint, resend_timeout, give_up_after)
        self.stats = self.protocol.stats
        self._last = ActuatorCommand(0, (0.0, 0.0, 0.0, 0.0), armed=False, lockstep=lockstep)
        self._started: float | None = None

    def exchange(self, frame: SensorFrame) -> ActuatorCommand:
        t_usec = frame.time_usec
        messages = encode_frame(frame, self.home)
        link = self.endpoint.link
        datagram = b"".join(m.pack(link) for m in messages)
        if self.tlog:
            for m in messages:
                self.tlog.write(t_usec, m)
        if self.lockstep:
            command = self.protocol.exchange(datagram, t_usec, self.peer)
            if self.tlog:
                self.tlog.write(t_usec, self.protocol.last_reply)
        else:
            self.endpoint.send(datagram, self.peer)
            command = self._free_run_wait(t_usec)
        self._last = command
        return command

    def _free_run_wait(self, t_usec: int) -> ActuatorCommand:
        """Take answers until this step's wall deadline; hold the last one if none is on time."""
        if self._started is None:
            self._started = time.monotonic()
        deadline = self._started + (t_usec + self.dt_usec) * 1e-6 / self.speed
        endpoint, newest, on_time = self.endpoint, self._last, False
        while True:
            for msg, _ in endpoint.receive():
                if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    continue
                if newest.time_usec <= msg.time_usec <= t_usec:
                    newest = decode_actuators(msg)
                    on_time = on_time or msg.time_usec == t_usec
                    if self.tlog:
                        self.tlog.write(t_usec, msg)
                else:
                    self.stats.stale_replies += 1
            remaining = deadline - time.monotonic()
            if on_time or remaining <= 0:
                break
            endpoint.wait(remaining)
        if not on_time:
            self.stats.late_replies += 1
        remaining = deadline - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)
        return newest
