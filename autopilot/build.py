"""Build a flight stack from a scenario's ``[autopilot]`` table (and command-line overrides).

The autopilot process and the in-process loop both start here, so they fly the same stack.
Controllers, estimators and trajectories are built-in names or classes from outside
(``pkg.module:Class``, ``file.py:Class``; :mod:`autopilot.plugins`): a relative file in the
scenario is taken from the scenario's folder, one on the command line from the working folder.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.commander.commander import Commander
from autopilot.control.gains import family_of, load_gains
from autopilot.control.interface import Controller, attitude_refusal
from autopilot.control.registry import (
    DEFAULT_KIND,
    Kind,
    PluginController,
    check_family,
    default_gains,
    make_controller,
    parse_controller,
)
from autopilot.estimation.ekf import EkfParams
from autopilot.estimation.interface import Estimator
from autopilot.estimation.registry import DEFAULT_ESTIMATOR, check_estimator, make_estimator
from autopilot.failure_injection import Fault, load_faults
from autopilot.flight_stack import FlightStack
from autopilot.navigation.trajectory import load_trajectory
from autopilot.plugins import is_spec
from autopilot.settings import FlightSettings, settings_from_params
from sitl_common.airframe import VehicleParams, load_vehicle
from sitl_common.config import ConfigError, check_keys, referred_by
from sitl_common.frames import Home
from sitl_common.scenario import Scenario
from sitl_common.sensor_profile import SensorProfile, scenario_profile
from sitl_common.setpoints import Trajectory


@dataclass(frozen=True)
class AutopilotSetup:
    """What the autopilot flies: its model of the vehicle, the controller and its gains, and
    the trajectory a scenario starts it on (if any)."""

    home: Home
    model: VehicleParams
    kind: Kind  # a built-in ControllerKind or a PluginController
    gains: Any  # of the controller's family (its gains_type)
    trajectory: Trajectory | None = None  # any setpoint source (sitl_common/setpoints.py)
    autostart: bool = True  # armed and flying the trajectory from t = 0
    gains_file: Path | None = None  # where the gains came from; None: the dataclass defaults
    settings: FlightSettings = FlightSettings()  # the scenario's [autopilot.params] applied
    estimator: str = DEFAULT_ESTIMATOR
    ekf: EkfParams = field(default_factory=EkfParams)
    faults: tuple[Fault, ...] = ()  # [[autopilot.faults]]: failures flown at their time


# Keys of a scenario's [autopilot] table; a misspelt one is an error, not a default flown.
AUTOPILOT_KEYS = {"trajectory", "gains", "controller", "compare", "autostart", "model",
                  "params", "estimator", "faults"}


def ekf_params_for(profile: SensorProfile) -> EkfParams:
    """The estimator's parameters for a sensor profile: its GPS and mocap latencies as
    EKF2_GPS_DELAY and EKF2_EV_DELAY (a PX4 airframe is set up for the receiver it carries);
    everything else PX4's defaults."""
    gps_delay = profile.gps.latency_s if profile.gps.enabled else EkfParams().gps_delay
    return EkfParams(gps_delay=gps_delay, ev_delay=profile.mocap.latency_s)


def load_setup(scenario: Scenario, *, controller: str | type | None = None,
               gains: Path | None = None, trajectory: Path | str | Trajectory | None = None,
               model: Path | None = None,
               estimator: str | None = None, sensors: str | None = None,
               quiet: bool = False) -> AutopilotSetup:
    """The scenario's ``[autopilot]`` table with the given overrides. Raises ConfigError.

    The controller takes the gain file of its family (:func:`select_gains`); without one it
    flies its gain dataclass's defaults, and says so on stderr (unless ``quiet``: the launcher
    checks a setup before it starts the autopilot, which says it again). ``controller`` and
    ``trajectory`` may be what a command line gives (a name, a class spec, a file) or, in one
    process, a controller class and a setpoint source object (checked the same). The estimator is
    ``estimator``, else the scenario's ``[autopilot] estimator``, else the Kalman filter; the
    filter's sensor latencies come from the sensor profile (``sensors``, else the scenario's).
    """
    cfg = scenario.autopilot
    where = f"{scenario.path}: [autopilot]"
    check_keys(cfg, AUTOPILOT_KEYS, where)
    if "compare" in cfg:  # read by `sitl run`, checked for every flight (a sweep's too)
        compare = cfg["compare"]
        if not isinstance(compare, list) or not compare:
            raise ConfigError(f"{where} compare must be a list of controller names, got "
                              f"{compare!r}")
        for name in compare:
            parse_controller(name, f"{where} compare", scenario.path.parent)
    model_from = "--model" if model else f"{where} model"
    if model is None and "model" in cfg:
        model = scenario.resolve(_path_value(cfg["model"], f"{where} model"), "vehicles")
    elif model is None:
        model_from = f"{scenario.path}: [scenario] vehicle"
    model_path = model or scenario.vehicle_path
    if controller is not None:
        kind = parse_controller(controller, "--controller")
    else:
        kind = parse_controller(cfg.get("controller", DEFAULT_KIND.value), f"{where} controller",
                                scenario.path.parent)
    with referred_by("--gains" if gains else f"{where} gains"):
        gains_file, gain_set = select_gains(kind, scenario_gain_files(scenario), gains)
    if gains_file is None and not quiet:
        print(f"autopilot: no '{kind.family}' gain file for the {kind.label} controller; "
              f"flying the {type(gain_set).__name__} defaults", file=sys.stderr, flush=True)
    trajectory_from, trajectory_base = "--trajectory", None
    if trajectory is None and "trajectory" in cfg:
        value = _path_value(cfg["trajectory"], f"{where} trajectory")
        trajectory = value if is_spec(value) else scenario.resolve(value, "trajectories")
        trajectory_from, trajectory_base = f"{where} trajectory", scenario.path.parent
    autostart = cfg.get("autostart", True)
    if not isinstance(autostart, bool):
        raise ConfigError(f"{where} autostart must be true or false, got {autostart!r}")
    params = cfg.get("params", {})
    if not isinstance(params, dict):
        raise ConfigError(f"{where} params must be a table of PX4 parameter names")
    with referred_by(model_from):
        vehicle = load_vehicle(model_path)
    flown = (None if trajectory is None
             else load_trajectory(trajectory, trajectory_from, trajectory_base))
    if estimator is None:
        name = check_estimator(cfg.get("estimator", DEFAULT_ESTIMATOR), f"{where} estimator",
                               scenario.path.parent)
    else:
        name = check_estimator(estimator, "--estimator")
    if isinstance(kind, PluginController):
        _check_builds(kind, vehicle, gain_set, "--controller" if controller else where)
    return AutopilotSetup(
        home=scenario.home,
        model=vehicle,
        kind=kind,
        gains=gain_set,
        trajectory=flown,
        autostart=autostart,
        gains_file=gains_file,
        settings=settings_from_params(params, f"{scenario.path}: [autopilot.params]"),
        estimator=name,
        ekf=ekf_params_for(scenario_profile(scenario, sensors)),
        faults=load_faults(cfg.get("faults", []), f"{where} faults", len(vehicle.rotors)),
    )


