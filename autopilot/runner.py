"""The autopilot process: MAVLink transport around the flight stack (DESIGN.md, "Lockstep").

It connects to the plant over UDP or TCP (``--plant udp://|tcp://host:port``), sends HEARTBEAT
(the armed bit 128 in ``base_mode`` while armed) once per simulated second inside the reply,
at once in the reply whose command changes the armed state, and by the wall clock whenever a
second of wall time passed without one (before the first step, or a flight slower than real
time), so simulators that reset after 3 s without one keep it, and a lockstep flight faster
than real time sends the same bytes every run; and it answers HIL_SENSOR with
HIL_ACTUATOR_CONTROLS echoing its ``time_usec``. Its clock
starts where the simulator's does: the first step's ``time_usec`` is its t = 0 (a simulator
stamping Unix-epoch microseconds is flown as one stamping from 0). A
repeated step is answered from the reply cache without stepping the flight stack again; an older
step is ignored. Of the new steps waiting in one read only the newest is flown: in lockstep
there is never more than one (every step is answered), in free-run a slow autopilot answers the
present instead of working through a backlog (the dropped steps are counted, and a large
backlog is reported once). Only the plant's address is listened to on the simulator link.
The ground-truth messages it needs are asked for in the greeting (MAV_CMD_SET_MESSAGE_INTERVAL:
ODOMETRY for the truth estimator; nothing else reads truth), so the plant sends no unused work.
Between datagrams it serves the ground-station link
(telemetry, commands, parameters, missions).
"""

from __future__ import annotations

import select
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander.events import Severity
from autopilot.flight_stack import FlightStack
from autopilot.gcs.server import GcsServer
from autopilot.gcs.telemetry import VehicleView
from autopilot.step_health import MIN_ANSWERED_SHARE, StepHealth
from mavlink_link.codec import (
    HEARTBEAT,
    HIL_ACTUATOR_CONTROLS,
    HIL_SENSOR,
    FrameAssembler,
    encode_actuators,
    heartbeat,
)
from mavlink_link.lockstep import ACCEPTED, FINISHED, REFUSED, SLOWER, ReplyCache
from mavlink_link.transport import Link, LinkClosed, PlantAddress, connect
from mavlink_link.wire import Framer, Received, fields, to_pymavlink
from sitl_common.config import ConfigError
from sitl_common.logs import CsvLog
from sitl_common.samples import ImuSample, SensorFrame
from sitl_common.stopping import StopRequest

HEARTBEAT_PERIOD_S = 1.0  # at least this often by the wall clock (simulators reset after 3 s)
HEARTBEAT_PERIOD_USEC = 1_000_000  # and once per simulated second, inside the reply
# before answering a first step past t = 0 without the plant's ACCEPTED (a loaded host can hold
# the plant 0.3 s before it hears our BOOT heartbeat)
JOIN_WAIT_S = 1.0
GCS_TICK = 0.01  # s of wall time between telemetry/protocol ticks
STATUSTEXT_ID = mavlink.MAVLINK_MSG_ID_STATUSTEXT
COMMAND_ACK_ID = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
BEHIND_WARNING_USEC = 50_000  # say so once when this much simulated time was waiting
HEALTH_CHECK_STEPS = 50  # answered steps between two in-flight checks of the share answered


@dataclass
class AutopilotConfig:
    plant: PlantAddress = PlantAddress("udp", "127.0.0.1", 4560)
    bind_host: str = "127.0.0.1"
    bind_port: int = 0  # 0: any free port (the plant answers whoever sent the first HEARTBEAT)
    system_id: int = 1  # MAVLink system id (PX4 SITL instance N: N + 1)
    truth_messages: tuple[int, ...] = field(default_factory=tuple)  # asked of the plant
    log_dir: Path | None = None
    idle_exit: float = 5.0  # exit 1 after this many wall seconds without HIL_SENSOR (0: never)
    step_delay: float = 0.0  # debugging: wall seconds of extra work per answered step


