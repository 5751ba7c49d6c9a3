#!/usr/bin/env python
"""RotorPy's simulation loop beside this project's in-process loop, in one run on this machine.

What: simulated seconds per CPU second of (a) RotorPy 3.0's own ``rotorpy.simulate.simulate``
loop (its ``Multirotor`` with its Crazyflie parameters, its ``SE3Control``, its
``ThreeDCircularTraj``, 1 kHz, its default IMU, motion capture, null estimator, no wind, empty
world) and (b) this project's in-process loop flying the paper's experiment
(``missions/scenarios/zhao2020_sec4.toml``, the composite HSMO controller, the truth estimator,
no logs, no wire rounding: the benchmark's "in-process loop" row) with its compiled segments
(:mod:`sitl.segments`, the default) and without (``InProcessAutopilot(stack,
segments=False)``), each the median of ``--runs`` runs, interleaved so a change of the
machine's load touches all three alike. CPU time is the process's own, of the flying alone
(not imports, not building the vehicle, controller or stack): for RotorPy the whole
``simulate()`` call, which also keeps every step's state, command, IMU and mocap sample in
lists and stacks them into arrays at the end (its own logging, not optional).

The trajectory: the paper's spiral (x = sin 0.5t, y = cos 0.5t, z = 2 + 0.1t) has a linear
climb that none of RotorPy's trajectory classes expresses, so RotorPy flies its
``ThreeDCircularTraj`` with the spiral's circle (radius 1 m, 0.5 rad/s, at z = 2 m, no climb;
x = cos 0.5t, y = sin 0.5t), starting there at hover. Per step the cost of either does not
depend on the path flown.

Why: issue 24 quotes the in-process loop as 140-210x cheaper per CPU second than RotorPy 3.0 at
the same 1 kHz step; this is the command that reruns that check. RotorPy is not a dependency
of this project: it runs in its own Python (``--rotorpy-python``), one subprocess per run.

How to reproduce (RotorPy 3.0 installed into a separate venv, without torch)::

    python3 -m venv /work/rotorpy-venv && /work/rotorpy-venv/bin/pip install rotorpy==3.0.0
    nice -n 10 .venv/bin/python scripts/rotorpy_compare.py \\
        --rotorpy-python /work/rotorpy-venv/bin/python [--runs 5] [--duration 30]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from autopilot.build import build_stack, load_setup
from plant.build import build_plant
from sitl.simulate import InProcessAutopilot, Simulation
from sitl_common.errors import guarded
from sitl_common.scenario import Scenario, load_scenario

try:
    from benchmark import machine  # scripts/benchmark.py, beside this file
except ImportError:  # run from elsewhere: the platform alone
    import platform

    def machine() -> str:
        return f"{platform.processor() or platform.machine()}, {platform.platform(terse=True)}"

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "missions" / "scenarios" / "zhao2020_sec4.toml"

# One RotorPy flight in RotorPy's own Python: argv vehicle, duration; prints one JSON line.
ROTORPY_PROBE = """
import importlib, importlib.metadata, json, sys, time
import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.environments import Environment
from rotorpy.simulate import simulate
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
from rotorpy.vehicles.multirotor import Multirotor

vehicle, duration = sys.argv[1], float(sys.argv[2])
params = importlib.import_module(f"rotorpy.vehicles.{vehicle}_params").quad_params
trajectory = ThreeDCircularTraj(center=np.array([0.0, 0.0, 2.0]),
                                radius=np.array([1.0, 1.0, 0.0]),
                                freq=np.full(3, 0.5 / (2 * np.pi)))
