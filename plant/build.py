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
from sitl.common.airframe import load_vehicle
from sitl.common.config import ConfigError, read_vector3
from sitl.common.scenario import Scenario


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
                rate_hz: float | None = None) -> QuadrotorPlant:
    """The scenario's plant. Raises ConfigError naming the file and key."""
    cfg = scenario.plant
    where = f"{scenario.path}: [plant]"
    model = load_vehicle(vehicle or scenario.vehicle_path)
    try:
        gps_rate = float(cfg.get("gps_rate_hz", 10.0))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where} gps_rate_hz must be a number: {exc}") from exc
    if not 0 < gps_rate <= 1000:
        raise ConfigError(f"{where} gps_rate_hz must be in (0, 1000], got {gps_rate}")
    try:
        initial = initial_state_from_config(_table(cfg, "initial_state", where))
        disturbance = disturbance_from_config(_table(cfg, "disturbance", where), model)
    except ConfigError as exc:
        raise ConfigError(f"{scenario.path}: {exc}") from exc
    return QuadrotorPlant(model, initial, disturbance, scenario.home,
                          rate_hz or scenario.physics_rate_hz, gps_rate)