@dataclass
class Backlog:
    """Free-run: sensor steps that were still waiting when a newer one arrived, dropped
    unanswered (the newest is answered). Lockstep never has any."""

    dropped: int = 0
    largest_usec: int = 0  # simulated time between the oldest waiting step and the newest
    warned: bool = False


class Autopilot:
    """Serves one :class:`FlightStack` to one plant over UDP, and to ground stations.

    :meth:`run` returns the process's exit code: 0 when the plant says the flight is over or a
    stop signal arrives, 1 when the plant refuses this autopilot, is already mid-flight (it
    flies with another autopilot, or this one was restarted) or falls silent."""

    def __init__(self, stack: FlightStack, config: AutopilotConfig,
                 view: VehicleView | None = None, gcs: GcsServer | None = None,
                 log: CsvLog | None = None, stop: StopRequest | None = None) -> None:
        self.stack = stack
        self.config = config
        self.view = view
        self.gcs = gcs
        self.cache = ReplyCache()
        self.backlog = Backlog()
        self.health = StepHealth()  # free-run: the share of steps answered (a pre-arm check)
        self._health_countdown = HEALTH_CHECK_STEPS
        stack.commander.preflight_checks.append(self.health.problem)
        self.log = log
        self.stop_request = stop
        self.frames = FrameAssembler()
        self.framer = Framer(config.system_id, mavlink.MAV_COMP_ID_AUTOPILOT1)
        self.link: Link | None = None
        self._offset: int | None = None  # the simulator's time_usec of our t = 0
        self._last_heartbeat = -HEARTBEAT_PERIOD_S
        self._next_heartbeat_usec = 0
        self._heartbeat_armed = False  # the armed bit of the last HEARTBEAT sent
        self._last_answered: int = -1
        self._running = True
        self._accepted = False  # our plant said this flight is ours
        self._join_wait_from: float | None = None
        self._joining: ImuSample | None = None  # a first step held for JOIN_WAIT_S
        self.exit_code = 0
        self._connect_tried = 0.0
        self._warmed = False  # the stack's warm-up is done (after the first HEARTBEAT)
        self.after_warm_up: Callable[[], None] | None = None  # called once it is (the
        # process: freeze_start_up, so that numba and the kernels are frozen with the rest)
        if config.plant.scheme == "udp":  # bound now: a taken --bind is an input error
            try:
                self.link = connect(config.plant, (config.bind_host, config.bind_port))
            except (OSError, OverflowError) as exc:
                raise ConfigError(f"--bind: cannot bind udp {config.bind_host}:"
                                  f"{config.bind_port}: {exc}") from exc

    @property
    def steps(self) -> int:
        return self.stack.steps

    @property
    def foreign(self) -> int:
        """Simulator-link datagrams from anyone but the plant, ignored (counted by the link)."""
        return self.link.stats.foreign if self.link is not None else 0

    def run(self) -> int:
        """Serve until the flight ends; the exit code (see the class docstring)."""
        cfg = self.config
        print(f"autopilot: system {cfg.system_id} -> plant {cfg.plant}", file=sys.stderr,
              flush=True)
        self.last_sensor_wall = last_tick = time.monotonic()
        try:
            while self._running and not (self.stop_request and self.stop_request.requested):
                now = time.monotonic()
                if self.gcs and now - last_tick >= GCS_TICK:
                    if self.view:
                        self.view.sensors_ok = now - self.last_sensor_wall < 1.0
                    self.gcs.tick()
                    last_tick = now
                link = self.link or self._connect(now)
                if link is None:
                    continue
                if now - self._last_heartbeat >= HEARTBEAT_PERIOD_S:
                    link.send(self._heartbeat(now))
                    if not self._warmed:
                        self._warm_up()
                if self._joining is not None and self._may_join():
                    joining, self._joining = self._joining, None
                    self._on_step(self.frames.frame(joining))
                    continue
                try:
                    received = self._receive(link)
                except LinkClosed as exc:
                    self.stop(1, f"error: the plant closed the link: {exc}")
                    break
                if received is None:
                    self._check_idle(now)
                    continue
                self._serve(received)
        finally:
            if self.link:
                self.link.close()
            if self.gcs:
                self.gcs.link.close()
            if self.log:
                self.log.close()
        return self.exit_code

    def _warm_up(self) -> None:
        """The stack's warm-up (compiling or loading kernels, :meth:`FlightStack.warm_up`),
        once, right after the first HEARTBEAT is out: the plant hears us before we spend
        seconds here, and the first step is answered without them."""
        self._warmed = True
        started = time.monotonic()
        self.stack.warm_up()
        took = time.monotonic() - started
        if took >= 1.0:
            print(f"autopilot: warm-up (compiling or loading kernels) took {took:.1f} s",
                  file=sys.stderr, flush=True)
        if self.after_warm_up is not None:
            self.after_warm_up()

    def _connect(self, now: float) -> Link | None:
        """TCP: connect to the plant, once every 0.2 s until it listens (PX4 retries too)."""
        if now - self._connect_tried < 0.2:
            time.sleep(GCS_TICK)
            return None
        self._connect_tried = now
        self.link = connect(self.config.plant, (self.config.bind_host, self.config.bind_port))
        if self.link is not None:
            print(f"autopilot: connected to the plant ({self.link.description})",
                  file=sys.stderr, flush=True)
        return self.link

    def _receive(self, link: Link) -> list[Received] | None:
        """The plant's next datagram (or read): one blocking receive without a ground-station
        link; with one, a ``select`` over both so its tick keeps time. Then whatever else is
        waiting, read without waiting until nothing is (free-run, when we fell behind: only
        the newest step is flown). Always: telling a datagram that waited from one that just
        came by the receive's duration missed one in twenty, and each miss flew the oldest
        waiting step and fell further behind, 50-170 ms, until the vehicle flipped; the read
        that finds nothing costs about a microsecond (lockstep: every step)."""
        if self.gcs is None and self._joining is None:
            received = link.receive(0.2)
        else:
            sock = link.sock  # type: ignore[attr-defined]
            readable, _, _ = select.select(
                [sock, *self.gcs.link.sockets] if self.gcs else [sock], [], [], GCS_TICK)
            if self.gcs and len(readable) > (sock in readable):
                self.gcs.poll()
            received = link.receive(0) if sock in readable else None
        while received:  # and whatever else is waiting
            try:
                more = link.receive(0)
            except LinkClosed:  # after what came first (FINISHED): the next receive says so
                break
            if more is None:
                break
            received += more
        return received

    def _heartbeat(self, now: float) -> bytes:
        """HEARTBEAT (BOOT until the first step, so a plant mid-flight knows a restarted
        process; the armed bit while armed) and, until the first step, the requests for the
        truth messages this stack reads, in one datagram (the plant obeys them before it
        sends its first step)."""
        self._last_heartbeat = now
        armed = self.stack.commander.armed
        self._heartbeat_armed = armed
        status = mavlink.MAV_STATE_BOOT if self.steps == 0 else mavlink.MAV_STATE_ACTIVE
        data = self.framer.frame(HEARTBEAT, heartbeat(status, armed))
        if self.steps == 0:
            for msg_id in self.config.truth_messages:
                data += self.framer.pack(mavlink.MAVLink_command_long_message(
                    1, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 0, 0, 0, 0, 0, 0))
        return data

    def stop(self, exit_code: int = 0, why: str | None = None) -> None:
        """End :meth:`run` after the datagram in hand, with ``exit_code`` (and say why)."""
        if why:
            print(f"autopilot: {why}", file=sys.stderr, flush=True)
        self.exit_code = exit_code
        self._running = False

    def _check_idle(self, now: float) -> None:
        idle = self.config.idle_exit
        if idle and self.steps and now - self.last_sensor_wall > idle:
            self.stop(1, f"error: no sensor data from the plant for {idle:g} s (t = "
                         f"{self.stack.time:.3f} s): the plant stopped or died")

    def _serve(self, received: list[Received]) -> None:
        """One read of the plant's datagrams: repeats answered from the cache, the plant's
        notices obeyed, and only the newest new step flown (older ones are dropped)."""
        assert self.link is not None
        newest: ImuSample | None = None
        oldest_new_usec: int | None = None
        if self._offset is None:
            self._fix_clock(received)
        for index, msg in enumerate(received):
            msg_id = msg.msg_id
            if msg_id == STATUSTEXT_ID:
                if self._plant_notice(to_pymavlink(msg)) and not self.steps:
                    self._start_afresh(received[index + 1:])
                continue
            if msg_id == COMMAND_ACK_ID:
                self._truth_answer(to_pymavlink(msg))
                continue
            imu = self.frames.add(msg)
            if imu is None:
                continue
            self.last_sensor_wall = time.monotonic()
            t = imu.time_usec
            if not self._may_join():
                self._joining = imu  # answered once the wait is over (see the run loop)
                continue
            cached = self.cache.lookup(t)
            if cached is not None:  # a repeat: its answer again, not a second tick
                self.link.send(cached)
            elif t <= self._last_answered:
                continue  # older than the last answered step: ignored
            elif newest is None or t > newest.time_usec:
                self.health.seen(t)
                if newest is not None:
                    self.backlog.dropped += 1
                if oldest_new_usec is None:
                    oldest_new_usec = t
                newest = imu
        if newest is not None:  # its frame is made now: a fix from a dropped step goes with it
            if oldest_new_usec is not None and oldest_new_usec != newest.time_usec:
                self._note_backlog(newest.time_usec - oldest_new_usec)
            self._on_step(self.frames.frame(newest))

    def _start_afresh(self, following: list[Received]) -> None:
        """Our plant's greeting comes just before its first step: whatever came before it was
        another flight's (the steps a plant re-sent to a killed process of ours that had this
        address), so forget it and start the clock at the step that follows. Flying one of
        them would fix our t = 0 in the earlier flight and drop every step of ours as old."""
        self.frames = FrameAssembler()
        self._offset = None
        self._joining = None
        self._join_wait_from = None
        self._fix_clock(following)

    def _fix_clock(self, received: list[Received]) -> None:
        """Our t = 0 is the first HIL_SENSOR's ``time_usec`` (the simulator's clock, from 0 or
        in epoch microseconds): every time read from or written to the link is shifted by it."""
        for msg in received:
            if msg.msg_id == HIL_SENSOR.id:
                self._offset = self.frames.offset_usec = fields(HIL_SENSOR, msg.payload)[0]
                return

    def _may_join(self) -> bool:
        """Whether to answer a first step: at once if our plant greeted us (ACCEPTED) or the
        simulator's clock starts at 0; a first step later in a flight may be a plant flying
        with an earlier process of ours, which refuses this one as soon as it hears our BOOT
        heartbeat, so wait JOIN_WAIT_S for that before joining (a simulator of another make,
        stamping its own clock, is then flown: it re-sends the step in lockstep)."""
        if self._accepted or self.stack.steps or self._offset == 0:
            return True
        now = time.monotonic()
        if self._join_wait_from is None:
            self._join_wait_from = now
        return now - self._join_wait_from >= JOIN_WAIT_S

    def _plant_notice(self, msg: mavlink.MAVLink_message) -> bool:
        """The plant's STATUSTEXT: this flight is ours (True), it is over (exit 0), or we are
        refused (exit 1); that the simulation runs slower than asked is relayed to ground
        stations (a pilot watching in wall time should know)."""
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        if text.startswith(ACCEPTED):
            self._accepted = True
            return True
        if text.startswith(FINISHED):
            self.stop(0, f"the plant says: {text}")
        elif text.startswith(REFUSED):
            self.stop(1, f"error: the plant refused this autopilot: {text}")
        elif text.startswith(SLOWER):
            self.stack.commander.events.report(Severity.WARNING, text)
        return False

    def _truth_answer(self, ack: mavlink.MAVLink_message) -> None:
        """The plant's answer to a request for a truth message: anything but ACCEPTED means
        this estimator cannot fly (the plant sends no ground truth, e.g. ``--no-truth``)."""
        if (ack.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and self.steps == 0
                and ack.result != mavlink.MAV_RESULT_ACCEPTED and self._running):
            self.stop(1, "error: the plant refused to send the ground truth this estimator "
                         f"reads (MAV_CMD_SET_MESSAGE_INTERVAL result {ack.result}): it sends "
                         "none (--no-truth?); fly an estimator on the sensors (--estimator ekf)")

    def _note_backlog(self, waiting_usec: int) -> None:
        """Keep the largest backlog; warn once (stderr and STATUSTEXT) when it is large."""
        backlog = self.backlog
        backlog.largest_usec = max(backlog.largest_usec, waiting_usec)
        if waiting_usec >= BEHIND_WARNING_USEC and not backlog.warned:
            backlog.warned = True
            lag_ms = waiting_usec / 1000
            print(f"autopilot: warning: falling behind the plant: {lag_ms:.0f} ms of sensor "
                  "steps were waiting; answering the newest and dropping the older ones",
                  file=sys.stderr, flush=True)
            self.stack.commander.events.warning(f"Falling behind simulator by {lag_ms:.0f} ms")

    def _check_health(self, time_usec: int) -> None:
        """Count the answered step; in the air, every HEALTH_CHECK_STEPS answered steps, warn
        while too few steps are answered (CRITICAL, on stderr and as a STATUSTEXT, at most
        every WARN_EVERY_S)."""
        health = self.health
        health.answered(time_usec)
        self._health_countdown -= 1
        if self._health_countdown > 0:
            return
        self._health_countdown = HEALTH_CHECK_STEPS
        commander = self.stack.commander
        if commander.armed and not commander.landed and health.share() < MIN_ANSWERED_SHARE:
            warning = health.warning(time.monotonic())
            if warning is not None:
                print(f"autopilot: warning: {warning}", file=sys.stderr, flush=True)
                commander.events.report(Severity.CRITICAL, warning[0].upper() + warning[1:])

    def _on_step(self, frame: SensorFrame) -> None:
        time_usec = frame.imu.time_usec
        result = self.stack.answer(frame)  # settled once the answer is sent
        if self.config.step_delay:
            time.sleep(self.config.step_delay)
        assert self.link is not None
        reply = self.framer.frame(HIL_ACTUATOR_CONTROLS,
                                  encode_actuators(result.command, self._offset or 0))
        if (result.command.armed != self._heartbeat_armed
                or time_usec >= self._next_heartbeat_usec):  # first: read before the answer
            self.link.send(self._heartbeat(time.monotonic()) + reply)
            self._next_heartbeat_usec = time_usec + HEARTBEAT_PERIOD_USEC
        else:
            self.link.send(reply)
        # the rest waits for nothing: done while the plant steps
        self.stack.settle()
        imu = self.gcs.telemetry.imu if self.gcs is not None else None
        if imu is not None and imu.wanted and self.stack.imu is not None:
            imu.record(self.stack.imu)  # HIGHRES_IMU / a calibration: every sample
        previous, self._last_answered = self._last_answered, time_usec
        self.cache.store(time_usec, reply)
        self._check_health(time_usec)
        if self.log is not None:
            if previous < 0:
                self.log.start()  # the ULog's head at the first step (PX4 logs from boot)
            if result.signals is not None:
                self.log.append((time_usec * 1e-6, *result.signals))
        if previous >= 0:  # the next step comes as far on (in lockstep always)
            self.stack.prepare(2 * time_usec - previous)
