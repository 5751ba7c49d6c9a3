"""The simulation loop: one plant, one autopilot, stepped in lockstep (DESIGN.md, "The loop").

Every flight runs this loop, and the plant's clock drives it. In one process the autopilot is
the flight stack itself (:class:`sitl.simulate.InProcessAutopilot`); in the plant process it is
the far end of the MAVLink simulator link (:class:`mavlink_link.lockstep.RemoteAutopilot`), and
the autopilot process answers with the same flight stack. Per step k (t = k dt)::

    frame = plant.sense(k)              # sensors (and truth) at t
    command = autopilot.exchange(frame) # the autopilot's answer for step k
    plant.apply(command)                # rotors over [t, t + dt]
    log.append(plant.log_row())         # the truth at t
    plant.advance()                     # RK4 to t + dt

With a sensor rate below the physics rate (``sensor_every`` = N > 1) only every N-th step is
sensed and exchanged; the steps between are ``plant.hold(k)`` and fly the last answer (the
actuators are held between exchanges, as a simulator's are between two sensor messages).

Injected stalls (``stalls``: (start, duration) pairs in simulated seconds, :class:`Stalls`)
withhold the frames of every sensor step in [start, start + duration): those steps are held too,
so the plant flies the last answer through the stall and the autopilot's next frame comes a
gap later, exactly as in a free-run flight whose autopilot was starved of CPU (DESIGN.md, "The
flight stack", for what the stack does with the gap).

This module imports nothing of the autopilot: the plant process runs it with a port.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from plant.model import PlantModel
from sitl_common.logs import CsvLog
from sitl_common.samples import ActuatorCommand, SensorFrame
from sitl_common.stopping import Stopped, StopRequest


class AutopilotPort(Protocol):
    """The autopilot as the loop sees it: one step's sensor frame in, its command out.

    A port may also fly steps ahead itself, ``fly_ahead(sim, limit) -> int`` (None: it has
    none to fly; read once the loop is built and ``prepare_loop(sim)`` has run): at most
    ``limit`` whole steps from ``sim.k`` (each advanced), exactly as :meth:`Simulation.step`
    would fly them, returning how many it flew (0: none, the loop flies the next). The
    in-process autopilot does so in compiled code (:mod:`sitl.segments`), which it loads
    when the loop is built (``prepare_loop(sim)``, optional too)."""

    def exchange(self, frame: SensorFrame) -> ActuatorCommand: ...


FlyAhead = Callable[["Simulation", int], int]


@dataclass
class SimulationStats:
    steps: int = 0
    wall_time: float = 0.0  # s spent in the loop
    stopped_by: int | None = None  # the signal that ended the flight early, if one did
    first_step_wall: float = 0.0  # s of it the first step took (the autopilot's first answer)

    def real_time_factor(self, dt_usec: int) -> float:
        """Simulated over wall time of the steps after the first: the loop's own rate. The first
        step waits for the autopilot's first answer, which comes after its warm-up (compiling
        or loading kernels, :meth:`autopilot.runner.Autopilot._warm_up`): start-up, not loop."""
        steps = max(self.steps - 1, 0)
        return steps * dt_usec * 1e-6 / max(self.wall_time - self.first_step_wall, 1e-9)


class Stalls:
    """Injected stalls as step ranges: (start, duration) pairs [s, simulated] on a loop of
    ``dt_usec`` steps; step k is stalled when start <= k dt < start + duration."""

    def __init__(self, stalls: Sequence[tuple[float, float]], dt_usec: int) -> None:
        self.ranges = [(math.ceil(round(start * 1e6, 3) / dt_usec),
                        math.ceil(round((start + duration) * 1e6, 3) / dt_usec))
                       for start, duration in stalls]

    def __contains__(self, k: int) -> bool:
        return any(first <= k < end for first, end in self.ranges)


MAX_STALL_S = 60.0  # the longest stall the plant's --inject-stall takes


def stall_option(text: str) -> tuple[float, float]:
    """An argparse ``type`` for ``--inject-stall T:D`` (simulated seconds: a stall of D > 0 from
    T >= 0): a bad value is argparse's usage error naming the option, exit code 2."""
    start, sep, duration = text.partition(":")
    try:
        t, d = float(start), float(duration)
    except ValueError:
        t = d = math.nan
    if not (sep and math.isfinite(t) and math.isfinite(d) and t >= 0.0
            and 0.0 < d <= MAX_STALL_S):
        raise argparse.ArgumentTypeError(
            f"expected T:D, a stall of D seconds (0 < D <= {MAX_STALL_S:g}) from T >= 0 "
            f"seconds of simulated time, got {text!r}")
    return t, d


