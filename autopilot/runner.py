"""The autopilot process: the controller end of the simulator link.

It sends HEARTBEAT at 1 Hz (wall clock) until the plant starts, then answers every HIL_SENSOR
with exactly one HIL_ACTUATOR_CONTROLS echoing its ``time_usec`` (DESIGN.md). Its clock is the
plant's ``time_usec``; a repeated step is answered from cache; an older step is ignored. Later
heartbeats go out once per simulated second inside the reply datagram, so a lockstep run's
traffic depends on simulated time only.
"""

from __future__ import annotations

import select
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander.commander import Commander
from autopilot.control.hsmo_controller import CONTROL_COLUMNS, HsmoController
from autopilot.estimation.truth import Estimator
from autopilot.gcs.server import GcsServer
from autopilot.gcs.telemetry import VehicleView, rotor_power
from mavlink_link.codec import ActuatorCommand, decode_gps, encode_actuators, heartbeat
from sitl.common.logs import CsvLog
from mavlink_link.lockstep import ReplyCache
from mavlink_link.udp import Address, UdpEndpoint

HEARTBEAT_PERIOD_USEC = 1_000_000
IDLE_FRACTION = 0.1  # armed on the ground: rotors spin slowly (lift far below weight)
GCS_TICK = 0.01  # s of wall time between telemetry/protocol ticks


@dataclass
class AutopilotConfig:
    plant: Address = ("127.0.0.1", 4560)
    bind_host: str = "127.0.0.1"
    bind_port: int = 0  # 0: any free port (the plant answers whoever sent the first HEARTBEAT)
    log_dir: Path | None = None
    idle_exit: float = 0.0  # exit after this many wall seconds without HIL_SENSOR (0: never)


class Autopilot:
    def __init__(
        self,
        controller: HsmoController,
        commander: Commander,
        estimator: Estimator,
        config: AutopilotConfig,
        view: VehicleView | None = None,
        gcs: GcsServer | None = None,
    ) -> None:
        self.controller = controller
        self.commander = commander
        self.estimator = estimator
        self.config = config
        self.view = view
        self.gcs = gcs
        self.cache = ReplyCache()
        self.steps = 0
        self.ignored_old = 0
        self.log: CsvLog | None = None
        self._pending_sensor: int | None = None
        self._next_heartbeat_usec = 0
        self._last_answered: int = -1
        self._running = True

    def run(self) -> None:
        cfg = self.config
        endpoint = UdpEndpoint(cfg.bind_host, cfg.bind_port, system_id=1, component_id=1)
        self.endpoint = endpoint
        if cfg.log_dir:
            self.log = CsvLog(cfg.log_dir / "autopilot.csv", CONTROL_COLUMNS)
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
                    self.estimator.handle(msg)
                    msg_id = msg.get_msgId()
                    if msg_id == mavlink.MAVLINK_MSG_ID_HIL_SENSOR:
                        last_sensor_wall = time.monotonic()
                        self._on_sensor(msg.time_usec, address)
                    elif msg_id == mavlink.MAVLINK_MSG_ID_HIL_GPS and self.view:
                        self.view.gps = decode_gps(msg)
                if self._pending_sensor is not None:
                    self._on_sensor(self._pending_sensor, cfg.plant)
        finally:
            endpoint.close()
            if self.gcs:
                self.gcs.link.close()
            if self.log:
                self.log.close()

    def stop(self) -> None:
        self._running = False

    def _on_sensor(self, time_usec: int, address: Address) -> None:
        cached = self.cache.lookup(time_usec)
        if cached is not None:
            self.endpoint.send(cached, address)
            return
        if time_usec <= self._last_answered:
            self.ignored_old += 1
            return
        state = self.estimator.estimate(time_usec)
        if state is None:  # this step's state has not arrived (yet): wait, the plant re-sends
            self._pending_sensor = time_usec
            return
        self._pending_sensor = None
        t = time_usec * 1e-6
        commander = self.commander
        commander.update(t, state)
        w_max = self.controller.vehicle.max_rotor_speed
        if commander.idle:  # disarmed, or armed on the ground with nowhere to go
            self.controller.reset()
            fractions = (IDLE_FRACTION if commander.armed else 0.0,) * 4
        else:
            out = self.controller.update(t, state, commander.setpoint())
            fractions = tuple(w / w_max for w in out.rotor_speeds)
            if self.log:
                self.log.append(out.log_row)
        if self.view:
            self.view.state, self.view.sim_time = state, t
            self.view.rotor_fraction = sum(fractions) / 4
            if self.view.battery and self._last_answered >= 0:
                power = rotor_power(self.view.rotor_fraction, commander.armed)
                self.view.battery.update(power, (time_usec - self._last_answered) * 1e-6)
        reply = encode_actuators(ActuatorCommand(
            time_usec, fractions, armed=commander.armed, lockstep=True,  # type: ignore[arg-type]
        )).pack(self.endpoint.link)
        self.cache.store(time_usec, reply)
        datagram = reply
        if time_usec >= self._next_heartbeat_usec:
            datagram = reply + heartbeat().pack(self.endpoint.link)
            self._next_heartbeat_usec = time_usec + HEARTBEAT_PERIOD_USEC
        self.endpoint.send(datagram, address)
        self._last_answered = time_usec
        self.steps += 1
