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
from sitl.common.config import check_keys, read_number, read_table, read_vector3, referred_by
from sitl.common.scenario import Scenario, check_physics_rate

# Keys of a scenario's [plant] table; a loader that adds one (a sensor profile, a wind file)
# lists it here, so a misspelt table is an error instead of a silently different flight.
PLANT_KEYS = {"initial_state", "disturbance", "gps_rate_hz"}
INITIAL_STATE_KEYS = {"position", "velocity", "euler_deg", "angular_rate"}
MAX_DISTANCE_M = 10_000.0  # from home, for an initial position
MAX_SPEED_M_S = 1_000.0
MAX_ANGLE_DEG = 360.0
MAX_RATE_RAD_S = 1_000.0


def initial_state_from_config(table: Mapping[str, Any],
                              where: str = "[plant.initial_state]") -> RigidBodyState:
    """Paper frame: position [m], velocity [m/s], euler_deg = [roll, pitch, yaw], rates [rad/s];
    each finite and within a physical bound, zero if absent."""
    check_keys(table, INITIAL_STATE_KEYS, where)
    angles = read_vector3(table, "euler_deg", where, low=-MAX_ANGLE_DEG, high=MAX_ANGLE_DEG)
    roll, pitch, yaw = (math.radians(a) for a in angles)
    return RigidBodyState.from_euler(
        read_vector3(table, "position", where, low=-MAX_DISTANCE_M, high=MAX_DISTANCE_M),
        read_vector3(table, "velocity", where, low=-MAX_SPEED_M_S, high=MAX_SPEED_M_S),
        (roll, pitch, yaw),
        read_vector3(table, "angular_rate", where, low=-MAX_RATE_RAD_S, high=MAX_RATE_RAD_S),
    )


def build_plant(scenario: Scenario, *, vehicle: Path | None = None,
                rate_hz: float | None = None) -> QuadrotorPlant:
    """The scenario's plant. Raises ConfigError naming the file and key."""
    cfg = scenario.plant
    where = f"{scenario.path}: [plant]"
    check_keys(cfg, PLANT_KEYS, where)
    with referred_by("--vehicle" if vehicle else f"{scenario.path}: [scenario] vehicle"):
        model = load_vehicle(vehicle or scenario.vehicle_path)
    rate = scenario.physics_rate_hz
    if rate_hz is not None:
        rate = check_physics_rate(rate_hz, "--rate")
    gps_rate = read_number(cfg, "gps_rate_hz", where, default=10.0, low=0.0, high=rate,
                           low_open=True)
    initial = initial_state_from_config(read_table(cfg, "initial_state", where),
                                        f"{where}.initial_state")
    disturbance = disturbance_from_config(read_table(cfg, "disturbance", where), model,
                                          f"{where}.disturbance")
    return QuadrotorPlant(model, initial, disturbance, scenario.home, rate, gps_rate)
