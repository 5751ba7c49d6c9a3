#!/usr/bin/env python
"""How fast the SITL pair runs, and where its time goes.

Three ways of flying the same scenario (default ``missions/scenarios/zhao2020_sec4.toml``: the Section 4.1
spiral under the Section 4.1 disturbances, composite HSMO controller, 1000 Hz physics):

1. **pair** - ``python -m plant`` and ``python -m autopilot`` as two processes in UDP lockstep,
   timed by the plant itself (its ``plant: done, N steps in W s wall`` line: the stepping loop
   only, not start-up or the wait for the first HEARTBEAT);
2. **in-process** - the plant's physics step (RK4 with the rotor wrench and the disturbance at
   t, t + dt/2, t + dt) and the autopilot's controller tick called in one loop: no sensors, no
   MAVLink, no sockets;
3. **in-process + MAVLink** - as 2, plus what crosses the link every step without the sockets:
   the plant's sensor samples and messages (ODOMETRY, HIL_STATE_QUATERNION, HIL_GPS when due,
   HIL_SENSOR) encoded and packed into one datagram, parsed by the autopilot's parser and read
   by its truth estimator; the HIL_ACTUATOR_CONTROLS reply (and the 1 Hz HEARTBEAT) packed and
   parsed back by the plant.

All three count steps as the plant does: ``duration * rate + 1`` exchanges (t = 0 through
t = duration), each worth one physics period, so steps/s is exchanges per wall second and the
real-time factor is ``steps / rate / wall`` (simulated seconds per wall second), the same
figure the plant prints. Each mode is repeated ``--runs`` times; the summary gives the median
and the range, then a Markdown table ready for the README.

Run from anywhere with the project's venv active::

    python scripts/benchmark.py [--runs 5] [--duration 10]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from importlib import metadata
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.control.hsmo_controller import HsmoController
from autopilot.estimation.truth import TruthEstimator, VehicleEstimate
from autopilot.control.gains import Gains, load_gains
from autopilot.navigation.trajectory import SampledTrajectory
from mavlink_link.codec import (
    ActuatorCommand,
    TruthSample,
    decode_actuators,
    encode_actuators,
    encode_gps,
    encode_imu,
    encode_odometry,
    encode_state_quaternion,
    heartbeat,
)
from sitl.common.frames import Vector3, euler_from_quaternion
from sitl.common.scenario import Scenario, load_scenario
from sitl.common.airframe import VehicleParams, load_vehicle, rotor_wrench
from plant.__main__ import initial_state_from_config
from plant.disturbances import Disturbance, disturbance_from_config
from plant.rigid_body import RigidBody, RigidBodyState, Wrench
from plant.sensors import IdealGps, IdealImu

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = ROOT / "missions" / "scenarios" / "zhao2020_sec4.toml"
DONE_LINE = re.compile(r"plant: done, (\d+) steps in ([0-9.]+) s wall")
HEARTBEAT_PERIOD_USEC = 1_000_000  # the autopilot's in-flight HEARTBEAT, once a simulated second

MODE_PAIR = "pair"
MODE_PHYSICS = "in-process"
MODE_CODEC = "in-process + MAVLink"
MODE_TITLES = {
    MODE_PAIR: "Pair: plant + autopilot processes, UDP lockstep",
    MODE_PHYSICS: "In-process: physics + controller",
    MODE_CODEC: "In-process + MAVLink encode/decode, no sockets",
}


@dataclass(frozen=True)
class Sample:
    """One timed run: lockstep exchanges, wall seconds of the stepping loop, physics rate."""

    steps: int
    wall: float
    rate_hz: float
    note: str = ""

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.steps / self.rate_hz / self.wall


@dataclass(frozen=True)
class Setup:
    """Everything the in-process loops need, loaded once from the scenario (as both sides do)."""

    scenario: Scenario
    vehicle: VehicleParams  # the plant's true vehicle
    model: VehicleParams  # the autopilot's model of it
    initial: RigidBodyState
    disturbance: Disturbance
    gains: Gains
    trajectory_path: Path
    composite: bool
    armed: bool
    gps_rate_hz: float


# --- the pair ------------------------------------------------------------------------------


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(process: subprocess.Popen[bytes]) -> None:
    """Terminate a child if it is still running, kill it if it does not go within 3 s."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(timeout=3.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def _wait_for_text(path: Path, text: str, process: subprocess.Popen[bytes], timeout: float) -> bool:
    """Poll a child's log file until ``text`` appears; False if the child exits first."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return True
        if process.poll() is not None:
            return text in path.read_text(errors="replace")
        time.sleep(0.02)
    raise TimeoutError(f"no {text!r} from {process.args!r} within {timeout:.0f} s")


def _tail(path: Path, lines: int = 6) -> str:
    return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])


def run_pair(scenario: Path, duration: float, rate_hz: float, workdir: Path, tag: str) -> Sample:
    """Fly the scenario with the two processes; the plant's own wall time of its loop.

    The plant is started first and the autopilot only once the plant listens, so the first
    HEARTBEAT is not lost (which would add a second of start-up, outside the timing anyway).
    Both children are terminated (then killed) on any way out of here.
    """
    python = sys.executable
    timeout = 60.0 + 20.0 * duration  # the pair runs faster than real time; this is a hang
    for attempt in range(3):  # another program may take the free port before the plant binds it
        port = free_udp_port()
        plant_log = workdir / f"{tag}-try{attempt}-plant.log"
        autopilot_log = workdir / f"{tag}-try{attempt}-autopilot.log"
        children: list[subprocess.Popen[bytes]] = []
        try:
            with open(plant_log, "wb") as plant_err, open(autopilot_log, "wb") as autopilot_err:
                plant = subprocess.Popen(
                    [python, "-m", "plant", str(scenario), "--port", str(port),
                     "--duration", repr(duration)],
                    cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                    stderr=plant_err,
                )
                children.append(plant)
                if not _wait_for_text(plant_log, "waiting for the autopilot", plant, 60.0):
                    continue  # the plant exited before listening (port taken?): try again
                autopilot = subprocess.Popen(
                    [python, "-m", "autopilot", str(scenario), "--plant", f"127.0.0.1:{port}",
                     "--idle-exit", "0.5"],
                    cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                    stderr=autopilot_err,
                )
                children.append(autopilot)
                plant_rc = plant.wait(timeout=timeout)
                autopilot_rc = autopilot.wait(timeout=10.0)
        finally:
            for child in reversed(children):
                _stop(child)
        match = DONE_LINE.search(plant_log.read_text(errors="replace"))
        if plant_rc != 0 or match is None:
            raise RuntimeError(f"plant exited with {plant_rc}:\n{_tail(plant_log)}\n"
                               f"autopilot:\n{_tail(autopilot_log)}")
        if autopilot_rc != 0:
            raise RuntimeError(f"autopilot exited with {autopilot_rc}:\n{_tail(autopilot_log)}")
        steps, wall = int(match.group(1)), float(match.group(2))
        return Sample(steps, wall, rate_hz, f"port {port}")
    raise RuntimeError(f"the plant did not start listening in 3 tries:\n{_tail(plant_log)}")


# --- in one process ------------------------------------------------------------------------


def load_setup(path: Path) -> Setup:
    """Read the scenario the way ``python -m plant`` and ``python -m autopilot`` do."""
    scenario = load_scenario(path)
    vehicle = load_vehicle(scenario.vehicle_path)
    plant_cfg, autopilot_cfg = scenario.plant, scenario.autopilot
    return Setup(
        scenario=scenario,
        vehicle=vehicle,
        model=load_vehicle(scenario.resolve(autopilot_cfg.get("model", scenario.vehicle_path))),
        initial=initial_state_from_config(plant_cfg.get("initial_state", {})),
        disturbance=disturbance_from_config(plant_cfg.get("disturbance", {}), vehicle),
        gains=load_gains(scenario.resolve(autopilot_cfg["gains"])),
        trajectory_path=scenario.resolve(autopilot_cfg["trajectory"]),
        composite=autopilot_cfg.get("controller", "composite") == "composite",
        armed=bool(autopilot_cfg.get("autostart", True)),
        gps_rate_hz=float(plant_cfg.get("gps_rate_hz", 10.0)),
    )


Omega = tuple[float, float, float, float]


def _apply(command: ActuatorCommand, last: Omega, w_max: float) -> Omega:
    """The plant's rule: fractions of omega_max limited to [0, 1], zero when disarmed, a
    non-finite command rejected (the last speeds held)."""
    if not command.armed:
        return (0.0, 0.0, 0.0, 0.0)
    f = command.rotor_fractions
    if not all(math.isfinite(x) for x in f):
        return last
    return (min(max(f[0], 0.0), 1.0) * w_max, min(max(f[1], 0.0), 1.0) * w_max,
            min(max(f[2], 0.0), 1.0) * w_max, min(max(f[3], 0.0), 1.0) * w_max)


def _wrench_function(setup: Setup) -> Callable[[float, Omega], Wrench]:
    vehicle, disturbance = setup.vehicle, setup.disturbance

    def wrench(t: float, omega: Omega) -> Wrench:
        lift, tx, ty, tz = rotor_wrench(vehicle, omega)
        force, torque = disturbance.evaluate(t)
        return Wrench(lift, (tx, ty, tz), force, torque)

    return wrench


def _tracking_error(body: RigidBody, trajectory: SampledTrajectory, t: float) -> float:
    """Distance [m] from the vehicle to the setpoint at ``t`` (a check that it really flies)."""
    p, pd = body.state.position, trajectory.sample(t).position
    return math.dist(p, pd)


def run_in_process(setup: Setup, duration: float) -> Sample:
    """Physics + controller in one loop: the plant's ``_advance`` and the autopilot's tick."""
    vehicle, model = setup.vehicle, setup.model
    rate = setup.scenario.physics_rate_hz
    body = RigidBody(vehicle, setup.initial)
    controller = HsmoController(model, setup.gains, composite=setup.composite)
    trajectory = SampledTrajectory.from_csv(setup.trajectory_path)
    wrench = _wrench_function(setup)
    dt_usec = int(round(1e6 / rate))
    dt = dt_usec * 1e-6
    n_steps = int(round(duration * rate))
    w_model, w_plant, armed = model.max_rotor_speed, vehicle.max_rotor_speed, setup.armed
    omega: Omega = (0.0, 0.0, 0.0, 0.0)

    started = time.perf_counter()
    for k in range(n_steps + 1):
        t_usec = k * dt_usec
        t = t_usec * 1e-6
        s = body.state
        estimate = VehicleEstimate(t_usec, s.position, s.velocity, s.attitude,
                                   euler_from_quaternion(s.attitude), s.angular_rate)
        out = controller.update(t, estimate, trajectory.sample(t))
        fractions = tuple(w / w_model for w in out.rotor_speeds)
        omega = _apply(ActuatorCommand(t_usec, fractions, armed), omega, w_plant)  # type: ignore[arg-type]
        if k < n_steps:
            body.step(dt, (wrench(t, omega), wrench(t + dt / 2, omega), wrench(t + dt, omega)))
    wall = time.perf_counter() - started
    error = _tracking_error(body, trajectory, n_steps * dt)
    return Sample(n_steps + 1, wall, rate, f"|p - p_d| at t = {n_steps * dt:g} s: {error:.3f} m")


def _parse(parser: mavlink.MAVLink, datagram: bytes) -> list[mavlink.MAVLink_message]:
    """Decode one datagram as the endpoints do; any bad message is an error here."""
    messages = parser.parse_buffer(datagram) or []
    if any(m.get_type() == "BAD_DATA" for m in messages):
        raise RuntimeError("the codec produced a datagram its own parser rejects")
    return messages


def run_in_process_codec(setup: Setup, duration: float) -> Sample:
    """As :func:`run_in_process`, with the step's sensors and MAVLink traffic but no sockets."""
    vehicle, model, home = setup.vehicle, setup.model, setup.scenario.home
    rate = setup.scenario.physics_rate_hz
    body = RigidBody(vehicle, setup.initial)
    controller = HsmoController(model, setup.gains, composite=setup.composite)
    trajectory = SampledTrajectory.from_csv(setup.trajectory_path)
    estimator = TruthEstimator()
    imu, gps = IdealImu(home, vehicle.gravity), IdealGps(home, setup.gps_rate_hz)
    wrench = _wrench_function(setup)
    # one MAVLink object per sender (sequence numbers, signing) and one parser per receiver
    plant_link = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    autopilot_link = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    plant_parser, autopilot_parser = mavlink.MAVLink(None), mavlink.MAVLink(None)
    plant_parser.robust_parsing = autopilot_parser.robust_parsing = True
    dt_usec = int(round(1e6 / rate))
    dt = dt_usec * 1e-6
    n_steps = int(round(duration * rate))
    gps_every = max(1, int(round(rate / setup.gps_rate_hz)))
    w_model, w_plant, armed = model.max_rotor_speed, vehicle.max_rotor_speed, setup.armed
    omega: Omega = (0.0, 0.0, 0.0, 0.0)
    acceleration: Vector3 = (0.0, 0.0, 0.0)
    next_heartbeat = 0
    sensor_id = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
    actuator_id = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS

    started = time.perf_counter()
    for k in range(n_steps + 1):
        t_usec = k * dt_usec
        t = t_usec * 1e-6
        # plant: this step's messages, one datagram
        s = body.state
        truth = TruthSample(t_usec, s.position, s.velocity, s.attitude, s.angular_rate,
                            acceleration)
        messages = [encode_odometry(truth), encode_state_quaternion(truth, home)]
        if k % gps_every == 0:
            messages.append(encode_gps(gps.measure(t_usec, s)))
        messages.append(encode_imu(imu.measure(t_usec, s, acceleration)))
        datagram = b"".join(m.pack(plant_link) for m in messages)
        # autopilot: parse, estimate, control, answer (with the HEARTBEAT when due)
        sensor_time: int | None = None
        for msg in _parse(autopilot_parser, datagram):
            estimator.handle(msg)
            if msg.get_msgId() == sensor_id:
                sensor_time = msg.time_usec
        estimate = estimator.estimate(t_usec) if sensor_time == t_usec else None
        if estimate is None:
            raise RuntimeError(f"step t = {t_usec} us did not get through the codec")
        out = controller.update(t, estimate, trajectory.sample(t))
        reply = encode_actuators(ActuatorCommand(
            t_usec, tuple(w / w_model for w in out.rotor_speeds),  # type: ignore[arg-type]
            armed=armed, lockstep=True,
        )).pack(autopilot_link)
        if t_usec >= next_heartbeat:
            reply += heartbeat().pack(autopilot_link)
            next_heartbeat = t_usec + HEARTBEAT_PERIOD_USEC
        # plant: take the matching HIL_ACTUATOR_CONTROLS, apply it, integrate
        command: ActuatorCommand | None = None
        for msg in _parse(plant_parser, reply):
            if msg.get_msgId() == actuator_id and msg.time_usec == t_usec:
                command = decode_actuators(msg)
        if command is None:
            raise RuntimeError(f"no HIL_ACTUATOR_CONTROLS for t = {t_usec} us")
        omega = _apply(command, omega, w_plant)
        if k < n_steps:
            body.step(dt, (wrench(t, omega), wrench(t + dt / 2, omega), wrench(t + dt, omega)))
            acceleration = body.acceleration(wrench(t + dt, omega))
    wall = time.perf_counter() - started
    error = _tracking_error(body, trajectory, n_steps * dt)
    return Sample(n_steps + 1, wall, rate, f"|p - p_d| at t = {n_steps * dt:g} s: {error:.3f} m")


