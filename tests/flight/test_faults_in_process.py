"""Failures scheduled by a scenario's ``[[autopilot.faults]]`` in an in-process flight of the
paper experiment: the plant flies what the failed motor is sent (0, held, or half the thrust
the controller asked for) from the scheduled step on, and not before; the failure is said as
an event."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path
from typing import Any

import pytest

from sitl.simulate import fly_in_process
from sitl_common.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "missions" / "scenarios" / "zhao2020_sec4.toml"
AT = 2.0  # s: the failure's time
DURATION = 3.0


def _fly(tmp_path: Path, fault: dict[str, Any]) -> tuple[list[dict[str, float]],
                                                          list[dict[str, float]]]:
    base = load_scenario(PAPER)
    scenario = dataclasses.replace(base, autopilot={**base.autopilot, "faults": [fault]})
    fly_in_process(scenario, tmp_path, "composite", duration=DURATION, estimator="truth")
    with open(tmp_path / "plant.csv") as p, open(tmp_path / "autopilot.csv") as a:
        plant = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(p)]
        autopilot = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(a)]
    return plant, autopilot


def _after(rows: list[dict[str, float]]) -> list[dict[str, float]]:
    # the plant's row at t holds the rotors the answer to step t drives (``plant.loop``)
    return [r for r in rows if r["t"] >= AT]


@pytest.mark.parametrize("kind", ["off", "stuck", "wrong"])
def test_a_scheduled_motor_failure_is_flown_by_the_plant(tmp_path: Path, kind: str) -> None:
    fault: dict[str, Any] = {"t": AT, "unit": "motor", "type": kind, "instance": 1}
    if kind == "wrong":
        fault["value"] = 0.5  # only a wrong motor takes one
    plant, autopilot = _fly(tmp_path, fault)
    before = [r for r in plant if 0.5 < r["t"] < AT]
    assert min(r["w1"] for r in before) > 100.0  # the rotor ran before
    after = _after(plant)
    assert after, "the flight ended before the failure"
    w1 = [r["w1"] for r in after]
    if kind == "off":
        assert max(w1) == 0.0
    elif kind == "stuck":
        assert max(w1) - min(w1) < 1e-3 * max(w1)
        assert len({round(r["w1_cmd"], 3) for r in autopilot if r["t"] > AT}) > 10
    else:  # half the thrust: sqrt(0.5) of the commanded speed (T = k_L omega^2)
        commanded = {round(r["t"], 6): r["w1_cmd"] for r in autopilot}
        ratios = [r["w1"] / commanded[round(r["t"], 6)] for r in after
                  if commanded.get(round(r["t"], 6), 0.0) > 1.0]
        assert ratios and all(abs(q - math.sqrt(0.5)) < 1e-3 for q in ratios)