def scenario_gain_files(scenario: Scenario) -> list[Path]:
    """The scenario's ``[autopilot] gains``: one file or a list of files (at most one per
    family), resolved against the scenario's folder; none if the key is absent."""
    value = scenario.autopilot.get("gains", [])
    where = f"{scenario.path}: [autopilot] gains"
    values = value if isinstance(value, list) else [value]
    return [scenario.resolve(_path_value(v, where), "gains") for v in values]


def _check_builds(kind: PluginController, model: VehicleParams, gains: Any,
                  where: str) -> None:
    """ConfigError unless a controller from outside builds as ``Class(model, gains)`` (once,
    here, so that a broken one is an input error before any process starts)."""
    try:
        make_controller(kind, model, gains)
    except Exception as exc:  # noqa: BLE001 - the user's constructor: any failure is an input error
        raise ConfigError(f"{where}: {kind.cls.__name__}(vehicle, gains) fails: "
                          f"{type(exc).__name__}: {exc}") from None


def select_gains(kind: Kind, files: Sequence[Path],
                 override: Path | None = None) -> tuple[Path | None, Any]:
    """The gain file ``kind`` takes and its gains: ``override`` if given (a ConfigError naming
    it if it is of another family), else the one of ``files`` of ``kind``'s family (its gain
    dataclass), else (None, the family's defaults). Every file is read, so a broken one fails
    early."""
    if override is not None:
        gain_set = load_gains(override)
        check_family(kind, gain_set, str(override))
        return override, gain_set
    by_family: dict[type, tuple[Path, Any]] = {}
    for path in files:
        gain_set = load_gains(path)
        family = type(gain_set)
        if family in by_family:
            raise ConfigError(f"{path}: a second '{family_of(gain_set)}' gain file (the first "
                              f"is {by_family[family][0]}); give one file per family")
        by_family[family] = (path, gain_set)
    if kind.gains_type in by_family:
        return by_family[kind.gains_type]
    return None, default_gains(kind)


def _path_value(value: object, where: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{where} must be a file name, got {value!r}")
    return value


def build_stack(setup: AutopilotSetup, settings: FlightSettings | None = None, *,
                controller: Controller | None = None, estimator: Estimator | None = None,
                warm_up: bool = True) -> FlightStack:
    """A flight stack ready for its first step (flying the trajectory if ``autostart``), wired
    once: the controller's tilt limit is the settings' MPC_TILTMAX_AIR (the envelope's, for
    every controller) and the estimator's health a pre-arm check of the commander. The
    controller and the estimator are built from the setup's names unless given as objects (in
    one process: flown as they are). With ``warm_up`` its parts are warmed up now
    (:meth:`FlightStack.warm_up`); the autopilot process passes False and warms it up after
    its first HEARTBEAT."""
    commander = Commander(settings or setup.settings, setup.home, setup.model)
    if estimator is None:
        estimator = make_estimator(setup.estimator, setup.home, setup.model.gravity, setup.ekf)
    if controller is None:
        controller = make_controller(setup.kind, setup.model, setup.gains)
    controller.tilt_max = commander.settings.tilt_max
    flown = setup.trajectory if setup.autostart else None
    stack = FlightStack(setup.model, controller, estimator, commander, trajectory=flown,
                        faults=setup.faults)
    commander.preflight_checks.append(stack.estimator_check)
    commander.attitude_refusal = attitude_refusal(controller)
    if flown is not None:
        commander.armed = True
        commander.fly_trajectory(flown)
    if warm_up:
        stack.warm_up()
    return stack
