"""The autopilot process: MAVLink transport around the flight stack (DESIGN.md, "Lockstep").

It sends HEARTBEAT at 1 Hz (wall clock) until the plant starts, then answers every HIL_SENSOR
with exactly one HIL_ACTUATOR_CONTROLS echoing its ``time_usec``. Its clock is the plant's
``time_usec``; a repeated step is answered from the reply cache without stepping the flight
stack again; an older step is ignored. Later heartbeats go out once per simulated second inside
the reply datagram, so a lockstep run's traffic depends on simulated time only. Between
datagrams it serves the ground-station link (telemetry, commands, parameters, missions).
"""

from __future__ import annotations

import select
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.flight_stack import FlightStack
from autopilot.gcs.server import GcsServer
from autopilot.gcs.telemetry import VehicleView
from mavlink_link.codec import FrameAssembler, encode_actuators, heartbeat
from mavlink_link.lockstep import ReplyCache
from mavlink_link.udp import Address, UdpEndpoint
from sitl.common.logs import CsvLog
from sitl.common.samples import ImuSample

HEARTBEAT_PERIOD_USEC = 1_000_000
GCS_TICK = 0.01  # s of wall time between telemetry/protocol ticks


@dataclass
class AutopilotConfig:
    plant: Address = ("127.0.0.1", 4560)
    bind_host: str = "127.0.0.1"
    bind_port: int = 0  # 0: any free port (the plant answers whoever sent the first HEARTBEAT)
    log_dir: Path | None = None
    idle_exit: float = 0.0  # exit after this many wall seconds without HIL_SENSOR (0: never)


class Autopilot:
    """Serves one :class:`FlightStack` to one plant over UDP, and to ground stations."""

    def __init__(self, stack: FlightStack, config: AutopilotConfig,
                 view: VehicleView | None = None, gcs: GcsServer | None = None) -> None:
        self.stack = stack
        self.config = config
        self.view = view
        self.gcs = gcs
        self.cache = ReplyCache()
        self.ignored_old = 0
        self.log: CsvLog | None = None
        self.frames = FrameAssembler()
        self._pending: ImuSample | None = None  # a step whose state has not arrived yet
        self._next_heartbeat_usec = 0
        self._last_answered: int = -1
        self._running = True

    @property
    def steps(self) -> int:
        return self.stack.steps

    def run(self) -> None:
        cfg = self.config
        endpoint = UdpEndpoint(cfg.bind_host, cfg.bind_port, system_id=1, component_id=1)
        self.endpoint = endpoint
        if cfg.log_dir:
            self.log = CsvLog(cfg.log_dir / "autopilot.csv", self.stack.log_columns)
        print(f"autopilot: udp {endpoint.address[0]}:{endpoint.address[1]} -> plant "
              f"{cfg.plant[0]}:{cfg.plant[1]}", file=sys.stderr, flush=True)
        last_wall_heartbeat = 0.0
        last_sensor_wall = last_tick = time.monotonic()
        sockets = [endpoint.sock] + (self.gcs.link.sockets if self.gcs else [])
        try:
            while self._running:
                now = time.monotonic()
                if self.steps == 0 and now - last_wall_heartbeat >= 1.0:
                    endpoint.send_message(heartbeat(), cfg.plant)
                    last_wall_heartbeat = now
                if self.gcs and now - last_tick >= GCS_TICK:
                    if self.view:
                        self.view.sensors_ok = now - last_sensor_wall < 1.0
                    self.gcs.tick()
                    last_tick = now
                readable, _, _ = select.select(sockets, [], [], GCS_TICK if self.gcs else 0.2)
                if not readable:
                    if cfg.idle_exit and self.steps and now - last_sensor_wall > cfg.idle_exit:
                        break
                    continue
                if self.gcs and len(readable) > (endpoint.sock in readable):
                    self.gcs.poll()
                if endpoint.sock not in readable:
                    continue
                for msg, address in endpoint.receive():
                    imu = self.frames.add(msg)
                    if imu is not None:
                        last_sensor_wall = time.monotonic()
                        self._on_step(imu, address)
                if self._pending is not None:
                    self._on_step(self._pending, cfg.plant)
        finally:
            endpoint.close()
            if self.gcs:
                self.gcs.link.close()
            if self.log:
                self.log.close()

    def stop(self) -> None:
        self._running = False

    def _on_step(self, imu: ImuSample, address: Address) -> None:
        time_usec = imu.time_usec
        cached = self.cache.lookup(time_usec)
        if cached is not None:
            self.endpoint.send(cached, address)
            return
        if time_usec <= self._last_answered:
            self.ignored_old += 1
            return
        result = self.stack.step(self.frames.frame(imu))
        if result is None:  # this step's state has not arrived (yet): wait, the plant re-sends
            self._pending = imu
            return
        self._pending = None
        if self.log and result.signals is not None:
            self.log.append((time_usec * 1e-6, *result.signals))
        link = self.endpoint.link
        reply = encode_actuators(result.command).pack(link)
        self.cache.store(time_usec, reply)
        datagram = reply
        if time_usec >= self._next_heartbeat_usec:
            datagram = reply + heartbeat().pack(link)
            self._next_heartbeat_usec = time_usec + HEARTBEAT_PERIOD_USEC
        self.endpoint.send(datagram, address)
        self._last_answered = time_usec