hover = np.sqrt(params["mass"] * 9.81 / (params["num_rotors"] * params["k_eta"]))
start = {"x": trajectory.update(0.0)["x"], "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
         "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
env = Environment(vehicle=Multirotor(params, initial_state=start),
                  controller=SE3Control(params), trajectory=trajectory, sim_rate=1000)
started = time.process_time()
result = simulate(env.world, env.vehicle.initial_state, env.vehicle, env.controller,
                  env.trajectory, env.wind_profile, env.imu, env.mocap, env.estimator,
                  duration, 1.0 / env.sim_rate, env.safety_margin, use_mocap=False,
                  terminate=False)
cpu = time.process_time() - started
times, exit_status = result[0], result[8]
print(json.dumps({"cpu": cpu, "steps": len(times) - 1, "simulated": float(times[-1]),
                  "exit": exit_status.name, "version": importlib.metadata.version("rotorpy")}))
"""


class RotorPyMissing(Exception):
    """--rotorpy-python cannot run RotorPy."""


def rotorpy_flight(python: str, vehicle: str, duration: float) -> dict[str, float | str]:
    """One RotorPy flight in a fresh process of ``python``: its CPU seconds in ``simulate()``,
    steps, simulated seconds, exit status and RotorPy's version."""
    try:
        done = subprocess.run([python, "-c", ROTORPY_PROBE, vehicle, repr(duration)],
                              capture_output=True, text=True, check=False)
    except OSError as exc:
        raise RotorPyMissing(f"--rotorpy-python {python}: {exc.strerror or exc}") from exc
    if done.returncode != 0:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        raise RotorPyMissing(f"--rotorpy-python {python}: RotorPy did not run ({last})")
    result: dict[str, float | str] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def our_flight(scenario: Scenario, duration: float, segments: bool) -> tuple[float, int]:
    """One in-process flight of ``duration`` s (the truth estimator, no logs, no wire
    rounding): the CPU seconds of its steps after the first (the first is the loop's start-up,
    as the benchmark's compiled-floor section times it) and their number."""
    plant = build_plant(scenario)
    stack = build_stack(load_setup(scenario, estimator="truth"))
    sim = Simulation(plant, InProcessAutopilot(stack, wire_rounding=False, segments=segments))
    sim.step()
    started = time.process_time()
    sim.run(duration)
    return time.process_time() - started, sim.k - 1


def table(rows: list[tuple[str, list[float]]], dt: float) -> list[str]:
    """The Markdown rows: simulated s per CPU s (median, range), CPU us per step, and each
    loop's speed over RotorPy's (the first row)."""
    lines = ["| loop | simulated s per CPU s (median) | range | CPU us/step | x RotorPy |",
             "|---|---:|---:|---:|---:|"]
    reference = statistics.median(rows[0][1])
    for title, speeds in rows:
        median = statistics.median(speeds)
        lines.append(f"| {title} | {median:.2f} | {min(speeds):.2f}-{max(speeds):.2f} | "
                     f"{1e6 * dt / median:.1f} | {median / reference:.0f}x |")
    return lines


@guarded("rotorpy_compare")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rotorpy-python", metavar="PYTHON",
                   help="a Python with RotorPy 3.0 installed (its own venv, not this project's)")
    p.add_argument("--runs", type=int, default=5, help="runs of each loop (default 5)")
    p.add_argument("--duration", type=float, default=30.0,
                   help="simulated seconds per run (default 30, the paper's flight)")
    p.add_argument("--vehicle", choices=("crazyflie", "hummingbird"), default="crazyflie",
                   help="RotorPy's parameter set (default crazyflie, its examples' choice)")
    args = p.parse_args(argv)
    if args.rotorpy_python is None:
        print("rotorpy_compare: error: --rotorpy-python PYTHON is required (a Python with "
              "RotorPy 3.0 installed)", file=sys.stderr)
        return 2
    if args.runs < 1 or not 0 < args.duration <= 3600:
        print("rotorpy_compare: error: --runs must be >= 1 and --duration in (0, 3600] s",
              file=sys.stderr)
        return 2
    scenario = load_scenario(SCENARIO)
    dt = 1.0 / scenario.physics_rate_hz
    try:
        rotorpy_flight(args.rotorpy_python, args.vehicle, 0.01)  # RotorPy is there and runs
    except RotorPyMissing as exc:
        print(f"rotorpy_compare: error: {exc}", file=sys.stderr)
        return 2
    our_flight(scenario, 1.0, segments=True)  # the kernels loaded (or compiled) once
    rotorpy: list[float] = []
    with_segments: list[float] = []
    without: list[float] = []
    exits: set[str] = set()
    version = ""
    for i in range(args.runs):  # interleaved: a change of the machine's load touches all alike
        flight = rotorpy_flight(args.rotorpy_python, args.vehicle, args.duration)
        rotorpy.append(float(flight["simulated"]) / float(flight["cpu"]))
        exits.add(str(flight["exit"]))
        version = str(flight["version"])
        for speeds, segments in ((with_segments, True), (without, False)):
            cpu, steps = our_flight(scenario, args.duration, segments)
            speeds.append(steps * dt / cpu)
        print(f"  [run {i + 1}/{args.runs}] RotorPy {rotorpy[-1]:.2f}, ours {with_segments[-1]:.0f}"
              f" (segments) and {without[-1]:.0f} (without) simulated s per CPU s", flush=True)
    print(f"\nRotorPy {version} simulate() ({args.vehicle}, SE3Control, ThreeDCircularTraj: the "
          f"spiral's circle without its climb; ended: {', '.join(sorted(exits))}) against "
          f"{SCENARIO.name} in process (composite HSMO, truth estimator, no logs), "
          f"{args.duration:g} s at 1 kHz per run, median of {args.runs}, interleaved, CPU time "
          f"of the flying alone\nmachine: {machine()}")
    print("\n".join(table([(f"RotorPy {version} simulate()", rotorpy),
                           ("ours, in-process loop, compiled segments (default)", with_segments),
                           ("ours, in-process loop, every step in Python (segments=False)",
                            without)], dt)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
