#!/usr/bin/env python
"""How fast the SITL runs, and how close the pair gets to its floor.

Every mode flies the same scenario (default: the paper's Section 4 experiment, composite
controller, 1 kHz physics) through the one simulation loop, ``sitl.simulate.simulate``:

* **pair** - ``python -m plant --speed 0`` and ``python -m autopilot`` as two processes in UDP
  lockstep, unpaced,
  one exchange per physics step, timed by the plant's own ``plant: done, N steps in W s
  wall`` line (the stepping loop only);
* **pair, sensors 250 Hz** - the same with the scenario setting ``[plant] sensor_rate_hz =
  250`` (``--sensor-rate 250``): one exchange per four physics steps, the rotors holding the
  last command between exchanges (PX4's simulators at their default 250 Hz HIL_SENSOR);
* **in-process** - the plant model and the flight stack in one process, no MAVLink;
* **in-process + codec** - as in-process, but each step's frame and command are encoded and
  decoded by the link's codec (no sockets);
* **floor** - two bare Python processes trading one datagram per step of the pair's sizes
  (the step's sensor datagram one way, the actuator reply the other), blocking ``recv`` on
  both sides: what a two-process lockstep costs with no simulation at all, measured in the
  same run. The floor's two processes and the pair's run one on each of two CPUs (pinned), so
  they are compared alike; the floor with both on one CPU is printed beside it, not used.

Besides: each process's start-up (the plant: spawn to serving its port; the autopilot: spawn to
its first answer, i.e. its first HEARTBEAT at the plant and then its warm-up, which the plant's
first step waits for; the pair's steps/s are those after that first step; each against a bare
``python -c "import numpy, pymavlink"`` started just before the pair), and the aggregate
steps/s of 1, 2 and 4 pairs at once (pair i pinned to CPU i mod the CPUs, so pairs do not
starve each other).
``--long`` flies one hour of simulated time and prints each process's RSS at its start and
end (memory must stay flat).

Steps/s counts physics steps per wall second; the real-time factor is simulated seconds per
wall second. Each mode runs ``--runs`` times; the summary gives medians and ranges, the
machine, and the Markdown tables of docs/speed.md::

    python scripts/benchmark.py [--runs 5] [--duration 10] [--long] [--load 2]

``--load N`` runs everything beside N processes spinning in pure Python (``tests/load.py``):
a loaded machine.
``--no-pin`` lets the scheduler place the floor's and the pair's processes.

Three sections stand alone (``--only sweep,batch,dask`` runs just them; ``--skip
sweep,batch,dask`` leaves them out): **sweep**, the CPU seconds of one sweep flight of the paper
table (``sitl.sweep.fly_job``: flight, logs in memory, metrics, claims) against the bare
in-process loop flying the same flight, and against the same flight with CSV logs written and
read back; **batch**, simulated seconds per CPU second of N = 1, 10 and 100 perturbed runs of
one paper-table variant flown as one batch (``sitl.sweep.fly_batch``) and of the same runs
flown one by one (``fly_job``);
**dask**, ``--dask-runs`` runs of each paper-table variant on a local Dask cluster of 1 and 2
worker processes (one thread each), the scaling efficiency T1 / (2 T2), and what a 64-core
cluster would take for 10,000 runs at the measured cost (docs/speed.md). ``--only startup``
prints the start-up lines alone (``--runs`` pairs of ``--duration`` seconds).
"""

from __future__ import annotations

import argparse
import compileall
import contextlib
import io
import math
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

from autopilot.build import build_stack, load_setup
from autopilot.flight_stack import FlightStack
from mavlink_link import codec
from mavlink_link.transport import free_port
from mavlink_link.wire import Framer
from plant.build import build_plant
from plant.loop import AutopilotPort
from sitl.simulate import InProcessAutopilot, simulate
from sitl_common.aot import build_if_missing
from sitl_common.errors import guarded
from sitl_common.frames import Home
from sitl_common.samples import ActuatorCommand, SensorFrame
from sitl_common.scenario import Scenario, load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.load, beside the packages
from tests.load import spinning  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = ROOT / "missions" / "scenarios" / "zhao2020_sec4.toml"
ESTIMATOR = "truth"  # the paper's experiment as the README table flies it (the filter: see README)
PIN = True  # --no-pin: the floor and the pair where the scheduler puts them
# the plant's steps and wall time, and the part of it the first step took: the autopilot's first
# answer, after its warm-up (start-up, measured apart; the pair's rate is the loop's after it)
KERNELS_LINE = re.compile(r"; kernels: (.+)$", re.MULTILINE)  # a closing line: who ran them
DONE_LINE = re.compile(r"plant: done, (\d+) steps in ([0-9.]+) s wall \(([0-9.]+) s of it to the "
                       r"first answer")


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


