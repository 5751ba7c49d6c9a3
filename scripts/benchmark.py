#!/usr/bin/env python
"""How fast the SITL runs, and how close the pair gets to its floor.

Every mode flies the same scenario (default: the paper's Section 4 experiment, composite
controller, 1 kHz physics) through the one simulation loop, ``sitl.simulate.simulate``:

* **pair** - ``python -m plant`` and ``python -m autopilot`` as two processes in UDP lockstep,
  timed by the plant's own ``plant: done, N steps in W s wall`` line (the stepping loop only);
* **in-process** - the plant model and the flight stack in one process, no MAVLink;
* **in-process + codec** - as in-process, but each step's frame and command are packed and
  parsed by pymavlink as the link does (no sockets);
* **floor** - two bare Python processes trading one datagram per step of the pair's sizes
  (the step's sensor datagram one way, the actuator reply the other), blocking ``recvfrom`` on
  both sides: what a two-process lockstep costs with no simulation at all.

Steps/s counts lockstep exchanges per wall second; the real-time factor is simulated seconds
per wall second. Each mode runs ``--runs`` times; the summary gives medians and ranges, the
machine, and a Markdown table for the README::

    python scripts/benchmark.py [--runs 5] [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from importlib import metadata
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from autopilot.build import build_stack, load_setup
from autopilot.flight_stack import FlightStack
from mavlink_link import codec
from plant.build import build_plant
from sitl.cli import free_udp_port
from sitl.common.samples import ActuatorCommand, SensorFrame
from sitl.common.scenario import Scenario, load_scenario
from sitl.simulate import InProcessAutopilot, simulate

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = ROOT / "missions" / "scenarios" / "zhao2020_sec4.toml"
ESTIMATOR = "truth"  # the paper's experiment as the README table flies it (the filter: see README)
DONE_LINE = re.compile(r"plant: done, (\d+) steps in ([0-9.]+) s wall")


@dataclass(frozen=True)
class Sample:
    steps: int
    wall: float
    dt: float  # simulated seconds per step

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall

    @property
    def real_time_factor(self) -> float:
        return self.steps * self.dt / self.wall


# --- the modes -----------------------------------------------------------------------------


def run_pair(scenario: Path, duration: float) -> Sample:
    """Both processes in lockstep; the plant times its own loop."""
    port = free_udp_port()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "plant.err"
        with open(log, "wb") as err:
            plant = subprocess.Popen(
                [sys.executable, "-m", "plant", str(scenario), "--port", str(port),
                 "--duration", repr(duration)], cwd=ROOT, stderr=err,
                stdout=subprocess.DEVNULL)
            autopilot = subprocess.Popen(
                [sys.executable, "-m", "autopilot", str(scenario), "--no-gcs",
                 "--estimator", ESTIMATOR, "--plant", f"127.0.0.1:{port}", "--idle-exit", "2"],
                cwd=ROOT,
                stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
            try:
                plant.wait(timeout=120 + 20 * duration)
            finally:
                for p in (plant, autopilot):
                    if p.poll() is None:
                        p.terminate()
                        p.wait(10)
        match = DONE_LINE.search(log.read_text(errors="replace"))
    if match is None:
        raise RuntimeError("the pair did not finish (no 'plant: done' line)")
    steps, wall = int(match.group(1)), float(match.group(2))
    return Sample(steps, wall, duration / (steps - 1))


class CodecAutopilot:
    """The flight stack behind a pymavlink pack-and-parse of every frame and reply."""

    def __init__(self, stack: FlightStack, home) -> None:
        self.stack, self.home = stack, home
        self.plant_link, self.autopilot_link = mavlink.MAVLink(None), mavlink.MAVLink(None)
        self.to_autopilot, self.to_plant = mavlink.MAVLink(None), mavlink.MAVLink(None)
        self.frames = codec.FrameAssembler()

    def exchange(self, frame: SensorFrame) -> ActuatorCommand:
        data = codec.pack_all(self.plant_link, codec.encode_frame(frame, self.home))
        imu = None
        for msg in self.to_autopilot.parse_buffer(data):
            imu = self.frames.add(msg) or imu
        result = self.stack.step(self.frames.frame(imu))  # type: ignore[arg-type]
        reply = codec.encode_actuators(result.command).pack(self.autopilot_link)  # type: ignore
        (msg,) = self.to_plant.parse_buffer(reply)
        return codec.decode_actuators(msg)


def _in_process(scenario: Scenario, duration: float,
                port: Callable[[FlightStack], object]) -> Sample:
    plant = build_plant(scenario)
    stack = build_stack(load_setup(scenario, estimator=ESTIMATOR))
    stats = simulate(plant, port(stack), duration)  # type: ignore[arg-type]
    return Sample(stats.steps, stats.wall_time, plant.dt_usec * 1e-6)


def run_in_process(scenario: Scenario, duration: float) -> Sample:
    return _in_process(scenario, duration, lambda s: InProcessAutopilot(s, wire_rounding=False))


def run_in_process_codec(scenario: Scenario, duration: float) -> Sample:
    return _in_process(scenario, duration, lambda s: CodecAutopilot(s, scenario.home))


FLOOR_PEER = """
import socket, sys
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
print(sock.getsockname()[1], flush=True)
reply = bytes(int(sys.argv[1]))
while True:
    data, peer = sock.recvfrom(65535)
    if not data:
        break
    sock.sendto(reply, peer)