class Simulation:
    """The loop, one step at a time (tests and tools that act between steps use this;
    :func:`simulate` runs it to the end). ``stalls``: (start, duration) pairs [s, simulated]
    in which no frame is exchanged (the module docstring)."""

    def __init__(self, plant: PlantModel, autopilot: AutopilotPort,
                 log: CsvLog | None = None, sensor_every: int = 1,
                 stalls: Sequence[tuple[float, float]] = ()) -> None:
        self.plant = plant
        self.autopilot = autopilot
        self.log = log
        self.sensor_every = sensor_every  # physics steps per sensor step
        self.stalls = Stalls(stalls, plant.dt_usec) if stalls else None
        self.withheld = 0  # sensor steps a stall withheld
        self.k = 0  # the next step to fly
        self.last_command: ActuatorCommand | None = None
        plant.warm_up()  # the physics kernels loaded (or compiled) before the first step
        prepare = getattr(autopilot, "prepare_loop", None)
        if prepare is not None:  # what the port flies ahead with, loaded now too
            prepare(self)
        # read once prepared: a port with nothing to fly ahead costs the steps nothing
        self.fly_ahead: FlyAhead | None = getattr(autopilot, "fly_ahead", None)

    @property
    def time(self) -> float:
        """Simulated time of the next step [s]."""
        return self.k * self.plant.dt_usec * 1e-6

    def step(self, advance: bool = True) -> ActuatorCommand:
        """Fly step k: sense and exchange (a sensor step) or hold the last answer, apply, log,
        then (unless it is the last) integrate."""
        plant, k, command = self.plant, self.k, self.last_command
        if command is None or k % self.sensor_every == 0:
            if self.stalls is not None and command is not None and k in self.stalls:
                plant.hold(k)  # a stall: no frame, the last answer flown on
                self.withheld += 1
            else:
                command = self.autopilot.exchange(plant.sense(k))
        else:
            plant.hold(k)
        plant.apply(command)
        if self.log is not None:
            self.log.append(plant.log_row())
        if advance:
            plant.advance()
        self.k += 1
        self.last_command = command
        return command

    def run(self, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Fly ``seconds`` more (stopping early when ``until()`` becomes true; then True). Without
        ``until`` the port may fly steps ahead (:class:`AutopilotPort`)."""
        end = self.k + int(round(seconds * 1e6 / self.plant.dt_usec))
        while self.k < end:
            if until is None and self.fly_ahead is not None and self.fly_ahead(self, end - self.k):
                continue
            self.step()
            if until is not None and until():
                return True
        return until is None


def _ahead_limit(k: int, n_steps: int, every: int, progress: str | None) -> int:
    """How many steps from k a port may fly ahead: never the last (it is not advanced), nor
    one a progress line follows."""
    if progress is None:
        return n_steps - k
    if k % every == 0:
        return 0
    return min(n_steps, (k // every + 1) * every) - k


def simulate(plant: PlantModel, autopilot: AutopilotPort, duration: float, *,
             log: CsvLog | None = None, progress: str | None = None,
             progress_every: float = 5.0, stop: StopRequest | None = None,
             sensor_every: int = 1,
             stalls: Sequence[tuple[float, float]] = ()) -> SimulationStats:
    """Fly ``duration`` simulated seconds: steps 0..n with n = duration / dt, every
    ``sensor_every``-th answered by ``autopilot``. ``progress`` is a prefix for a progress
    line on stderr every ``progress_every`` simulated seconds (None: quiet). A signal recorded
    by ``stop`` ends the flight after the step in hand (or the run of steps a port flies
    ahead, at most ``sitl.segments.MAX_STEPS``) (``stopped_by`` in the result; a port's
    waits may also raise :class:`Stopped`). ``stalls``: injected stalls (:class:`Simulation`)."""
    n_steps = int(round(duration * 1e6 / plant.dt_usec))
    every = max(1, int(round(progress_every * 1e6 / plant.dt_usec)))
    sim = Simulation(plant, autopilot, log, sensor_every, stalls)
    started = time.monotonic()
    first_step = 0.0
    stopped_by = None
    ahead = sim.fly_ahead
    try:
        while sim.k <= n_steps:
            k = sim.k
            if ahead is not None and k and ahead(sim, _ahead_limit(k, n_steps, every, progress)):
                if stop is not None and stop.signum is not None:
                    stopped_by = stop.signum
                    break
                continue
            sim.step(advance=k < n_steps)
            if k == 0:
                first_step = time.monotonic() - started
            if stop is not None and stop.signum is not None:
                stopped_by = stop.signum
                break
            if progress is not None and k and k % every == 0:
                t = k * plant.dt_usec * 1e-6
                wall = time.monotonic() - started
                print(f"{progress}: t = {t:6.1f} / {duration:.1f} s  ({t / wall:5.1f}x real "
                      "time)", file=sys.stderr, flush=True)
    except Stopped as exc:
        stopped_by = exc.signum
    return SimulationStats(sim.k, time.monotonic() - started, stopped_by, first_step)