class Watched:
    """A child process whose stderr lines are read as they come, each with its wall time, and
    whose RSS is sampled every ``rss_every`` seconds (0: never)."""

    def __init__(self, cmd: list[str], rss_every: float = 0.0, cpu: int | None = None) -> None:
        self.spawned = time.perf_counter()
        self.name = cmd[2]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE,
                                     stdout=subprocess.DEVNULL, text=True, preexec_fn=(
                                         None if cpu is None else lambda: os.sched_setaffinity(
                                             0, {cpu})))
        self.lines: list[tuple[float, str]] = []
        self.rss_kib: list[tuple[float, int]] = []  # (wall time, RSS)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        if rss_every:
            threading.Thread(target=self._sample, args=(rss_every,), daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stderr is not None  # started with stderr=PIPE
        for line in self.proc.stderr:
            self.lines.append((time.perf_counter(), line))

    def _sample(self, every: float) -> None:
        status = Path(f"/proc/{self.proc.pid}/status")
        while self.proc.poll() is None:
            try:
                match = re.search(r"VmRSS:\s+(\d+)", status.read_text())
            except OSError:
                return
            if match:
                self.rss_kib.append((time.perf_counter(), int(match.group(1))))
            time.sleep(every)

    def wait_for(self, text: str, timeout: float) -> float:
        """Wall seconds from spawn to the first stderr line holding ``text``."""
        deadline = time.perf_counter() + timeout
        while time.perf_counter() < deadline:
            for at, line in list(self.lines):
                if text in line:
                    return at - self.spawned
            if self.proc.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.002)
        raise RuntimeError(f"no {text!r} from {self.name}: "
                           + "".join(line for _, line in self.lines[-5:]))

    def stop(self, timeout: float) -> None:
        try:
            self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.terminate()
                self.proc.wait(10)
            self._reader.join(5)

    def text(self) -> str:
        return "".join(line for _, line in self.lines)


@dataclass(frozen=True)
class PairRun:
    sample: Sample
    plant_startup: float  # spawn to serving its port [s]
    autopilot_startup: float  # spawn to its first answer (its first HEARTBEAT at the plant, then
    # its warm-up, which the plant's first step waits for) [s]
    rss_mib: tuple[tuple[float, float, float], tuple[float, float, float]]  # plant, autopilot:
    # RSS a second after the first step, half-way and at the end [MiB]
    to_first_step: float = math.nan  # the plant's spawn to the first step answered [s]
    bare: float = math.nan  # a bare start (:func:`bare_start`) just before the pair's [s]
    kernels: str = ""  # which code ran the autopilot's kernels (its closing line)


def two_cpus() -> tuple[int | None, int | None]:
    """Where the two processes of a pair or of the floor run: one CPU each (the first two this
    process may use), or anywhere on a single-CPU machine. Pinned, the floor is one number:
    unpinned, the scheduler sometimes puts both bare processes on one CPU, where a datagram's
    wake-up costs a third as much on this VM, and the floor's median jumps from about 72,000 to
    150,000 steps/s from one run to the next."""
    cpus = sorted(os.sched_getaffinity(0))
    return (cpus[0], cpus[1]) if len(cpus) >= 2 and PIN else (None, None)


def start_pair(scenario: Path, duration: float, extra: list[str] | None = None,
               rss_every: float = 0.0,
               cpus: tuple[int | None, int | None] = (None, None)) -> tuple[Watched, Watched]:
    """The plant (on ``cpus[0]``), then once it serves the autopilot (on ``cpus[1]``), on a
    free port."""
    port = free_port()
    plant = Watched([sys.executable, "-m", "plant", str(scenario), "--port", str(port),
                     "--duration", repr(duration), "--speed", "0", *(extra or [])],
                    rss_every, cpus[0])
    plant.wait_for("plant: serving", 60)
    autopilot = Watched([sys.executable, "-m", "autopilot", str(scenario), "--no-gcs",
                         "--estimator", ESTIMATOR, "--plant", f"127.0.0.1:{port}",
                         "--idle-exit", "5"], rss_every, cpus[1])
    return plant, autopilot


PACKAGES = ("autopilot", "plant", "mavlink_link", "sitl", "sitl_common", "missions")


def compile_bytecode() -> None:
    """The project's modules compiled to bytecode (``__pycache__``) before anything is timed, as
    a user's processes have them after their first run (an import writes them) or after a
    ``pip install`` (which compiles what it installs). Start-up is a warm start, the kernels
    loaded from their cache; so is the bytecode. Without this, in a shell with
    ``PYTHONDONTWRITEBYTECODE=1`` (the shells on the benchmark machine have it) every spawned plant
    and autopilot compiled its hundred modules from source again: 0.07 s of the autopilot's
    0.37 s, paid once by a user, while the yardstick's numpy and pymavlink came compiled."""
    for package in PACKAGES:
        compileall.compile_dir(ROOT / package, quiet=1)


def bare_start() -> float:
    """Wall seconds from spawn to exit of ``python -c "import numpy, pymavlink"``: what any
    MAVLink process in Python pays before its own work (the yardstick of the pair's start-up)."""
    started = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import numpy, pymavlink"], cwd=ROOT, check=True)
    return time.perf_counter() - started


def print_startup(pair_runs: list[PairRun]) -> None:
    """The pair runs' start-up, and against the bare start before each (:func:`bare_start`)."""
    kernels = "; ".join(sorted({r.kernels for r in pair_runs}))
    print(f"\nstart-up, spawn to serving (plant) and to the first answer (autopilot; kernels: "
          f"{kernels}; median of {len(pair_runs)}): plant "
          f"{_median([r.plant_startup for r in pair_runs]):.2f} s, autopilot "
          f"{_median([r.autopilot_startup for r in pair_runs]):.2f} s")
    bare = _median([r.bare for r in pair_runs])
    print(f"start-up against a bare `python -c \"import numpy, pymavlink\"` (spawn to exit, "
          f"median of {len(pair_runs)}: {bare:.2f} s): plant "
          f"{_median([r.plant_startup for r in pair_runs]) / bare:.1f}x, autopilot "
          f"{_median([r.autopilot_startup for r in pair_runs]) / bare:.1f}x (issue 24: within 3x); "
          f"the plant's spawn to the first step answered "
          f"{_median([r.to_first_step for r in pair_runs]):.2f} s")