# --- the machine and the report ------------------------------------------------------------


def cpu_model() -> str:
    """The CPU's name from /proc/cpuinfo (x86 'model name', ARM 'Hardware'/'Model')."""
    try:
        text = Path("/proc/cpuinfo").read_text(errors="replace")
    except OSError:
        text = ""
    for key in ("model name", "Hardware", "Model", "cpu model", "Processor"):
        match = re.search(rf"^{key}\s*:\s*(.+)$", text, re.MULTILINE)
        if match:
            return " ".join(match.group(1).split())
    return platform.processor() or platform.machine() or "unknown"


def core_count() -> str:
    """Logical CPUs, and how many this process may run on when that is fewer."""
    total = os.cpu_count() or 0
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else total
    return f"{total} logical CPUs" + (f" ({usable} usable)" if usable != total else "")


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine_facts() -> list[tuple[str, str]]:
    """(label, value) pairs describing where the benchmark ran."""
    return [
        ("CPU", cpu_model()),
        ("Cores", core_count()),
        ("OS", platform.platform(terse=True)),
        ("Python", platform.python_version() + (
            "" if platform.python_implementation() == "CPython"
            else f" ({platform.python_implementation()})")),
        ("numpy", np.__version__),
        ("pymavlink", _version("pymavlink")),
        ("Date", datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")),
    ]


@dataclass(frozen=True)
class Summary:
    """Median and range of one mode's runs."""

    mode: str
    runs: int
    steps_per_second: float
    real_time_factor: float
    rtf_min: float
    rtf_max: float
    sps_min: float
    sps_max: float

    @property
    def usec_per_step(self) -> float:
        return 1e6 / self.steps_per_second

    @staticmethod
    def of(mode: str, samples: Sequence[Sample]) -> Summary:
        sps = [s.steps_per_second for s in samples]
        rtf = [s.real_time_factor for s in samples]
        return Summary(mode, len(samples), statistics.median(sps), statistics.median(rtf),
                       min(rtf), max(rtf), min(sps), max(sps))


def _progress(mode: str, i: int, runs: int, sample: Sample) -> None:
    wall = f"{sample.wall:.2f}" if mode == MODE_PAIR else f"{sample.wall:.3f}"  # plant: 10 ms
    print(f"  [{mode} {i}/{runs}] {sample.steps} steps in {wall} s wall: "
          f"{sample.steps_per_second:8.0f} steps/s, {sample.real_time_factor:6.2f}x real time"
          f"  ({sample.note})", flush=True)


def markdown_table(summaries: Sequence[Summary], facts: Sequence[tuple[str, str]],
                   scenario: str, duration: float, rate: float) -> str:
    """The README snippet: one line of machine facts and one table row per mode."""
    machine = ", ".join(f"{value}" if label in ("CPU", "Cores") else f"{label} {value}"
                        for label, value in facts if label != "Date")
    date = dict(facts)["Date"]
    runs = max(s.runs for s in summaries)
    lines = [
        f"Scenario `{scenario}`, {duration:g} s simulated at {rate:g} Hz, median of {runs} runs "
        f"({machine}; {date}).",
        "",
        "| Mode | Steps/s | Real-time factor | Range (min-max) | us/step |",
        "|---|---:|---:|---:|---:|",
    ]
    for s in summaries:
        lines.append(f"| {MODE_TITLES[s.mode]} | {s.steps_per_second:,.0f} | "
                     f"{s.real_time_factor:.2f}x | {s.rtf_min:.2f}x-{s.rtf_max:.2f}x | "
                     f"{s.usec_per_step:.0f} |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python scripts/benchmark.py",
        description="Time the plant/autopilot pair (two processes, UDP lockstep) against the "
        "same physics and controller in one process, with and without MAVLink encode/decode.",
    )
    p.add_argument("--runs", type=int, default=5, help="runs per mode; medians (default 5)")
    p.add_argument("--duration", type=float, default=10.0,
                   help="simulated seconds per run (default 10)")
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                   help="scenario TOML file (default missions/scenarios/zhao2020_sec4.toml)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # SIGTERM unwinds like Ctrl-C, so the finally blocks stop the plant and the autopilot
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    if args.runs < 1 or not args.duration > 0:
        print("benchmark: --runs must be at least 1 and --duration positive", file=sys.stderr)
        return 2
    setup = load_setup(args.scenario)
    rate = setup.scenario.physics_rate_hz
    facts = machine_facts()
    print(f"Benchmark: scenario '{setup.scenario.name}', {args.duration:g} s simulated at "
          f"{rate:g} Hz, {args.runs} runs per mode, "
          f"{'composite' if setup.composite else 'traditional'} controller")
    for label, value in facts:
        print(f"  {label:<10} {value}")
    print(flush=True)

    samples: dict[str, list[Sample]] = {MODE_PAIR: [], MODE_PHYSICS: [], MODE_CODEC: []}
    print(f"{MODE_TITLES[MODE_PAIR]} (wall time from the plant's 'done' line):", flush=True)
    with tempfile.TemporaryDirectory(prefix="sitl-benchmark-") as tmp:
        for i in range(1, args.runs + 1):
            sample = run_pair(setup.scenario.path, args.duration, rate, Path(tmp), f"run{i}")
            samples[MODE_PAIR].append(sample)
            _progress(MODE_PAIR, i, args.runs, sample)
    for mode, run in ((MODE_PHYSICS, run_in_process), (MODE_CODEC, run_in_process_codec)):
        print(f"{MODE_TITLES[mode]}:", flush=True)
        for i in range(1, args.runs + 1):
            sample = run(setup, args.duration)
            samples[mode].append(sample)
            _progress(mode, i, args.runs, sample)

    summaries = [Summary.of(mode, runs) for mode, runs in samples.items()]
    print("\nSummary (median of runs; range is min-max):")
    width = max(len(MODE_TITLES[s.mode]) for s in summaries)
    for s in summaries:
        print(f"  {MODE_TITLES[s.mode]:<{width}}  {s.steps_per_second:8.0f} steps/s "
              f"({s.sps_min:.0f}-{s.sps_max:.0f}), {s.real_time_factor:6.2f}x real time "
              f"({s.rtf_min:.2f}x-{s.rtf_max:.2f}x), {s.usec_per_step:6.0f} us/step")
    pair, physics, codec = summaries
    print("\nWhere a step's time goes (medians, us per step):")
    print(f"  physics + controller                        {physics.usec_per_step:6.0f}")
    print(f"  + sensors and MAVLink encode/decode         "
          f"{codec.usec_per_step - physics.usec_per_step:6.0f}")
    print(f"  + UDP, two processes, lockstep, plant log   "
          f"{pair.usec_per_step - codec.usec_per_step:6.0f}")
    print(f"  = pair                                      {pair.usec_per_step:6.0f}")

    print("\nMarkdown for the README:\n")
    print(markdown_table(summaries, facts, setup.scenario.path.name, args.duration, rate))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        print("benchmark: interrupted", file=sys.stderr)
        sys.exit(130)