"""


def datagram_sizes(scenario: Scenario) -> tuple[int, int]:
    """(sensor datagram, actuator reply) sizes of one step of the pair, in bytes."""
    plant = build_plant(scenario)
    link = mavlink.MAVLink(None)
    frame = plant.sense(0)
    sent = len(codec.pack_all(link, codec.encode_frame(frame, scenario.home)))
    reply = len(codec.encode_actuators(ActuatorCommand(0, (0.5,) * 4, True)).pack(link))
    return sent, reply


def run_floor(steps: int, sizes: tuple[int, int], dt: float) -> Sample:
    """Two bare processes trading one datagram each way per step, blocking receive."""
    import socket

    peer = subprocess.Popen([sys.executable, "-c", FLOOR_PEER, str(sizes[1])],
                            stdout=subprocess.PIPE, text=True)
    try:
        port = int(peer.stdout.readline())  # type: ignore[union-attr]
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.connect(("127.0.0.1", port))
        payload = bytes(sizes[0])
        started = time.perf_counter()
        for _ in range(steps):
            sock.send(payload)
            sock.recv(65535)
        wall = time.perf_counter() - started
        sock.send(b"")
        sock.close()
    finally:
        peer.wait(5)
    return Sample(steps, wall, dt)


# --- reporting -------------------------------------------------------------------------------


def machine() -> str:
    try:
        cpu = re.search(r"^model name\s*:\s*(.+)$", Path("/proc/cpuinfo").read_text(),
                        re.MULTILINE)
        cpu_name = " ".join(cpu.group(1).split()) if cpu else platform.processor()
    except OSError:
        cpu_name = platform.processor() or platform.machine()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return (f"{cpu_name}, {cores} logical CPUs, {platform.platform(terse=True)}, Python "
            f"{platform.python_version()}, pymavlink {metadata.version('pymavlink')}, "
            f"{datetime.now().astimezone():%Y-%m-%d %H:%M %Z}")


@dataclass(frozen=True)
class Summary:
    title: str
    samples: list[Sample]

    @property
    def median_sps(self) -> float:
        return statistics.median(s.steps_per_second for s in self.samples)

    @property
    def median_rtf(self) -> float:
        return statistics.median(s.real_time_factor for s in self.samples)

    def row(self, floor: float | None) -> str:
        rtfs = [s.real_time_factor for s in self.samples]
        share = f"{self.median_sps / floor:.0%}" if floor else "-"
        return (f"| {self.title} | {self.median_sps:,.0f} | {self.median_rtf:.2f}x | "
                f"{min(rtfs):.2f}x-{max(rtfs):.2f}x | {1e6 / self.median_sps:.0f} | {share} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    args = p.parse_args(argv)
    if args.runs < 1 or not args.duration > 0:
        print("benchmark: --runs must be >= 1 and --duration > 0", file=sys.stderr)
        return 2
    scenario = load_scenario(args.scenario)
    dt = 1.0 / scenario.physics_rate_hz
    steps = int(round(args.duration / dt)) + 1
    sizes = datagram_sizes(scenario)
    modes: list[tuple[str, Callable[[], Sample]]] = [
        ("Floor: two bare processes, one datagram each way per step", lambda: run_floor(
            steps, sizes, dt)),
        ("Pair: plant + autopilot processes, UDP lockstep", lambda: run_pair(
            scenario.path, args.duration)),
        ("In-process: plant model + flight stack", lambda: run_in_process(
            scenario, args.duration)),
        ("In-process + pymavlink pack/parse, no sockets", lambda: run_in_process_codec(
            scenario, args.duration)),
    ]
    print(f"benchmark: {scenario.name}, {args.duration:g} s at {scenario.physics_rate_hz:g} Hz, "
          f"{args.runs} runs per mode; datagrams {sizes[0]} B out, {sizes[1]} B back\n"
          f"machine: {machine()}", flush=True)
    summaries = []
    for title, run in modes:
        samples = []
        for i in range(args.runs):
            sample = run()
            samples.append(sample)
            print(f"  [{title.split(':')[0]} {i + 1}/{args.runs}] {sample.steps} steps, "
                  f"{sample.wall:.2f} s, {sample.real_time_factor:.2f}x real time", flush=True)
        summaries.append(Summary(title, samples))
    floor = summaries[0].median_sps
    print("\n| mode | steps/s (median) | real time (median) | range | us/step | of floor |")
    print("|---|---:|---:|---:|---:|---:|")
    for s in summaries:
        print(s.row(floor if s.title.startswith("Pair") else None))
    print(f"\n{scenario.name}, {args.duration:g} s simulated per run, median of {args.runs}; "
          f"{machine()}.")
    in_process_section(scenario.path, args.runs, args.duration)
    return 0


# --- in-process section: the loop with and without the JIT, and the cost of start-up --------

IN_PROCESS_PROBE = """
import json, sys, time
started = time.perf_counter()
import sitl.common.jit as jit
if jit.ENABLED:
    import numba  # what the first kernel call imports (sitl/common/jit.py), timed here