def print_jit_startup(scenario: Path, runs: int) -> None:
    """The same start-up with the ahead-of-time module ignored (``SITL_AOT=0``: numba imported
    and the kernels loaded from its cache, as before sitl_common/aot.py), ``runs`` pairs of
    1 s, each after its own bare start: what the module buys, in the same run."""
    before = os.environ.get("SITL_AOT")
    os.environ["SITL_AOT"] = "0"
    try:
        rows = [run_pair(scenario, 1.0) for _ in range(runs)]
    finally:
        if before is None:
            del os.environ["SITL_AOT"]
        else:
            os.environ["SITL_AOT"] = before
    bare = _median([r.bare for r in rows])
    autopilot = _median([r.autopilot_startup for r in rows])
    plant = _median([r.plant_startup for r in rows])
    kernels = "; ".join(sorted({r.kernels for r in rows}))
    print(f"the same with SITL_AOT=0 (kernels: {kernels}; median of {runs}, bare start "
          f"{bare:.2f} s): plant {plant:.2f} s ({plant / bare:.1f}x), autopilot "
          f"{autopilot:.2f} s ({autopilot / bare:.1f}x)", flush=True)


def first_answer_wait(plant: Watched) -> float:
    """How long the plant's first step waited for the autopilot's first answer [s]."""
    match = DONE_LINE.search(plant.text())
    return float(match.group(3)) if match else 0.0


def finish_pair(plant: Watched, autopilot: Watched, duration: float) -> Sample:
    try:
        plant.stop(120 + 20 * duration)
    finally:
        autopilot.stop(10)
    match = DONE_LINE.search(plant.text())
    if match is None:
        raise RuntimeError("the pair did not finish (no 'plant: done' line): "
                           + plant.text()[-500:])
    steps, wall, first = int(match.group(1)), float(match.group(2)), float(match.group(3))
    return Sample(steps - 1, wall - first, duration / (steps - 1))  # the steps after the first


def run_pair(scenario: Path, duration: float, extra: list[str] | None = None,
             rss_every: float = 0.0) -> PairRun:
    """Both processes in lockstep; the plant times its own loop. A bare start just before, the
    start-up's yardstick under the same load (a loaded machine slows both alike: measured
    after all the pairs instead, the ratio moved between 2.8x and 4.4x from one run to the
    next as the load of the machine's other work came and went)."""
    bare = bare_start()
    plant, autopilot = start_pair(scenario, duration, extra, rss_every, two_cpus())
    plant_startup = plant.wait_for("plant: serving", 60)
    flying = plant.wait_for("plant: autopilot at", 60) + plant.spawned
    sample = finish_pair(plant, autopilot, duration)
    answered = flying + first_answer_wait(plant)
    return PairRun(sample, plant_startup, answered - autopilot.spawned,
                   (_rss_over_flight(plant, flying), _rss_over_flight(autopilot, flying)),
                   answered - plant.spawned, bare,
                   ", ".join(sorted(set(KERNELS_LINE.findall(autopilot.text())))))


