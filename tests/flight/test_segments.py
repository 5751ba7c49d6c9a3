"""Compiled segments fly the in-process loop's quiet steps exactly as the loop flies them.

Each flight here is flown twice in one process, with its quiet steps flown in compiled segments
(``sitl.segments``, the default) and with every step flown by the Python loop, and the two
must agree bit for bit: both logs, and the state of every object the flight leaves behind (the
plant, the sensors, the controller's memory, the battery, the commander and its detectors, the
events said). The flights are chosen so that every reason a segment hands a step back to the
loop happens: GPS fixes, the climb-out, a flip (the physics step the plant takes itself), a
geofence breach, an attitude failure, a failure injected mid-flight, a thrust-command vehicle
with a motor lag, the wire's rounding on and off.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from autopilot.build import AutopilotSetup, build_stack, load_setup
from autopilot.commander.geofence import GeofenceAction
from autopilot.failure_injection import MOTOR, WRONG, Fault
from plant.build import build_plant
from plant.loop import simulate
from sitl.simulate import InProcessAutopilot
from sitl_common import jit
from sitl_common.logs import ColumnLog, CsvLog
from sitl_common.scenario import load_scenario
from tests.paths import MISSIONS, PAPER_GAINS, QUAD_X_SPIRAL, SCENARIO

pytestmark = pytest.mark.skipif(not jit.ENABLED, reason="segments fly with the JIT only")

BEYOND = MISSIONS / "gains" / "beyond_paper.toml"


def _settings(**changes: Any) -> Any:
    def adjust(setup: AutopilotSetup) -> AutopilotSetup:
        return replace(setup, settings=replace(setup.settings, **changes))
    return adjust


def _faults(*faults: Fault) -> Any:
    def adjust(setup: AutopilotSetup) -> AutopilotSetup:
        return replace(setup, faults=faults)
    return adjust


def _fly(segments: bool, scenario: Path, duration: float, controller: str | None = None,
         gains: Path | None = None, adjust: Any = None, wire: bool = True,
         csv: Path | None = None, sensors: str = "ideal") -> dict[str, Any]:
    """One flight (truth estimator, ideal sensors unless told); what it logged and left
    behind."""
    sc = load_scenario(scenario)
    plant = build_plant(sc, sensors=sensors)
    setup = load_setup(sc, controller=controller, gains=gains, estimator="truth",
                       sensors=sensors)
    stack = build_stack(adjust(setup) if adjust else setup)
    if csv is None:
        plant_log: Any = ColumnLog(plant.log_columns)
        autopilot_log: Any = ColumnLog(stack.log_columns)
        port = InProcessAutopilot(stack, autopilot_log, wire_rounding=wire, segments=segments)
        stats = simulate(plant, port, duration, log=plant_log)
    else:
        csv.mkdir()
        with CsvLog(csv / "plant.csv", plant.log_columns) as plant_log, \
                CsvLog(csv / "autopilot.csv", stack.log_columns) as autopilot_log:
            port = InProcessAutopilot(stack, autopilot_log, wire_rounding=wire,
                                      segments=segments)
            stats = simulate(plant, port, duration, log=plant_log)
    c, body = stack.commander, plant.body
    left = {
        "steps": stats.steps,
        "plant": (body.s, body.on_ground, plant.omega, plant._omega_command,
                  plant._acceleration, plant.rejected_commands, plant.crash,
                  plant._t_usec),
        "gps": (plant.gps._due, list(plant.gps.queue), plant.gps.error,
                plant.gps.rng.getstate()),
        "controller": (stack.controller.memory.tobytes(), stack.controller._signals),
        "stack": (stack.steps, stack.rotor_fraction, stack.battery.consumed_mah, stack.state,
                  stack.time, stack.last_step_usec, stack.period, stack.gps, stack.imu),
        "commander": (c.mode, c.armed, c.terminated, c.t, c.attitude_failure,
                      vars(c.land_detector), c.failure_detector.roll, c.failure_detector.pitch,
                      c.failure_detector.running, [(e.severity, e.text) for e in c.events]),
        "outcome": {**plant.outcome(), **c.outcome()},
        "segments": port.segments.flown if port.segments else 0,
    }
    if csv is None:
        left["logs"] = (plant_log.columns(), autopilot_log.columns())
    return left


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    for key in a:
        if key == "segments":
            continue
        if key == "logs":
            for log_a, log_b in zip(a[key], b[key], strict=True):
                assert log_a.keys() == log_b.keys()
                for name in log_a:
                    assert np.array_equal(log_a[name], log_b[name], equal_nan=True), name
        else:
            assert a[key] == b[key], key


FLIGHTS = {
    # the paper experiment: GPS fixes and the climb-out hand steps back
    "paper composite": dict(scenario=SCENARIO, duration=12.0, controller="composite",
                            gains=PAPER_GAINS),
    "paper traditional, no wire rounding": dict(scenario=SCENARIO, duration=6.0,
                                                controller="traditional", gains=PAPER_GAINS,
                                                wire=False),
    # flips over at 1.423 s: the physics step that flips is the plant's own
    "beyond_paper traditional flips": dict(scenario=SCENARIO, duration=3.0,
                                           controller="traditional", gains=BEYOND),
    # a thrust-command vehicle with its own gains (px4_quad_x: thrust fractions, motor lag)
    "px4 quad x": dict(scenario=QUAD_X_SPIRAL, duration=8.0),
    # GF_MAX_VER_DIST 2.4 m with GF_ACTION Hold: the spiral climbs through it at about 4 s
    # (z = 2 + 0.1 t), then the vehicle holds; GF_MAX_HOR_DIST 5 m is watched, never breached
    "geofence breach": dict(scenario=SCENARIO, duration=8.0, controller="composite",
                            gains=PAPER_GAINS,
                            adjust=_settings(max_distance=5.0, max_altitude=2.4,
                                             geofence_action=int(GeofenceAction.HOLD))),
    # FD_FAIL_P 35 deg for 0.5 s: the spiral's pitch swings past 35 deg, the failure
    # detector's timer runs and stops, until it fires at about 8.3 s (flight termination)
    "attitude failure": dict(scenario=SCENARIO, duration=10.0, controller="composite",
                             gains=PAPER_GAINS,
                             adjust=_settings(fail_pitch=35, fail_pitch_time=0.5)),
    # a motor at 60 % thrust from t = 4 s (the failure injected at its time)
    "motor failure": dict(scenario=SCENARIO, duration=7.0, controller="composite",
                          gains=PAPER_GAINS, adjust=_faults(Fault(4.0, MOTOR, WRONG, 1, 0.6))),
}


@pytest.mark.parametrize("name", list(FLIGHTS))
def test_segments_fly_the_loops_flight_bit_for_bit(name: str) -> None:
    flight = FLIGHTS[name]
    compiled, python = _fly(True, **flight), _fly(False, **flight)
    assert python["segments"] == 0
    assert compiled["segments"] > (0 if "flips" in name else 0.4 * compiled["steps"])
    _assert_same(compiled, python)


LATE_NOISY_GPS = """
name = "exact IMU, a late and noisy GPS"
[gps]
rate_hz = 8.0
latency_s = 0.12
error_sigma_m = [1.1, 2.2]
error_correlation_s = 60.0
velocity_noise_m_s = [0.063, 0.126]
"""


def test_segments_ask_a_late_noisy_gps_as_the_loop_does(tmp_path: Path) -> None:
    """A GPS at 8 Hz, 0.12 s late, with random errors: a segment flies past its fixes and the
    receiver is asked for them afterwards, at the same steps with the same truth, so its queue,
    its error and its random generator end where the loop leaves them, and the stack keeps the
    same last fix."""
    profile = tmp_path / "late_gps.toml"
    profile.write_text(LATE_NOISY_GPS)
    flight = dict(scenario=SCENARIO, duration=6.0, controller="composite", gains=PAPER_GAINS,
                  sensors=str(profile))
    compiled, python = _fly(True, **flight), _fly(False, **flight)
    assert compiled["segments"] > 0.5 * compiled["steps"]
    assert compiled["stack"][7] is not None  # a fix came
    _assert_same(compiled, python)


def test_segments_write_the_csv_logs_bit_for_bit(tmp_path: Path) -> None:
    flight = dict(scenario=SCENARIO, duration=5.0, controller="composite", gains=PAPER_GAINS)
    compiled = _fly(True, **flight, csv=tmp_path / "compiled")
    python = _fly(False, **flight, csv=tmp_path / "python")
    assert compiled["segments"] > 0
    _assert_same(compiled, python)
    for log in ("plant.csv", "autopilot.csv"):
        assert (tmp_path / "compiled" / log).read_bytes() == (tmp_path / "python" / log
                                                              ).read_bytes(), log


def test_a_segment_stops_where_a_detector_would_act() -> None:
    """The attitude failure fires at the same tick either way (not merely the same outcome):
    its time is in the outcome, and the run before it was flown in segments."""
    flight = FLIGHTS["attitude failure"]
    compiled = _fly(True, **flight)
    failure = compiled["outcome"]["attitude_failure_at_s"]
    assert failure is not None and 8.0 < failure < 8.5
    assert compiled["segments"] > 5000


def test_a_plug_in_subclass_flies_every_step_in_python() -> None:
    """A subclass of the HSMO controller (a user's plug-in may override its update) is not
    the class the segments compile: its flight has no segments."""
    from autopilot.control.hsmo_controller import HsmoController
    from sitl.segments import Segments

    class Mine(HsmoController):
        pass

    sc = load_scenario(SCENARIO)
    plant = build_plant(sc, sensors="ideal")
    stack = build_stack(load_setup(sc, gains=PAPER_GAINS, estimator="truth", sensors="ideal"))
    assert Segments.of(plant, stack, True, None, None) is not None
    stack.controller.__class__ = Mine
    assert Segments.of(plant, stack, True, None, None) is None


def test_quiet_time_bounds_end_before_the_commanders_own_test() -> None:
    """The time bounds of Commander.quiet_ticks end a microsecond before the tick at which
    update's own test (a difference of times) turns: never on the far side of it."""
    from autopilot.commander.commander import QUIET_MARGIN_S

    start, landing_from = 0.887, 6.923  # t - start >= L and t < start + L disagree here
    t = 7.81
    assert t - start >= landing_from and t < start + landing_from
    assert not (t < start + landing_from - QUIET_MARGIN_S)
