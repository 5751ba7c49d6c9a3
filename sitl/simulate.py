"""The simulation loop: one plant, one autopilot, stepped in lockstep (DESIGN.md, "The loop").

Every flight runs this loop. In one process the autopilot is the flight stack itself
(:class:`InProcessAutopilot`); in the plant process it is the far end of the MAVLink simulator
link (:class:`mavlink_link.lockstep.RemoteAutopilot`), and the autopilot process answers with
the same flight stack. Per step k (t = k dt)::

    frame = plant.sense(k)              # sensors (and truth) at t
    command = autopilot.exchange(frame) # the autopilot's answer for step k
    plant.apply(command)                # rotors over [t, t + dt]
    log.append(plant.log_row())         # the truth at t
    plant.advance()                     # RK4 to t + dt

The in-process autopilot rounds what crosses the link as the wire does (float32 fields, integer
GPS units; :func:`mavlink_link.codec.as_received`), so both forms fly the same numbers: a test
holds the in-process logs of the paper experiment to the pair's, bit for bit.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import Protocol

from autopilot.flight_stack import FlightStack
from mavlink_link.codec import as_received, command_as_received
from plant.model import PlantModel
from sitl.common.logs import CsvLog
from sitl.common.samples import ActuatorCommand, SensorFrame


class AutopilotPort(Protocol):
    """The autopilot as the loop sees it: one step's sensor frame in, its command out."""

    def exchange(self, frame: SensorFrame) -> ActuatorCommand: ...


@dataclass
class SimulationStats:
    steps: int = 0
    wall_time: float = 0.0  # s spent in the loop

    def real_time_factor(self, dt_usec: int) -> float:
        return self.steps * dt_usec * 1e-6 / max(self.wall_time, 1e-9)


def simulate(plant: PlantModel, autopilot: AutopilotPort, duration: float, *,
             log: CsvLog | None = None, progress: str | None = None,
             progress_every: float = 5.0) -> SimulationStats:
    """Fly ``duration`` simulated seconds: steps 0..n with n = duration / dt, each answered by
    ``autopilot``. ``progress`` is a prefix for a progress line on stderr every
    ``progress_every`` simulated seconds (None: quiet)."""
    n_steps = int(round(duration * 1e6 / plant.dt_usec))
    every = max(1, int(round(progress_every * 1e6 / plant.dt_usec)))
    stats = SimulationStats()
    started = time.monotonic()
    for k in range(n_steps + 1):
        frame = plant.sense(k)
        plant.apply(autopilot.exchange(frame))
        if log is not None:
            log.append(plant.log_row())
        if k < n_steps:
            plant.advance()
        if progress is not None and k and k % every == 0:
            t = k * plant.dt_usec * 1e-6
            wall = time.monotonic() - started
            print(f"{progress}: t = {t:6.1f} / {duration:.1f} s  ({t / wall:5.1f}x real time)",
                  file=sys.stderr, flush=True)
    stats.steps = n_steps + 1
    stats.wall_time = time.monotonic() - started
    return stats


class InProcessAutopilot:
    """The flight stack called directly, in the same process as the plant.

    With ``wire_rounding`` (the default) the frame and the command are rounded exactly as the
    MAVLink link rounds them, so the flight equals the two-process pair's bit for bit.
    """

    def __init__(self, stack: FlightStack, log: CsvLog | None = None,
                 wire_rounding: bool = True) -> None:
        self.stack = stack
        self.log = log
        self.wire_rounding = wire_rounding

    def exchange(self, frame: SensorFrame) -> ActuatorCommand:
        if self.wire_rounding:
            frame = as_received(frame)
        result = self.stack.step(frame)
        if result is None:
            raise RuntimeError(
                f"the estimator has no state at t = {frame.time_usec} us (does the plant send "
                "what it needs, e.g. truth for the truth estimator?)")
        if self.log is not None and result.signals is not None:
            self.log.append((frame.time_usec * 1e-6, *result.signals))
        command = result.command
        return command_as_received(command) if self.wire_rounding else command
