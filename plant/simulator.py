"""The plant process: physics loop, sensors and the simulator end of the MAVLink link.

Lockstep (default): send step k (one datagram: ODOMETRY, HIL_STATE_QUATERNION, HIL_GPS when
due, HIL_SENSOR), wait for the HIL_ACTUATOR_CONTROLS echoing step k's ``time_usec``, apply it,
integrate to k + 1. Free-run: pace to the wall clock times ``speed`` and hold the last command
when an answer is late.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from mavlink_link.codec import (
    ActuatorCommand,
    TruthSample,
    decode_actuators,
    encode_gps,
    encode_imu,
    encode_odometry,
    encode_state_quaternion,
)
from sitl.common.logs import CsvLog
from sitl.common.frames import Home, euler_from_quaternion
from mavlink_link.lockstep import PlantLockstep
from mavlink_link.tlog import TlogWriter
from mavlink_link.udp import Address, UdpEndpoint
from sitl.common.airframe import VehicleParams, rotor_wrench
from plant.disturbances import Disturbance
from plant.rigid_body import RigidBody, RigidBodyState, Wrench
from plant.sensors import IdealGps, IdealImu

PLANT_COLUMNS = (
    "t x y z vx vy vz phi theta psi p q r w1 w2 w3 w4 U_L tau_x tau_y tau_z "
    "Fdx Fdy Fdz tau_dx tau_dy tau_dz"
).split()


@dataclass
class PlantConfig:
    duration: float = 30.0
    physics_rate_hz: float = 1000.0
    host: str = "127.0.0.1"
    port: int = 4560
    lockstep: bool = True
    speed: float = 1.0  # free-run only: simulated seconds per wall second
    resend_timeout: float = 0.05
    give_up_after: float = 10.0
    wait_for_autopilot: float = 60.0
    gps_rate_hz: float = 10.0
    log_dir: Path | None = None
    progress_every: float = 5.0  # simulated seconds between progress lines


@dataclass
class RunStats:
    steps: int = 0
    resends: int = 0
    stale_replies: int = 0
    late_replies: int = 0
    bad_datagrams: int = 0
    rejected_commands: int = 0
    wall_time: float = 0.0
    extra: dict[str, float] = field(default_factory=dict)


class Simulator:
    """Owns the true vehicle and serves it over MAVLink to one autopilot."""

    def __init__(
        self,
        vehicle: VehicleParams,
        initial: RigidBodyState,
        disturbance: Disturbance,
        home: Home,
        config: PlantConfig,
    ) -> None:
        self.vehicle = vehicle
        self.body = RigidBody(vehicle, initial)
        self.disturbance = disturbance
        self.config = config
        self.imu = IdealImu(home, vehicle.gravity)
        self.gps = IdealGps(home, config.gps_rate_hz)
        self.home = home
        self.dt_usec = int(round(1e6 / config.physics_rate_hz))
        self.omega = (0.0, 0.0, 0.0, 0.0)
        self.stats = RunStats()
        self.log: CsvLog | None = None
        self._acceleration = (0.0, 0.0, 0.0)

    # --- the link ---------------------------------------------------------------------------

    def run(self) -> RunStats:
        cfg = self.config
        endpoint = UdpEndpoint(cfg.host, cfg.port, system_id=1, component_id=1)
        tlog = TlogWriter(cfg.log_dir / "simlink.tlog") if cfg.log_dir else None
        self.log = CsvLog(cfg.log_dir / "plant.csv", PLANT_COLUMNS) if cfg.log_dir else None
        try:
            peer, first_heartbeat = self._wait_for_heartbeat(endpoint)
            if tlog:
                tlog.write(0, first_heartbeat)
            self._loop(endpoint, peer, tlog)
        finally:
            self.stats.bad_datagrams = endpoint.stats.bad_datagrams
            endpoint.close()
            if tlog:
                tlog.close()
            if self.log:
                self.log.close()
        return self.stats

    def _wait_for_heartbeat(self, endpoint: UdpEndpoint) -> tuple[Address, mavlink.MAVLink_message]:
        print(f"plant: listening on udp {endpoint.address[0]}:{endpoint.address[1]}, "
              "waiting for the autopilot's HEARTBEAT", file=sys.stderr, flush=True)
        deadline = time.monotonic() + self.config.wait_for_autopilot
        while time.monotonic() < deadline:
            endpoint.wait(0.2)
            for msg, address in endpoint.receive():
                if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                    print(f"plant: autopilot at {address[0]}:{address[1]}, starting",
                          file=sys.stderr, flush=True)
                    return address, msg
        raise TimeoutError(f"no HEARTBEAT within {self.config.wait_for_autopilot:.0f} s")

    def _loop(self, endpoint: UdpEndpoint, peer: Address, tlog: TlogWriter | None) -> None:
        cfg = self.config
        n_steps = int(round(cfg.duration * cfg.physics_rate_hz))
        gps_every = max(1, int(round(cfg.physics_rate_hz / cfg.gps_rate_hz)))
        progress_every = max(1, int(round(cfg.progress_every * cfg.physics_rate_hz)))
        lockstep = PlantLockstep(endpoint, cfg.resend_timeout, cfg.give_up_after)
        link = endpoint.link
        started = time.monotonic()
        command = ActuatorCommand(0, (0.0, 0.0, 0.0, 0.0), armed=False, lockstep=cfg.lockstep)
        for k in range(n_steps + 1):
            t_usec = k * self.dt_usec
            messages = self._step_messages(t_usec, with_gps=k % gps_every == 0)
            datagram = b"".join(m.pack(link) for m in messages)
            if tlog:
                for m in messages:
                    tlog.write(t_usec, m)
            if cfg.lockstep:
                command = lockstep.exchange(datagram, t_usec, peer)
                if tlog:
                    tlog.write(t_usec, lockstep.last_reply)
            else:
                endpoint.send(datagram, peer)
                command = self._free_run_wait(endpoint, command, t_usec, started, k, tlog)
            self._apply(command)
            wrenches = self._wrenches(t_usec)  # at t, t + dt/2, t + dt: evaluated once
            if self.log:
                self._log_row(t_usec, wrenches[0])
            if k < n_steps:
                self.body.step(self.dt_usec * 1e-6, wrenches)
                self._acceleration = self.body.acceleration(wrenches[2])
            if k and k % progress_every == 0:
                wall = time.monotonic() - started
                print(f"plant: t = {t_usec / 1e6:6.1f} / {cfg.duration:.1f} s  "
                      f"({t_usec / 1e6 / wall:5.1f}x real time)", file=sys.stderr, flush=True)
        self.stats.steps = n_steps + 1
        self.stats.resends = lockstep.stats.resends
        self.stats.stale_replies += lockstep.stats.stale_replies
        self.stats.wall_time = time.monotonic() - started

    def _free_run_wait(
        self, endpoint: UdpEndpoint, last: ActuatorCommand, t_usec: int, started: float, k: int,
        tlog: TlogWriter | None,
    ) -> ActuatorCommand:
        """Free-run: take answers until this step's wall deadline; hold the last one if late."""
        deadline = started + (k + 1) * self.dt_usec * 1e-6 / self.config.speed
        newest, on_time = last, False
        while True:
            for msg, _ in endpoint.receive():
                if msg.get_msgId() != mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                    continue
                if newest.time_usec <= msg.time_usec <= t_usec:
                    newest = decode_actuators(msg)
                    on_time = on_time or msg.time_usec == t_usec
                    if tlog:
                        tlog.write(t_usec, msg)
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

    # --- physics -----------------------------------------------------------------------------

    def _step_messages(self, t_usec: int, with_gps: bool) -> list[mavlink.MAVLink_message]:
        s = self.body.state
        truth = TruthSample(t_usec, s.position, s.velocity, s.attitude, s.angular_rate,
                            self._acceleration)
        messages = [encode_odometry(truth), encode_state_quaternion(truth, self.home)]
        if with_gps:
            messages.append(encode_gps(self.gps.measure(t_usec, s)))
        messages.append(encode_imu(self.imu.measure(t_usec, s, self._acceleration)))
        return messages

    def _apply(self, command: ActuatorCommand) -> None:
        """Rotor speeds from the command: fraction of omega_max, limited to [0, omega_max];
        zero when disarmed; a non-finite command is rejected and the last one held."""
        if not command.armed:
            self.omega = (0.0, 0.0, 0.0, 0.0)
            return
        fractions = command.rotor_fractions
        if not all(math.isfinite(f) for f in fractions):
            self.stats.rejected_commands += 1
            return
        w_max = self.vehicle.max_rotor_speed
        self.omega = tuple(min(max(f, 0.0), 1.0) * w_max for f in fractions)  # type: ignore

    def _wrench(self, t: float) -> Wrench:
        lift, tx, ty, tz = rotor_wrench(self.vehicle, self.omega)
        force, torque = self.disturbance.evaluate(t)
        return Wrench(lift, (tx, ty, tz), force, torque)

    def _wrenches(self, t_usec: int) -> tuple[Wrench, Wrench, Wrench]:
        """The wrench over the coming step for RK4: rotor commands held, disturbances moving."""
        dt = self.dt_usec * 1e-6
        t = t_usec * 1e-6
        return (self._wrench(t), self._wrench(t + dt / 2), self._wrench(t + dt))

    # --- logging -----------------------------------------------------------------------------

    def _log_row(self, t_usec: int, w: Wrench) -> None:
        s = self.body.state
        t = t_usec * 1e-6
        self.log.append([  # type: ignore[union-attr]
            t, *s.position, *s.velocity, *euler_from_quaternion(s.attitude), *s.angular_rate,
            *self.omega, w.lift, *w.torque, *w.disturbance_force, *w.disturbance_torque,
        ])
