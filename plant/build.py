"""Build the plant model from a scenario's ``[scenario]`` and ``[plant]`` tables (and
command-line overrides): the plant process and the in-process loop both start here."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from plant.disturbances import disturbance_from_config
from plant.model import QuadrotorPlant
from plant.rigid_body import RigidBodyState
from plant.wind import Wind, load_wind, wind_from_config
from sitl.common.airframe import load_vehicle
from sitl.common.config import ConfigError, read_vector3
from sitl.common.scenario import Scenario
from sitl.common.sensor_profile import scenario_profile

MAX_SEED = 2**63 - 1


def initial_state_from_config(table: Mapping[str, Any]) -> RigidBodyState:
    """Paper frame: position [m], velocity [m/s], euler_deg = [roll, pitch, yaw], rates [rad/s]."""
    where = "[plant.initial_state]"
    roll, pitch, yaw = (math.radians(a) for a in read_vector3(table, "euler_deg", where))
    return RigidBodyState.from_euler(
        read_vector3(table, "position", where), read_vector3(table, "velocity", where),
        (roll, pitch, yaw), read_vector3(table, "angular_rate", where),
    )


def _table(parent: Mapping[str, Any], key: str, where: str) -> Mapping[str, Any]:
    value = parent.get(key, {})
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: [{key}] must be a table, got {value!r}")
    return value


def build_plant(scenario: Scenario, *, vehicle: Path | None = None,
                rate_hz: float | None = None, sensors: str | None = None,
                seed: int | None = None, wind: Path | None = None,
                send_truth: bool | None = None) -> QuadrotorPlant:
    """The scenario's plant, with command-line overrides: ``sensors`` (a profile name or file),
    ``seed``, ``wind`` (a wind file) and ``send_truth``. Raises ConfigError naming the file and
    key."""
    cfg = scenario.plant
    where = f"{scenario.path}: [plant]"
    if "gps_rate_hz" in cfg:
        raise ConfigError(f"{where} gps_rate_hz: the GPS rate is the sensor profile's "
                          "[gps] rate_hz now")
    model = load_vehicle(vehicle or scenario.vehicle_path)
    rate = rate_hz or scenario.physics_rate_hz
    seed = plant_seed(scenario) if seed is None else check_seed(seed, "--seed")
    truth = cfg.get("send_truth", True) if send_truth is None else send_truth
    if not isinstance(truth, bool):
        raise ConfigError(f"{where} send_truth must be true or false, got {truth!r}")
    profile = scenario_profile(scenario, sensors)
    try:
        initial = initial_state_from_config(_table(cfg, "initial_state", where))
        disturbance = disturbance_from_config(_table(cfg, "disturbance", where), model)
        air = _wind(scenario, wind, 1.0 / rate, seed)
        return QuadrotorPlant(model, initial, disturbance, scenario.home, rate, profile, seed,
                              air, truth)
    except ConfigError as exc:
        raise ConfigError(f"{scenario.path}: {exc}") from exc


def check_seed(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_SEED:
        raise ConfigError(f"{where} must be a whole number in 0..2^63-1, got {value!r}")
    return value


def plant_seed(scenario: Scenario) -> int:
    """The scenario's ``[plant] seed`` (default 0): every random draw of a flight follows it."""
    return check_seed(scenario.plant.get("seed", 0), f"{scenario.path}: [plant] seed")


def _wind(scenario: Scenario, override: Path | None, dt: float, seed: int) -> Wind | None:
    """``override`` (a wind file), else the scenario's ``[plant] wind``: a file name (relative
    to the scenario) or a ``[plant.wind]`` table; None for no wind at all."""
    if override is not None:
        return load_wind(override, dt, seed)
    value = scenario.plant.get("wind")
    if value is None:
        return None
    if isinstance(value, str):
        return load_wind(scenario.resolve(value), dt, seed)
    if isinstance(value, Mapping):
        return wind_from_config(value, dt, seed)
    raise ConfigError(f"[plant] wind must be a wind file or a table, got {value!r}")