numba_import = time.perf_counter() - started
from autopilot.build import build_stack, load_setup
from plant.build import build_plant
from sitl.common.scenario import load_scenario
from sitl.simulate import InProcessAutopilot, Simulation
imported = time.perf_counter() - started
scenario = load_scenario(sys.argv[1])
plant = build_plant(scenario)
stack = build_stack(load_setup(scenario, estimator="truth"))
sim = Simulation(plant, InProcessAutopilot(stack, wire_rounding=False))
built = time.perf_counter() - started
sim.step()
first_step = time.perf_counter() - started
first_step_at = time.time()
steps = int(round(float(sys.argv[2]) * 1e6 / plant.dt_usec))
loop_started = time.perf_counter()
sim.run(steps * plant.dt_usec * 1e-6)
wall = time.perf_counter() - loop_started
print(json.dumps({"jit": jit.ENABLED, "numba_import": numba_import, "imported": imported,
                  "built": built, "first_step": first_step, "first_step_at": first_step_at,
                  "steps": steps, "wall": wall, "dt": plant.dt_usec * 1e-6}))
"""


def in_process_section(scenario: Path, runs: int, duration: float) -> None:
    """The in-process loop (plant model + flight stack, the paper's composite controller, the
    truth estimator, no logs, no sockets) with the JIT (SITL_JIT=1, kernels loaded from the
    cache) and without (SITL_JIT=0), each run a fresh process, medians of ``runs``; and start-up
    per process: interpreter start to the first step flown (the process's wall clock), numba's
    import, building the plant, the flight stack and the loop (with the JIT this loads the
    cached kernels: the controller and the loop call each once), and the first-ever compile (an
    empty kernel cache)."""
    import json

    def probe(jit: str, cache: str | None = None) -> dict[str, float]:
        env = dict(os.environ, SITL_JIT=jit)
        if cache is not None:
            env["NUMBA_CACHE_DIR"] = cache
        started = time.time()
        done = subprocess.run([sys.executable, "-c", IN_PROCESS_PROBE, str(scenario),
                               repr(duration)], cwd=ROOT, env=env, capture_output=True,
                              text=True, check=True)
        result: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
        result["to_first_step"] = result["first_step_at"] - started  # the interpreter's start too
        return result

    probe("1")  # the kernels compiled and cached, if they are not yet
    print(f"\nin-process loop: {scenario.name}, {duration:g} s simulated per run, median of "
          f"{runs} processes\nmachine: {machine()}", flush=True)
    print("| SITL_JIT | real time (median) | range | us/step | start to first step | numba "
          "import | building plant, stack and loop |\n|---|---:|---:|---:|---:|---:|---:|")
    for jit in ("1", "0"):
        results = [probe(jit) for _ in range(runs)]
        rtf = [r["steps"] * r["dt"] / r["wall"] for r in results]
        med = statistics.median
        print(f"| {jit} | {med(rtf):.1f}x | {min(rtf):.1f}x-{max(rtf):.1f}x | "
              f"{1e6 * med(r['wall'] / r['steps'] for r in results):.1f} | "
              f"{med(r['to_first_step'] for r in results):.2f} s | "
              f"{med(r['numba_import'] for r in results):.2f} s | "
              f"{med(r['built'] - r['imported'] for r in results) * 1e3:.0f} ms |", flush=True)
    with tempfile.TemporaryDirectory(prefix="kernel-cache-") as empty:
        fresh = probe("1", cache=empty)
    print(f"first-ever compile (empty kernel cache): building plant, stack and loop takes "
          f"{fresh['built'] - fresh['imported']:.2f} s, process start to first step "
          f"{fresh['to_first_step']:.2f} s", flush=True)


if __name__ == "__main__":
    sys.exit(main())
