"""Build a flight stack from a scenario's ``[autopilot]`` table (and command-line overrides).

The autopilot process and the in-process loop both start here, so they fly the same stack.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from autopilot.commander.commander import Commander
from autopilot.control.gains import Gains, load_gains
from autopilot.control.registry import ControllerKind, make_controller
from autopilot.estimation.truth import TruthEstimator
from autopilot.flight_stack import FlightStack
from autopilot.navigation.trajectory import SampledTrajectory
from autopilot.settings import FlightSettings
from sitl.common.airframe import VehicleParams, load_vehicle
from sitl.common.config import ConfigError
from sitl.common.frames import Home
from sitl.common.scenario import Scenario


@dataclass(frozen=True)
class AutopilotSetup:
    """What the autopilot flies: its model of the vehicle, the controller and its gains, and
    the trajectory a scenario starts it on (if any)."""

    home: Home
    model: VehicleParams
    kind: ControllerKind
    gains: Gains
    trajectory: SampledTrajectory | None = None
    autostart: bool = True  # armed and flying the trajectory from t = 0


def load_setup(scenario: Scenario, *, controller: str | None = None, gains: Path | None = None,
               trajectory: Path | None = None, model: Path | None = None) -> AutopilotSetup:
    """The scenario's ``[autopilot]`` table with the given overrides. Raises ConfigError."""
    cfg = scenario.autopilot
    where = f"{scenario.path}: [autopilot]"
    model_path = model or scenario.resolve(cfg.get("model", scenario.vehicle_path))
    if gains is None:
        if "gains" not in cfg:
            raise ConfigError(f"{where} needs 'gains' (a gain file)")
        gains = scenario.resolve(_path_value(cfg["gains"], f"{where} gains"))
    if trajectory is None and "trajectory" in cfg:
        trajectory = scenario.resolve(_path_value(cfg["trajectory"], f"{where} trajectory"))
    autostart = cfg.get("autostart", True)
    if not isinstance(autostart, bool):
        raise ConfigError(f"{where} autostart must be true or false, got {autostart!r}")
    return AutopilotSetup(
        home=scenario.home,
        model=load_vehicle(model_path),
        kind=ControllerKind.parse(controller or cfg.get("controller", "composite"), where),
        gains=load_gains(gains),
        trajectory=SampledTrajectory.from_csv(trajectory) if trajectory else None,
        autostart=autostart,
    )


def _path_value(value: object, where: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{where} must be a file name, got {value!r}")
    return value


def build_stack(setup: AutopilotSetup, settings: FlightSettings | None = None) -> FlightStack:
    """A flight stack ready for its first step (flying the trajectory if ``autostart``)."""
    commander = Commander(settings or FlightSettings(), setup.home)
    stack = FlightStack(setup.model, make_controller(setup.kind, setup.model, setup.gains),
                        TruthEstimator(), commander)
    if setup.trajectory is not None and setup.autostart:
        commander.armed = True
        commander.fly_trajectory(setup.trajectory)
    return stack