def _rss_over_flight(process: Watched, flying: float) -> tuple[float, float, float]:
    """RSS [MiB] a second after the flight began (imports done, first steps flown), half-way
    through the rest of the samples, and the last sample; NaN without samples."""
    samples = [kib for at, kib in process.rss_kib if at >= flying + 1.0]
    if not samples:
        return (math.nan,) * 3
    return samples[0] / 1024, samples[len(samples) // 2] / 1024, samples[-1] / 1024


def run_pairs(scenario: Path, duration: float, count: int) -> Sample:
    """``count`` pairs at once, pair i pinned to CPU i mod the CPUs: their steps over the
    longest wall time."""
    cpus = sorted(os.sched_getaffinity(0))
    pairs = [start_pair(scenario, duration, cpus=(cpus[i % len(cpus)],) * 2)
             for i in range(count)]
    samples = [finish_pair(plant, autopilot, duration) for plant, autopilot in pairs]
    return Sample(sum(s.steps for s in samples), max(s.wall for s in samples),
                  samples[0].dt)


class CodecAutopilot:
    """The flight stack behind the link's encode and decode of every frame and reply."""

    def __init__(self, stack: FlightStack, home: Home) -> None:
        self.stack = stack
        self.plant_framer, self.autopilot_framer = Framer(1, 1), Framer(1, 1)
        self.encoder = codec.FrameEncoder(self.plant_framer, home)
        self.frames = codec.FrameAssembler()

    def exchange(self, frame: SensorFrame) -> ActuatorCommand:
        from mavlink_link.wire import parse_datagram

        imu = None
        for msg in parse_datagram(b"".join(self.encoder.encode(frame)))[0]:
            imu = self.frames.add(msg) or imu
        assert imu is not None  # every frame has its HIL_SENSOR
        result = self.stack.step(self.frames.frame(imu))
        reply = self.autopilot_framer.frame(codec.HIL_ACTUATOR_CONTROLS,
                                            codec.encode_actuators(result.command))
        ((msg,), _) = parse_datagram(reply)
        return codec.decode_actuators(msg.payload)


def _in_process(scenario: Scenario, duration: float,
                port: Callable[[FlightStack], AutopilotPort]) -> Sample:
    plant = build_plant(scenario)
    stack = build_stack(load_setup(scenario, estimator=ESTIMATOR))
    stats = simulate(plant, port(stack), duration)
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
    """(sensor datagram, actuator reply) sizes of one step of the pair, in bytes: HIL_SENSOR
    and ODOMETRY (the truth estimator asks for it) one way, HIL_ACTUATOR_CONTROLS back."""
    plant = build_plant(scenario)
    framer = Framer(1, 1)
    sent = len(b"".join(codec.FrameEncoder(framer, scenario.home).encode(plant.sense(0))))
    reply = len(framer.frame(codec.HIL_ACTUATOR_CONTROLS, codec.encode_actuators(
        ActuatorCommand(0, (0.5,) * 4, True))))
    return sent, reply


def run_floor(steps: int, sizes: tuple[int, int], dt: float,
              cpus: tuple[int | None, int | None]) -> Sample:
    """Two bare processes trading one datagram each way per step, blocking receive: this one
    on ``cpus[0]`` and its peer on ``cpus[1]``, as the pair's plant and autopilot run."""
    import socket

    mine, theirs = cpus
    peer = subprocess.Popen([sys.executable, "-c", FLOOR_PEER, str(sizes[1])],
                            stdout=subprocess.PIPE, text=True, preexec_fn=None if theirs is None
                            else lambda: os.sched_setaffinity(0, {theirs}))
    allowed = os.sched_getaffinity(0)
    if mine is not None:
        os.sched_setaffinity(0, {mine})
    try:
        assert peer.stdout is not None  # started with stdout=PIPE
        port = int(peer.stdout.readline())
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
        os.sched_setaffinity(0, allowed)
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
            f"{platform.python_version()}, load average {os.getloadavg()[0]:.2f}, "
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


def _median(values: list[float]) -> float:
    return statistics.median(values)


@guarded("benchmark")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    p.add_argument("--long", action="store_true",
                   help="also fly one hour of simulated time and print the RSS at start and end")
    p.add_argument("--skip", default="", help="comma-separated modes to leave out: "
                   "in-process, codec, scale, floor, sweep, dask")
    p.add_argument("--load", type=int, default=0, metavar="N",
                   help="a loaded machine: N busy processes spin throughout (default 0)")
    p.add_argument("--no-pin", action="store_true", help="run the floor's and the pair's "
                   "processes where the scheduler puts them (default: one per CPU)")
    p.add_argument("--write", action="store_true", help=f"also write the output to "
                   f"{LATEST.relative_to(ROOT)} and into {SPEED_DOC.relative_to(ROOT)}'s "
                   "benchmark block (what tests/unit/test_speed_tables.py holds the docs to)")
    p.add_argument("--only", default="", help="comma-separated standalone sections to run "
                   "alone: sweep, batch, dask, startup (the start-up lines alone)")
    p.add_argument("--dask-runs", type=int, default=4, metavar="N",
                   help="runs per paper-table variant in the dask section (default 4)")
    args = p.parse_args(argv)
    compile_bytecode()
    build_if_missing("benchmark")  # the kernels ahead of time, as a first `sitl run` builds them
    if args.only:
        return _standalone(set(args.only.split(",")), args)
    global PIN
    PIN = not args.no_pin
    if args.runs < 1 or not args.duration > 0 or not 0 <= args.load <= 64:
        print("benchmark: --runs must be >= 1, --duration > 0 and --load in 0..64",
              file=sys.stderr)
        return 2
    if not args.write:
        with spinning(args.load):
            return _run(args)
    tee = Tee(sys.stdout)
    with spinning(args.load), contextlib.redirect_stdout(tee):
        print("command: python scripts/benchmark.py "
              + " ".join(argv if argv is not None else sys.argv[1:]))
        code = _run(args)
    write_output(tee.text())
    return code


# --- the committed output: docs/benchmark/latest.txt and docs/speed.md's block --------------

LATEST = ROOT / "docs" / "benchmark" / "latest.txt"
SPEED_DOC = ROOT / "docs" / "speed.md"
BEGIN, END = "<!-- benchmark: begin -->", "<!-- benchmark: end -->"


class Tee(io.StringIO):
    """Standard output that is also kept (``--write``)."""

    def __init__(self, out: TextIO) -> None:
        super().__init__()
        self.out = out

    def write(self, text: str) -> int:
        self.out.write(text)
        return super().write(text)

    def flush(self) -> None:
        self.out.flush()

    def text(self) -> str:
        return self.getvalue()


def speed_block(output: str) -> str:
    """docs/speed.md's benchmark block for a run's output: the output as it was printed."""
    return f"{BEGIN}\n\n```text\n{output.rstrip()}\n```\n\n{END}"


def documented_block(doc: Path = SPEED_DOC) -> str:
    """The benchmark block as docs/speed.md has it."""
    text = doc.read_text()
    return text[text.index(BEGIN):text.index(END) + len(END)]


def write_output(output: str) -> None:
    """The run's output into LATEST, and into docs/speed.md's block, as printed."""
    LATEST.parent.mkdir(parents=True, exist_ok=True)
    LATEST.write_text(output)
    text = SPEED_DOC.read_text()
    start, end = text.index(BEGIN), text.index(END) + len(END)
    SPEED_DOC.write_text(text[:start] + speed_block(output) + text[end:])
    print(f"benchmark: wrote {LATEST.relative_to(ROOT)} and {SPEED_DOC.relative_to(ROOT)}'s "
          "block", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    skip = set(filter(None, args.skip.split(",")))
    scenario = load_scenario(args.scenario)
    dt = 1.0 / scenario.physics_rate_hz
    steps = int(round(args.duration / dt)) + 1
    sizes = datagram_sizes(scenario)
    pair_runs: list[PairRun] = []

    def pair(extra: list[str] | None = None) -> Sample:
        run = run_pair(scenario.path, args.duration, extra)
        if extra is None:
            pair_runs.append(run)
        return run.sample

    modes: list[tuple[str, Callable[[], Sample]]] = [
        ("Floor: two bare processes, one datagram each way per step", lambda: run_floor(
            steps, sizes, dt, two_cpus())),
        ("Pair: plant + autopilot processes, UDP lockstep, 1 kHz", pair),
        ("Pair, sensors 250 Hz (physics 1 kHz, actuators held)", lambda: pair(
            ["--sensor-rate", "250"])),
    ]
    one_cpu = two_cpus()[0]
    if one_cpu is not None:  # for comparison: where an unpinned floor sometimes lands
        modes.insert(1, ("Floor, both processes on one CPU (not the reference)", lambda: run_floor(
            steps, sizes, dt, (one_cpu, one_cpu))))
    if "in-process" not in skip:
        modes.append(("In-process: plant model + flight stack", lambda: run_in_process(
            scenario, args.duration)))
    if "codec" not in skip:
        modes.append(("In-process + link codec, no sockets", lambda: run_in_process_codec(
            scenario, args.duration)))
    print(f"benchmark: {scenario.name}, {args.duration:g} s at {scenario.physics_rate_hz:g} Hz, "
          f"{args.runs} runs per mode; datagrams {sizes[0]} B out, {sizes[1]} B back"
          + (f"; loaded: {args.load} busy processes" if args.load else "")
          + ("; not pinned" if args.no_pin else "; floor and pair pinned one process per CPU")
          + f"\nmachine: {machine()}", flush=True)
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
    print_startup(pair_runs)
    print_jit_startup(scenario.path, args.runs)
    if "scale" not in skip:
        print("\n| pairs at once | aggregate steps/s | per pair |\n|---:|---:|---:|")
        for count in (1, 2, 4):
            sample = run_pairs(scenario.path, args.duration, count)
            print(f"| {count} | {sample.steps_per_second:,.0f} | "
                  f"{sample.steps_per_second / count:,.0f} |", flush=True)
    if args.long:
        hour = run_pair(scenario.path, 3600.0, rss_every=1.0)
        (plant_rss, autopilot_rss) = hour.rss_mib
        print(f"\none hour simulated: {hour.sample.real_time_factor:.1f}x real time; RSS a second "
              "after the first step -> half-way -> end: plant "
              f"{' -> '.join(f'{m:.1f}' for m in plant_rss)} MiB, autopilot "
              f"{' -> '.join(f'{m:.1f}' for m in autopilot_rss)} MiB")
    print(f"\n{scenario.name}, {args.duration:g} s simulated per run, median of {args.runs}; "
          f"{machine()}.")
    in_process_section(scenario.path, args.runs, args.duration)
    if "floor" not in skip:
        floor_section(scenario.path, args.runs, args.duration)
    _standalone({"sweep", "batch", "dask"} - skip, args)
    return 0


# --- in-process section: the loop with and without the JIT, and the cost of start-up --------

IN_PROCESS_PROBE = """
import json, sys, time
started = time.perf_counter()
import sitl_common.aot as aot
import sitl_common.jit as jit
if jit.ENABLED and not aot.built():  # built() is False with SITL_AOT=0
    import numba  # what the first kernel call imports (sitl_common/jit.py), timed here
numba_import = time.perf_counter() - started
from autopilot.build import build_stack, load_setup
from plant.build import build_plant
from sitl_common.scenario import load_scenario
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
print(json.dumps({"kernels": jit.compiled_by(), "numba": "numba" in sys.modules,
                  "numba_import": numba_import, "imported": imported,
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

    def probe(jit: str, cache: str | None = None, aot: str = "1") -> dict[str, Any]:
        env = dict(os.environ, SITL_JIT=jit, SITL_AOT=aot)
        if cache is not None:
            env["NUMBA_CACHE_DIR"] = cache
        started = time.time()
        done = subprocess.run([sys.executable, "-c", IN_PROCESS_PROBE, str(scenario),
                               repr(duration)], cwd=ROOT, env=env, capture_output=True,
                              text=True, check=True)
        result: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
        result["to_first_step"] = result["first_step_at"] - started  # the interpreter's start too
        return result

    probe("1")  # the kernels compiled and cached, if they are not yet
    print(f"\nin-process loop: {scenario.name}, {duration:g} s simulated per run, median of "
          f"{runs} processes\nmachine: {machine()}", flush=True)
    print("| kernels | real time (median) | range | us/step | start to first step | numba "
          "import | building plant, stack and loop |\n|---|---:|---:|---:|---:|---:|---:|")
    for jit, aot in (("1", "1"), ("1", "0"), ("0", "1")):
        results = [probe(jit, aot=aot) for _ in range(runs)]
        rtf = [r["steps"] * r["dt"] / r["wall"] for r in results]
        med = statistics.median
        said = "; ".join(sorted({r["kernels"] for r in results}))
        imported = (f"{med(r['numba_import'] for r in results):.2f} s"
                    if all(r["numba"] for r in results) else
                    "not imported" if not any(r["numba"] for r in results) else "some runs")
        switches = "SITL_JIT=1" + (", SITL_AOT=0" if aot == "0" else "") if jit == "1" else ""
        print(f"| {said}{f' ({switches})' if switches else ''} | "
              f"{med(rtf):.1f}x | {min(rtf):.1f}x-{max(rtf):.1f}x | "
              f"{1e6 * med(r['wall'] / r['steps'] for r in results):.1f} | "
              f"{med(r['to_first_step'] for r in results):.2f} s | {imported} | "
              f"{med(r['built'] - r['imported'] for r in results) * 1e3:.0f} ms |", flush=True)
    with tempfile.TemporaryDirectory(prefix="kernel-cache-") as empty:
        fresh = probe("1", cache=empty)  # the module is built for another cache: the JIT
    print(f"first-ever compile (empty kernel cache): building plant, stack and loop takes "
          f"{fresh['built'] - fresh['imported']:.2f} s, process start to first step "
          f"{fresh['to_first_step']:.2f} s", flush=True)
    with tempfile.TemporaryDirectory(prefix="kernel-cache-") as empty:
        started = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "sitl.cli", "kernels"], cwd=ROOT,
                              env=dict(os.environ, NUMBA_CACHE_DIR=empty), capture_output=True,
                              text=True)
        build = time.perf_counter() - started
    print("first-ever ahead-of-time build (`sitl kernels` with an empty kernel cache: the "
          "JIT's compile, the exercise flights and numba.pycc's): "
          + (f"{build:.1f} s" if done.returncode == 0 else
             f"failed ({done.stderr.strip().splitlines()[-1:]})"), flush=True)


# --- the compiled floor: the flight's kernels back to back, and the in-process loop beside it -

FLOOR_PROBE = """
import json, sys, time
from autopilot.build import build_stack, load_setup
from plant.build import build_plant
from sitl.floor import fly_floor
from sitl.simulate import InProcessAutopilot, Simulation
from sitl_common.scenario import load_scenario
scenario, duration, runs = load_scenario(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])

def loop(wire_rounding, segments=True):
    plant = build_plant(scenario)
    stack = build_stack(load_setup(scenario, estimator="truth"))
    sim = Simulation(plant, InProcessAutopilot(stack, wire_rounding=wire_rounding,
                                               segments=segments))
    sim.step()  # the first step: the loop's start-up (SimulationStats.first_step_wall)
    started = time.process_time()
    sim.run(duration)
    return (time.process_time() - started) / (sim.k - 1)

def floor():
    steps, cpu, _ = fly_floor(scenario, duration, warm=False)
    return cpu / steps

fly_floor(scenario, 0.01)  # the driver compiled or loaded
loop(False)
rows = []
for _ in range(runs):  # interleaved, so that a change of the machine's load touches all alike
    rows.append({"floor": floor(), "loop": loop(False), "wire": loop(True),
                 "python": loop(False, segments=False)})
print(json.dumps(rows))
"""


BREAKDOWN_PROBE = """
import json, sys, time, timeit
from autopilot.build import build_stack, load_setup
from mavlink_link.codec import as_received, command_as_received
from plant.build import build_plant
from sitl.simulate import InProcessAutopilot, Simulation
from sitl_common.scenario import load_scenario
scenario = load_scenario(sys.argv[1])
plant = build_plant(scenario)
stack = build_stack(load_setup(scenario, estimator="truth"))
sim = Simulation(plant, InProcessAutopilot(stack, wire_rounding=False))
sim.run(3.0)  # in the air, on the spiral
frame, command, t = plant.sense(sim.k), sim.last_command, sim.k * plant.dt_usec * 1e-6
frame = frame._replace(gps=None)  # a step without a GPS fix (99 in 100 at 10 Hz)
state = stack.estimator.update(frame)
commander, controller = stack.commander, stack.controller
setpoint = commander.setpoints.setpoint()
s0 = plant.body.s

def advance():
    plant.body.s = s0
    plant.advance()

def settle():
    stack._unsettled = ((0.5,) * 4, True, 1000)
    stack.settle()

parts = {
    "plant: sense (IMU, GPS, truth samples)": lambda: plant.sense(sim.k),
    "plant: apply (rotor speeds, a kernel)": lambda: plant.apply(command),
    "plant: advance (the physics step, a kernel)": advance,
    "wire rounding of frame and command": lambda: (as_received(frame),
                                                   command_as_received(command)),
    "estimator: truth (Euler angles)": lambda: stack.estimator.update(frame),
    "commander: update (navigator, detectors, fence)": lambda: commander.update(t, state),
    "trajectory: sample (the spline, a kernel)": lambda: stack.trajectory.sample(t),
    "controller: update (the HSMO tick, a kernel)": lambda: controller.update(t, state,
                                                                            setpoint),
    "flight stack: settle (throttle, battery)": settle,
}
print(json.dumps({name: min(timeit.repeat(part, timer=time.process_time, number=20000,
                                           repeat=5)) / 20000
                  for name, part in parts.items()}))
"""


def breakdown(scenario: Path) -> None:
    """Where a step of the in-process loop goes: each part of it called alone, 20,000 times on
    one step's data in the air without a GPS fix (the best of 5), in CPU us per call. An
    approximation (hot caches, one state), for finding the glue's cost."""
    import json

    done = subprocess.run([sys.executable, "-c", BREAKDOWN_PROBE, str(scenario)], cwd=ROOT,
                          capture_output=True, text=True, check=True)
    parts: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    print("| part of an in-process step (alone, best of 5) | CPU us/call |\n|---|---:|")
    for name, seconds in parts.items():
        print(f"| {name} | {seconds * 1e6:.2f} |")
    print(f"| sum | {sum(parts.values()) * 1e6:.2f} |", flush=True)


def floor_section(scenario: Path, runs: int, duration: float) -> None:
    """The compiled floor (:mod:`sitl.floor`: the flight's kernels, the setpoint's spline, the
    Euler angles, the controller's tick, the rotor speeds and the physics step, called back to
    back by one compiled loop, no Python between them) and the in-process loop beside it in one
    process, interleaved, ``runs`` times, each as CPU seconds per step (the process's own CPU
    time, so that on a loaded machine a run preempted more often than another is not charged
    for it; the steps alone, not the building of plant and stack): the in-process loop as the
    benchmark's in-process mode flies it (no wire rounding, no logs) and as ``sitl run
    --in-process`` does (rounded as the link rounds, no logs), both with their quiet steps in
    compiled segments (:mod:`sitl.segments`, the default), and the first with every step in
    Python; the share of the floor each reaches (issue 24's target: 0.5)."""
    import json

    done = subprocess.run([sys.executable, "-c", FLOOR_PROBE, str(scenario), repr(duration),
                           str(runs)], cwd=ROOT, capture_output=True, text=True, check=True)
    rows: list[dict[str, float]] = json.loads(done.stdout.strip().splitlines()[-1])
    floor = statistics.median(r["floor"] for r in rows)
    dt = 1.0 / load_scenario(scenario).physics_rate_hz
    print(f"\ncompiled floor: {scenario.name}, {duration:g} s simulated per run, median of {runs}"
          f", one process, interleaved, CPU time per step\nmachine: {machine()}\n"
          "| loop | CPU us/step (median) | range | simulated s per CPU s | of floor |\n"
          "|---|---:|---:|---:|---:|", flush=True)
    for key, title in (("floor", "compiled floor: the flight's kernels back to back"),
                       ("loop", "in-process loop (truth estimator, no logs)"),
                       ("wire", "in-process loop, wire rounding (`sitl run --in-process`)"),
                       ("python", "in-process loop, every step in Python (no compiled "
                        "segments)")):
        values = [r[key] for r in rows]
        med = statistics.median(values)
        print(f"| {title} | {med * 1e6:.2f} | {min(values) * 1e6:.2f}-{max(values) * 1e6:.2f} | "
              f"{dt / med:.0f} | {floor / med:.0%} |", flush=True)
    print()
    breakdown(scenario)


# --- standalone sections: a sweep's flight against the bare loop, and Dask's scaling --------

PAPER_TABLE = ROOT / "missions" / "sweeps" / "paper_table.toml"


def _standalone(sections: set[str], args: argparse.Namespace) -> int:
    """The sections run by name (``--only``, or after the others)."""
    unknown = sections - {"sweep", "batch", "dask", "startup"}
    if unknown:
        print(f"benchmark: unknown section(s) {', '.join(sorted(unknown))} (sweep, batch, "
              "dask, startup)", file=sys.stderr)
        return 2
    if "startup" in sections:  # only with --only: the full run prints it after the pair's rows
        startup_section(args)
    if "sweep" in sections:
        sweep_section(args.runs)
    if "batch" in sections:
        batch_section(args.runs)
    if "dask" in sections:
        dask_section(args.dask_runs)
    return 0


def startup_section(args: argparse.Namespace) -> None:
    """The start-up lines alone (``--only startup``): ``--runs`` pairs flying ``--duration``
    seconds, measured as in the full run (:func:`run_pair`, :func:`print_startup`)."""
    scenario = load_scenario(args.scenario)
    print(f"start-up: {scenario.name}, {args.runs} pairs of {args.duration:g} s"
          f"\nmachine: {machine()}", flush=True)
    print_startup([run_pair(scenario.path, args.duration) for _ in range(args.runs)])
    print_jit_startup(scenario.path, args.runs)


def _cpu_seconds(run: Callable[[], object]) -> float:
    started = time.process_time()
    run()
    return time.process_time() - started


def sweep_section(runs: int) -> None:
    """CPU seconds of one paper-table flight four ways, in this process, alternated, medians of
    ``runs``: the bare in-process loop (``fly_in_process`` with no logs: building the plant and
    the stack, flying), a sweep's flight alone (``fly_job``: the same, its logs kept in memory,
    the metrics and the claims), the mean flight of a sweep's batch of the variant's first runs
    (``fly_batch``: the set-up shared, as ``sitl sweep`` flies them), and the same flight as
    sweeps flew it before (CSV logs written, read back and joined, then the metrics). The
    target: a sweep's flight within 1.3x of the bare loop."""
    from sitl import sweep as sweeps
    from sitl.report.metrics import compute_metrics
    from sitl.report.timeseries import merge_logs
    from sitl.simulate import fly_in_process

    job = sweeps.jobs(sweeps.load_sweep(PAPER_TABLE))[0]
    v = job.variant

    def fly(out_dir: Path | None) -> None:
        scenario = sweeps._perturbed_scenario(load_scenario(job.scenario), job)
        fly_in_process(scenario, out_dir, v.controller, v.gains, job.duration,
                       estimator=v.estimator, sensors=v.sensors, wind=v.wind,
                       adjust=lambda s: sweeps._perturbed_setup(s, job))

    def csv_flight() -> None:
        with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
            folder = Path(tmp)
            fly(folder)
            compute_metrics(merge_logs(folder / "plant.csv", folder / "autopilot.csv",
                                       folder / "timeseries.csv"))

    batch = [j for j in sweeps.jobs(sweeps.load_sweep(PAPER_TABLE)) if j.variant == v][
        :sweeps.BATCH_RUNS]

    def batch_flight() -> None:
        sweeps.fly_batch(batch)

    ways: dict[str, Callable[[], object]] = {
        "bare in-process loop (no logs)": lambda: fly(None),
        "sweep flight (sitl.sweep.fly_job: logs in memory, metrics, claims)":
            lambda: sweeps.fly_job(job),
        f"a flight of a sweep's batch (fly_batch of this variant's first {len(batch)} runs, "
        "per flight)": batch_flight,
        "the same flight with CSV logs written and read back for the metrics": csv_flight,
    }
    sweeps.fly_job(job)  # the kernels loaded, the files read once
    cpu: dict[str, list[float]] = {title: [] for title in ways}
    for _ in range(runs):
        for title, run in ways.items():
            cpu[title].append(_cpu_seconds(run) / (len(batch) if run is batch_flight else 1))
    bare = _median(cpu[next(iter(ways))])
    print(f"\nsweep flight: {job.key} of {PAPER_TABLE.name} ({v.controller}, 30 s at 1 kHz), "
          f"CPU seconds in this process, median of {runs}, alternated\nmachine: {machine()}")
    print("| flight | CPU s (median) | range | of the bare loop |\n|---|---:|---:|---:|")
    for title, values in cpu.items():
        print(f"| {title} | {_median(values):.3f} | {min(values):.3f}-{max(values):.3f} | "
              f"{_median(values) / bare:.2f}x |", flush=True)


BATCH_SIZES = (1, 10, 100)


def batch_section(runs: int) -> None:
    """Simulated seconds per CPU second (this process's) of N = 1, 10 and 100 runs of the paper
    table's first variant (its perturbations drawn as the table draws them, 30 s each) flown
    as one batch (``sitl.sweep.fly_batch``: the scenario read and the autopilot's setup loaded
    once) and one by one (``fly_job`` each: both read per run), medians of ``runs``, the two
    alternated. Each row's flights are the same, bit for bit (tests/flight/test_sweep.py)."""
    from sitl import sweep as sweeps

    plan = replace(sweeps.load_sweep(PAPER_TABLE), runs=max(BATCH_SIZES))
    first = plan.variants[0]
    todo = [j for j in sweeps.jobs(plan) if j.variant == first]
    simulated = todo[0].duration or load_scenario(todo[0].scenario).duration
    sweeps.fly_batch(todo[:2])  # the kernels loaded, the files read once
    print(f"\nbatched ensembles: runs of {first.label} ({first.controller}, {simulated:g} s at "
          f"1 kHz each) from {PAPER_TABLE.name}, CPU seconds in this process, median of {runs}"
          f", alternated\nmachine: {machine()}\n"
          "| runs N | batch CPU s | simulated s per CPU s, batch | one by one CPU s | "
          "simulated s per CPU s, one by one | batch over one by one |\n"
          "|---:|---:|---:|---:|---:|---:|", flush=True)
    for n in BATCH_SIZES:
        jobs = todo[:n]

        def as_batch(jobs: list[sweeps.Job] = jobs) -> object:
            return sweeps.fly_batch(jobs)

        def one_by_one(jobs: list[sweeps.Job] = jobs) -> object:
            return [sweeps.fly_job(j) for j in jobs]

        batch: list[float] = []
        alone: list[float] = []
        for _ in range(runs if n < 100 else max(1, runs // 2)):
            batch.append(_cpu_seconds(as_batch))
            alone.append(_cpu_seconds(one_by_one))
        b, a = _median(batch), _median(alone)
        print(f"| {n} | {b:.3f} | {n * simulated / b:.0f} | {a:.3f} | {n * simulated / a:.0f} "
              f"| {a / b:.2f}x |", flush=True)


def _warm_worker() -> None:
    """A worker's start-up before the clock runs: imports and the kernels loaded."""
    from sitl import sweep as sweeps

    job = sweeps.jobs(sweeps.load_sweep(PAPER_TABLE))[0]
    sweeps.fly_job(replace(job, duration=0.1))


def dask_section(runs_per_variant: int) -> None:
    """The paper table's variants, ``runs_per_variant`` runs each, through ``sitl sweep
    --cluster``'s path (``sitl.sweep._execute`` given a scheduler's address) on a local Dask
    cluster of 1 and then 2 worker processes of one thread each, the workers warmed up first
    (start-up is not the table's); wall seconds, the rows of both equal, the scaling
    efficiency T1 / (2 T2), and 10,000 runs on 64 cores at the 1-worker cost per flight and
    that efficiency."""
    import logging

    from distributed import Client, LocalCluster

    from sitl import sweep as sweeps

    plan = replace(sweeps.load_sweep(PAPER_TABLE), runs=runs_per_variant)
    todo = sweeps.jobs(plan)
    wall: dict[int, float] = {}
    cpu: dict[int, float] = {}  # the workers' CPU seconds over the table
    rows: dict[int, dict[str, object]] = {}
    load = os.getloadavg()[0]
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None, host="127.0.0.1",
                          silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            client.run(_warm_worker)
            before = client.run(time.process_time)
            started = time.perf_counter()
            done = list(sweeps._execute(todo, workers, cluster.scheduler_address))
            wall[workers] = time.perf_counter() - started
            after = client.run(time.process_time)
            cpu[workers] = sum(after[w] - before[w] for w in after)
        rows[workers] = {r["key"]: {k: r[k] for k in ("metrics", "claims", "error")}
                         for r in done}
    efficiency = wall[1] / (2 * wall[2])
    per_flight = cpu[1] / len(todo)
    print(f"\ndask: {len(todo)} flights ({len(plan.variants)} paper-table variants x "
          f"{runs_per_variant} runs) on a LocalCluster, processes of 1 thread, workers warmed "
          f"up; load average {load:.2f} before\nmachine: {machine()}")
    print("| workers | wall s | flights/s | workers' CPU s | CPU s a flight | CPU share a worker "
          "got |\n|---:|---:|---:|---:|---:|---:|")
    for workers, seconds in wall.items():
        print(f"| {workers} | {seconds:.1f} | {len(todo) / seconds:.2f} | {cpu[workers]:.1f} | "
              f"{cpu[workers] / len(todo):.3f} | {cpu[workers] / (workers * seconds):.0%} |")
    minutes = 10_000 * per_flight / 64 / 60
    print(f"scaling efficiency T1 / (2 T2) = {efficiency:.2f} (a loaded machine: a worker gets "
          f"the CPU share above); CPU a flight, 1 worker over 2: {cpu[1] / cpu[2]:.2f} (what "
          f"the second worker's traffic costs, whatever the load); the rows of 1 and 2 workers "
          f"{'equal' if rows[1] == rows[2] else 'DIFFER'}; 10,000 runs on 64 cores at "
          f"{per_flight:.3f} CPU s a flight: {minutes:.1f} min at full efficiency, "
          f"{minutes / min(efficiency, 1.0):.1f} min at this one", flush=True)

if __name__ == "__main__":
    sys.exit(main())
