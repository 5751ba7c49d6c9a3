"""The lockstep protocol of the simulator link (DESIGN.md, "Lockstep").

The plant sends step k and waits for the HIL_ACTUATOR_CONTROLS whose ``time_usec`` echoes it,
re-sending step k after a timeout; replies for any other step are ignored. The autopilot
answers a repeated step from its cached reply without running its controllers again.
:class:`RemoteAutopilot` is the autopilot as the plant's simulation loop sees it.
"""

from __future__ import annotations

import math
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


class AutopilotRestarted(LinkTimeout):
    """The autopilot process was restarted mid-flight: the flight cannot go on."""


# The plant speaks to autopilots in STATUSTEXT on the simulator link (DESIGN.md, "The simulator
# link"): a text starting with one of these words, the rest for people.
REFUSED = "REFUSED"  # to a second autopilot: the plant flies with another one
FINISHED = "FINISHED"  # to its autopilot: the flight is over
ACCEPTED = "ACCEPTED"  # to its autopilot, with the first step: this flight is yours
REFUSAL_PERIOD_S = 1.0  # at most one refusal a second to each refused address

StopCheck = Callable[[], None]  # raises to end the flight (a signal arrived)


@dataclass
class LockstepStats:
    steps: int = 0
    resends: int = 0
    stale_replies: int = 0  # answers for another step, ignored
    late_replies: int = 0  # free-run: no answer to this step before the next was due
    foreign_datagrams: int = 0  # from an address other than the autopilot's, ignored
    refused_autopilots: int = 0  # HEARTBEATs of another autopilot, answered with REFUSED
    max_lag_usec: int = 0  # free-run: the largest age of the newest answer [us, simulated]
    failsafe_steps: int = 0  # free-run: steps flown on the failsafe command


DatagramHandler = Callable[[bytes, Address], None]


def may_be_heartbeat(data: bytes) -> bool:
    """Whether a datagram starts with a HEARTBEAT (MAVLink 2 or 1), without parsing it."""
    if data[:1] == b"\xfd":
        return data[7:10] == b"\x00\x00\x00"
    return data[:1] == b"\xfe" and data[5:6] == b"\x00"


def _no_stop() -> None:
    return None


