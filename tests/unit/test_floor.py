"""The compiled floor (sitl/floor.py) flies the flight the in-process loop flies: the benchmark's
yardstick is the same work without the glue, not some other, cheaper flight."""

from __future__ import annotations

import math

from autopilot.build import build_stack, load_setup
from plant.build import build_plant
from sitl.floor import fly_floor
from sitl.simulate import InProcessAutopilot, simulate
from sitl_common.scenario import load_scenario
from tests.paths import SCENARIO


def test_the_floor_flies_the_in_process_loops_flight() -> None:
    """Two seconds of the paper experiment (the spiral's climb) both ways: the floor's final
    position is the loop's within a millimetre (the loop's first ground step and its period
    learning differ; nothing else), and both moved metres from the start."""
    scenario = load_scenario(SCENARIO)
    steps, cpu, final = fly_floor(scenario, 2.0)
    plant = build_plant(scenario)
    stack = build_stack(load_setup(scenario, estimator="truth"))
    stats = simulate(plant, InProcessAutopilot(stack, wire_rounding=False), 2.0)
    assert steps == stats.steps == 2001 and cpu > 0.0
    flown = plant.body.s
    assert math.dist(final[:3], flown[:3]) < 1e-3, (final[:3], flown[:3])
    assert math.dist(flown[:3], (0.0, 1.0, 0.0)) > 1.0  # it flew: the comparison means something
