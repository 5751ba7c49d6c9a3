"""The airframe description both processes load: the plant as the true vehicle, the autopilot
as its model of it (they may be given different files to study model error).

A vehicle file is TOML; see ``missions/vehicles/zhao2020_table1.toml``. Rotor numbering, arm
geometry and spin directions are the paper's (Fig. 1, Eq. 1): a "+" frame with rotor 1 on +x
(front), 2 on +y (left), 3 on -x (back), 4 on -y (right); rotors 1 and 3 spin counter-clockwise
seen from above, 2 and 4 clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from sitl.common.config import ConfigError, read_toml
from sitl.common.frames import RAD_S_TO_RPM


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body and rotor parameters (Table 1 of the paper for the default vehicle)."""

    name: str
    mass: float  # m [kg]
    jx: float  # [kg m^2]
    jy: float
    jz: float
    arm_length: float  # l [m]
    lift_coefficient: float  # k_L [N s^2]
    yaw_coefficient: float  # b [N m s^2]
    drag_coefficient: float  # k_t [N s / m]
    max_rotor_speed: float  # omega_max [rad/s]
    gravity: float = 9.81  # g [m/s^2]

    @property
    def inertia(self) -> tuple[float, float, float]:
        return (self.jx, self.jy, self.jz)

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed [rad/s] at which four rotors carry the weight."""
        return math.sqrt(self.mass * self.gravity / (4 * self.lift_coefficient))


def load_vehicle(path: str | Path) -> VehicleParams:
    """Read a vehicle TOML file; every number must be positive. Raises :class:`ConfigError`."""
    path = Path(path)
    data = read_toml(path, "vehicle file")
    body = data.get("vehicle", data)
    values: dict[str, object] = {"name": str(body.get("name", path.stem))}
    if "max_rotor_speed_rpm" in body:
        body = dict(body)
        body["max_rotor_speed"] = float(body.pop("max_rotor_speed_rpm")) / RAD_S_TO_RPM
    for field in fields(VehicleParams):
        if field.name == "name":
            continue
        if field.name not in body:
            if field.name == "gravity":
                continue
            raise ConfigError(f"{path}: missing '{field.name}'")
        value = body[field.name]
        if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{path}: '{field.name}' must be a positive number, got {value!r}")
        values[field.name] = float(value)
    return VehicleParams(**values)  # type: ignore[arg-type]


def rotor_wrench(
    vehicle: VehicleParams, omega: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Eq. 1: rotor speeds [rad/s] -> (U_L, tau_x, tau_y, tau_z), body FLU frame."""
    w1, w2, w3, w4 = (w * w for w in omega)
    k_l, arm, b = vehicle.lift_coefficient, vehicle.arm_length, vehicle.yaw_coefficient
    return (
        k_l * (w1 + w2 + w3 + w4),
        arm * k_l * (w2 - w4),
        arm * k_l * (-w1 + w3),
        b * (-w1 + w2 - w3 + w4),
    )