class PlantLockstep:
    """Plant side: send a step, wait for its answer, re-send on timeout.

    Only ``peer``'s datagrams count; any other goes to ``on_foreign`` unparsed."""

    def __init__(
        self,
        endpoint: UdpEndpoint,
        resend_timeout: float = 0.05,
        give_up_after: float = 10.0,
        on_foreign: DatagramHandler | None = None,
        check_stop: StopCheck = _no_stop,
        on_peer_message: Callable[[mavlink.MAVLink_message], None] | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.resend_timeout = resend_timeout
        self.give_up_after = give_up_after
        self.on_foreign = on_foreign or (lambda msg, addr: None)
        self.check_stop = check_stop
        self.on_peer_message = on_peer_message or (lambda msg: None)
        self.stats = LockstepStats()

    def exchange(self, datagram: bytes, time_usec: int, peer: Address) -> ActuatorCommand:
        """Send step ``time_usec`` until the matching HIL_ACTUATOR_CONTROLS arrives."""
        endpoint = self.endpoint
        endpoint.send(datagram, peer)
        started = last_sent = time.monotonic()
        while True:
            now = time.monotonic()
            if now - last_sent >= self.resend_timeout:
                self.check_stop()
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
            for msg in endpoint.receive_from(peer, self.on_foreign):
                if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    if msg.time_usec == time_usec:
                        self.stats.steps += 1
                        command = decode_actuators(msg)
                        self.last_reply = msg
                        return command
                    self.stats.stale_replies += 1
                else:
                    self.on_peer_message(msg)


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


def wait_for_heartbeat(endpoint: UdpEndpoint, timeout: float,
                       check_stop: StopCheck = _no_stop) -> tuple[Address, mavlink.MAVLink_message]:
    """Plant side: the address of the first peer that sends HEARTBEAT, and that message."""
    print(f"plant: listening on udp {endpoint.address[0]}:{endpoint.address[1]}, "
          "waiting for the autopilot's HEARTBEAT", file=sys.stderr, flush=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        check_stop()
        endpoint.wait(0.2)
        for msg, address in endpoint.receive():
            if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                print(f"plant: autopilot at {address[0]}:{address[1]}, starting",
                      file=sys.stderr, flush=True)
                return address, msg
    raise TimeoutError(f"no HEARTBEAT within {timeout:.0f} s")


def statustext(text: str, severity: int) -> mavlink.MAVLink_message:
    """A STATUSTEXT of at most 50 characters (the message's field)."""
    return mavlink.MAVLink_statustext_message(severity, text[:50].encode("ascii", "replace"))


class RemoteAutopilot:
    """The autopilot process as the plant's loop sees it: each step goes out as one datagram
    (:func:`mavlink_link.codec.encode_frame`) and the answer comes back as
    HIL_ACTUATOR_CONTROLS. Lockstep waits for the answer to this step (re-sending); free-run
    paces the loop to the wall clock times ``speed``, flies the newest answer when this step's
    is late, and flies ``failsafe`` (rotor fractions; None: motors cut) once the autopilot has
    been silent ``failsafe_after`` wall seconds, giving up after ``give_up_after``.

    Only the autopilot's address is listened to; another autopilot's HEARTBEAT is answered
    with a REFUSED STATUSTEXT, and every foreign message is counted and ignored. An autopilot
    process greets with HEARTBEAT ``system_status = MAV_STATE_BOOT`` (as PX4 does while it
    boots): one from our own autopilot's address once the flight has begun is a restarted
    process, whose controllers and estimator know nothing of this flight, and it is refused
    the same way (restart the plant to fly again)."""

    LAG_WARNING_USEC = 50_000  # free-run: say so once when the answers lag this much

    def __init__(self, endpoint: UdpEndpoint, peer: Address, home: Home, dt_usec: int, *,
                 lockstep: bool = True, speed: float = 1.0, resend_timeout: float = 0.05,
                 give_up_after: float = 10.0, tlog: TlogWriter | None = None,
                 failsafe: tuple[float, float, float, float] | None = None,
                 failsafe_after: float = 0.5, check_stop: StopCheck = _no_stop) -> None:
        self.endpoint = endpoint
        self.peer = peer
        self.home = home
        self.dt_usec = dt_usec
        self.lockstep = lockstep
        self.speed = speed
        self.tlog = tlog
        self.give_up_after = give_up_after
        self.failsafe = failsafe
        self.failsafe_after = failsafe_after
        self.check_stop = check_stop
        self.protocol = PlantLockstep(endpoint, resend_timeout, give_up_after, self._foreign,
                                      check_stop, self._from_peer)
        self.stats = self.protocol.stats
        # free-run: the newest answer so far (the rotors idle until the first one)
        self._answer = ActuatorCommand(0, (0.0, 0.0, 0.0, 0.0), armed=False, lockstep=lockstep)
        self._started: float | None = None
        self._last_answer_wall = 0.0
        self._in_failsafe = False
        self._warned_lag = False
        self._refused: dict[Address, float] = {}
        self._greeted = False

    def exchange(self, frame: SensorFrame) -> ActuatorCommand:
        t_usec = frame.time_usec
        if not self._greeted:  # before the first step: a restarted process never hears it
            self._greeted = True
            greeting = statustext(f"{ACCEPTED}: flight starts at t={t_usec * 1e-6:.3f} s",
                                  mavlink.MAV_SEVERITY_INFO)
            self.endpoint.send_message(greeting, self.peer)
            if self.tlog:
                self.tlog.write(t_usec, greeting)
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
        return command

    def finish(self, t_usec: int) -> None:
        """Tell the autopilot the flight is over (it exits at once instead of waiting)."""
        message = statustext(f"{FINISHED}: flight over at t={t_usec * 1e-6:.3f} s",
                             mavlink.MAV_SEVERITY_INFO)
        self.endpoint.send_message(message, self.peer)
        if self.tlog:
            self.tlog.write(t_usec, message)

    def _from_peer(self, msg: mavlink.MAVLink_message) -> None:
        """Our autopilot's messages besides its answers: a BOOT HEARTBEAT mid-flight is a
        restarted autopilot process, refused."""
        if (msg.get_msgId() != mavlink.MAVLINK_MSG_ID_HEARTBEAT
                or msg.system_status != mavlink.MAV_STATE_BOOT):
            return
        now = time.monotonic()
        if now - self._refused.get(self.peer, -math.inf) < REFUSAL_PERIOD_S:
            return
        if self.peer not in self._refused:
            print(f"plant: refused a restarted autopilot at {self.peer[0]}:{self.peer[1]} "
                  "(this flight began with an earlier process)", file=sys.stderr, flush=True)
        self._refused[self.peer] = now
        self.stats.refused_autopilots += 1
        text = f"{REFUSED}: restarted mid-flight; restart the plant to fly again"
        self.endpoint.send_message(statustext(text, mavlink.MAV_SEVERITY_CRITICAL), self.peer)
        raise AutopilotRestarted(f"the autopilot at {self.peer[0]}:{self.peer[1]} was restarted "
                                 "mid-flight (its controllers know nothing of this flight): "
                                 "refused, flight ended")

    def _foreign(self, data: bytes, address: Address) -> None:
        """A datagram from anyone but our autopilot: ignored; a HEARTBEAT is refused."""
        self.stats.foreign_datagrams += 1
        if not may_be_heartbeat(data):
            return
        now = time.monotonic()
        if now - self._refused.get(address, -math.inf) < REFUSAL_PERIOD_S:
            return
        messages = self.endpoint.decode(data, address)
        if not any(m.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT for m in messages):
            return
        if address not in self._refused:
            print(f"plant: refused a second autopilot at {address[0]}:{address[1]} (flying "
                  f"with {self.peer[0]}:{self.peer[1]})", file=sys.stderr, flush=True)
        self._refused[address] = now
        self.stats.refused_autopilots += 1
        text = f"{REFUSED}: busy with autopilot {self.peer[0]}:{self.peer[1]}"
        self.endpoint.send_message(statustext(text, mavlink.MAV_SEVERITY_CRITICAL), address)

    def _free_run_wait(self, t_usec: int) -> ActuatorCommand:
        """Take answers until this step's wall deadline; fly the newest one if this step's is
        late, or the failsafe if the autopilot has gone silent."""
        if self._started is None:
            self._started = self._last_answer_wall = time.monotonic()
        deadline = self._started + (t_usec + self.dt_usec) * 1e-6 / self.speed
        endpoint, peer, newest, on_time = self.endpoint, self.peer, self._answer, False
        while True:
            for msg in endpoint.receive_from(peer, self._foreign):
                if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    self._from_peer(msg)
                    continue
                if newest.time_usec <= msg.time_usec <= t_usec:
                    newest = decode_actuators(msg)
                    self._last_answer_wall = time.monotonic()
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
        self._answer = newest
        self._lag(t_usec, t_usec - newest.time_usec)
        command = self._failsafe_if_silent(t_usec, newest)
        remaining = deadline - time.monotonic()
        if remaining > 0:
            time.sleep(remaining)
        self.check_stop()
        return command

    def _lag(self, t_usec: int, lag_usec: int) -> None:
        """Keep the largest age of the answer flown; say once when it passes the warning
        level."""
        self.stats.max_lag_usec = max(self.stats.max_lag_usec, lag_usec)
        if lag_usec >= self.LAG_WARNING_USEC and not self._warned_lag:
            self._warned_lag = True
            print(f"plant: warning: the autopilot is falling behind: at t = {t_usec * 1e-6:.3f}"
                  f" s its newest answer is {lag_usec / 1000:.0f} ms old (simulated); that "
                  "answer is flown until a newer one comes", file=sys.stderr, flush=True)

    def _failsafe_if_silent(self, t_usec: int, newest: ActuatorCommand) -> ActuatorCommand:
        """``newest``, or the failsafe command once the autopilot is silent too long."""
        silent = time.monotonic() - self._last_answer_wall
        if silent < self.failsafe_after:
            if self._in_failsafe:
                self._in_failsafe = False
                print(f"plant: the autopilot answers again at t = {t_usec * 1e-6:.3f} s",
                      file=sys.stderr, flush=True)
            return newest
        if silent > self.give_up_after:
            raise LinkTimeout(f"no answer from the autopilot for {self.give_up_after:.1f} s")
        if not self._in_failsafe:
            self._in_failsafe = True
            what = "motors cut" if self.failsafe is None else "descending"
            print(f"plant: no answer from the autopilot for {silent:.1f} s at t = "
                  f"{t_usec * 1e-6:.3f} s: failsafe, {what}", file=sys.stderr, flush=True)
        self.stats.failsafe_steps += 1
        if self.failsafe is None:
            return ActuatorCommand(t_usec, (0.0, 0.0, 0.0, 0.0), armed=False, lockstep=False)
        return ActuatorCommand(t_usec, self.failsafe, armed=True, lockstep=False)
