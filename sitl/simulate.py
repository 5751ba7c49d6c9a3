"""Flights in one process: the plant model and the flight stack with no sockets between them.

:class:`InProcessAutopilot` is the autopilot port of the simulation loop
(:mod:`plant.loop`) that calls the flight stack directly. It rounds the frame and the command
exactly as the MAVLink link does (float32 fields, integer GPS units;
:func:`mavlink_link.codec.as_received`), so an in-process flight is the two-process pair's
flight bit for bit: ``tests/flight/test_in_process.py`` holds the paper experiment's logs to the
pair's.

:func:`fly_in_memory` flies the same flight with its logs kept in memory as columns
(:class:`sitl_common.logs.ColumnLog`: what the CSVs would hold, bit for bit), for a sweep,
which needs its flights' numbers and not their files.
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from autopilot.build import AutopilotSetup, build_stack, load_setup
from autopilot.control.gains import warn_theorem_conditions
from autopilot.flight_stack import FlightStack
from mavlink_link.codec import as_received, command_as_received
from plant.build import build_plant, sensor_every
from plant.loop import Simulation, SimulationStats, simulate
from plant.model import QuadrotorPlant
from sitl.segments import Segments
from sitl_common.logs import ColumnLog, CsvLog
from sitl_common.outcome import AUTOPILOT_OUTCOME, PLANT_OUTCOME, clear_outcomes, write_outcome
from sitl_common.samples import ActuatorCommand, SensorFrame
from sitl_common.scenario import Scenario, load_scenario

__all__ = ["InMemoryLogs", "InProcessAutopilot", "Simulation", "SimulationStats", "fly_in_memory",
           "fly_in_process", "simulate"]


class InProcessAutopilot:
    """The flight stack called directly, in the same process as the plant.

    With ``wire_rounding`` (the default) the frame and the command are rounded exactly as the
    MAVLink link rounds them, so the flight equals the two-process pair's bit for bit.
    """

    def __init__(self, stack: FlightStack, log: CsvLog | None = None,
                 wire_rounding: bool = True, segments: bool = True) -> None:
        self.stack = stack
        self.log = log
        self.wire_rounding = wire_rounding
        self.segments: Segments | None = None  # built by prepare_loop
        self._segments_tried = not segments  # False: prepare_loop may build them
        # the loop's fly_ahead (plant.loop.AutopilotPort): the segments', once prepared
        self.fly_ahead: Callable[[Simulation, int], int] | None = None

    def prepare_loop(self, sim: Simulation) -> None:
        """The loop is built: the flight's compiled segments (:mod:`sitl.segments`), if it has
        any, built and their kernel loaded (or compiled) now, before the first step; then
        :attr:`fly_ahead` flies them (None: every step is the loop's)."""
        if self._segments_tried:
            return
        self._segments_tried = True
        self.segments = Segments.of(sim.plant, self.stack, self.wire_rounding, sim.log,
                                    self.log)
        if self.segments is not None:
            self.segments.warm_up()
            self.fly_ahead = self.segments.fly

    def exchange(self, frame: SensorFrame) -> ActuatorCommand:
        if self.wire_rounding:
            frame = as_received(frame)
        result = self.stack.step(frame)
        if self.log is not None and result.signals is not None:
            self.log.append((frame.time_usec * 1e-6, *result.signals))
        command = result.command
        return command_as_received(command) if self.wire_rounding else command


@dataclass
class _Flight:
    """A flight built and not yet flown: what fly_in_process and fly_in_memory share."""

    scenario: Scenario
    plant: QuadrotorPlant
    stack: FlightStack
    sensor_every: int


def _build(scenario: Path | Scenario, controller: str | None, gains: Path | None,
           estimator: str | None, sensors: str | None, wind: Path | None, seed: int | None,
           vehicle: Path | None, send_truth: bool | None,
           adjust: Callable[[AutopilotSetup], AutopilotSetup] | None,
           setup: AutopilotSetup | None = None) -> _Flight:
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    plant = build_plant(sc, vehicle=vehicle, sensors=sensors, seed=seed, wind=wind,
                        send_truth=send_truth)
    if setup is None:
        setup = load_setup(sc, controller=controller, gains=gains, estimator=estimator,
                           sensors=sensors)
    warn_theorem_conditions(setup.gains_file, setup.gains)  # once per file and process
    stack = build_stack(adjust(setup) if adjust else setup)
    return _Flight(sc, plant, stack, sensor_every(sc, plant))


def fly_in_process(scenario: Path | Scenario, out_dir: Path | None,
                   controller: str | None = None, gains: Path | None = None,
                   duration: float | None = None, progress: str | None = None, *,
                   estimator: str | None = None, sensors: str | None = None,
                   wind: Path | None = None, seed: int | None = None,
                   vehicle: Path | None = None, send_truth: bool | None = None,
                   adjust: Callable[[AutopilotSetup], AutopilotSetup] | None = None,
                   ) -> SimulationStats:
    """One flight of a scenario in this process, writing the same ``plant.csv`` and
    ``autopilot.csv`` as the pair does (``out_dir`` None: no logs). The keyword options are
    the command line's (``sitl run --estimator --sensors --wind --seed``, the plant's
    ``--vehicle`` and ``--no-truth``); ``adjust`` may change the autopilot's setup before its
    stack is built (a sweep's model error or gain overrides)."""
    f = _build(scenario, controller, gains, estimator, sensors, wind, seed, vehicle, send_truth,
               adjust)
    sc, plant, stack, every = f.scenario, f.plant, f.stack, f.sensor_every
    if out_dir is None:
        return simulate(plant, InProcessAutopilot(stack), duration or sc.duration,
                        progress=progress, sensor_every=every)
    clear_outcomes(out_dir)
    with CsvLog(out_dir / "plant.csv", plant.log_columns) as plant_log, \
            CsvLog(out_dir / "autopilot.csv", stack.log_columns) as autopilot_log:
        stats = simulate(plant, InProcessAutopilot(stack, autopilot_log), duration or sc.duration,
                         log=plant_log, progress=progress, sensor_every=every)
    write_outcome(out_dir, PLANT_OUTCOME, plant.outcome())
    write_outcome(out_dir, AUTOPILOT_OUTCOME, stack.commander.outcome())
    return stats


@dataclass
class InMemoryLogs:
    """A flight's logs as columns (:func:`fly_in_memory`): ``plant`` and ``autopilot`` hold
    what ``plant.csv`` and ``autopilot.csv`` would, read back, for the columns kept."""

    plant: dict[str, np.ndarray]
    autopilot: dict[str, np.ndarray]
    stats: SimulationStats
    outcome: dict[str, Any]  # both processes' records merged, as sitl_common.outcome reads them


def fly_in_memory(scenario: Path | Scenario, controller: str | None = None,
                  gains: Path | None = None, duration: float | None = None, *,
                  estimator: str | None = None, sensors: str | None = None,
                  wind: Path | None = None, seed: int | None = None,
                  adjust: Callable[[AutopilotSetup], AutopilotSetup] | None = None,
                  keep: Collection[str] | None = None,
                  setup: AutopilotSetup | None = None) -> InMemoryLogs:
    """:func:`fly_in_process`'s flight with its logs kept in memory, as columns: the columns
    named in ``keep`` (None: all of both logs), each value what its CSV would hold. ``setup``:
    the autopilot's setup for this scenario and these options, loaded already (a sweep's
    batch loads it once for its runs), else loaded here."""
    f = _build(scenario, controller, gains, estimator, sensors, wind, seed, None, None, adjust,
               setup)
    plant_log = ColumnLog(f.plant.log_columns, keep)
    autopilot_log = ColumnLog(f.stack.log_columns, keep)
    # plant.loop types its log as the CSV log; it only calls append, which ColumnLog has
    stats = simulate(f.plant, InProcessAutopilot(f.stack, cast(CsvLog, autopilot_log)),
                     duration or f.scenario.duration, log=cast(CsvLog, plant_log),
                     sensor_every=f.sensor_every)
    outcome = {**f.plant.outcome(), **f.stack.commander.outcome()}
    return InMemoryLogs(plant_log.columns(), autopilot_log.columns(), stats, outcome)
