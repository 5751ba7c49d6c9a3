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
    # Actuator realism (not in the paper, whose rotors follow their commands at once): the
    # rotor-speed time constant of a first-order motor [s] and whole physics steps between a
    # command's arrival and its effect. Both 0 for the paper's vehicle.
    motor_time_constant: float = 0.0
    command_delay_steps: int = 0

    @property
    def inertia(self) -> tuple[float, float, float]:
        return (self.jx, self.jy, self.jz)

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed [rad/s] at which four rotors carry the weight."""
        return math.sqrt(self.mass * self.gravity / (4 * self.lift_coefficient))


OPTIONAL = ("gravity", "motor_time_constant", "command_delay_steps")
MAX_COMMAND_DELAY_STEPS = 1000


def load_vehicle(path: str | Path) -> VehicleParams:
    """Read a vehicle TOML file; every number must be positive (the actuator-realism ones may be
    zero; the delay a whole number of steps). A file may start from another one with
    ``extends = "other.toml"`` (relative to its folder) and change some values.
    Raises :class:`ConfigError`."""
    path = Path(path)
    body = _vehicle_table(path, set())
    values: dict[str, object] = {"name": str(body.get("name", path.stem))}
    if "max_rotor_speed_rpm" in body:
        rpm = body.pop("max_rotor_speed_rpm")
        if isinstance(rpm, bool) or not isinstance(rpm, int | float):
            raise ConfigError(f"{path}: 'max_rotor_speed_rpm' must be a number, got {rpm!r}")
        body["max_rotor_speed"] = float(rpm) / RAD_S_TO_RPM
    unknown = set(body) - {f.name for f in fields(VehicleParams)}
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {sorted(unknown)}")
    for field in fields(VehicleParams):
        if field.name == "name":
            continue
        if field.name not in body:
            if field.name in OPTIONAL:
                continue
            raise ConfigError(f"{path}: missing '{field.name}'")
        values[field.name] = _vehicle_value(path, field.name, body[field.name])
    return VehicleParams(**values)  # type: ignore[arg-type]


def _vehicle_table(path: Path, seen: set[Path]) -> dict[str, object]:
    """The file's [vehicle] keys over those of the file it ``extends`` (if any)."""
    if path.resolve() in seen:
        raise ConfigError(f"{path}: 'extends' goes round in a circle")
    data = read_toml(path, "vehicle file")
    body = dict(data.get("vehicle", data))
    base = body.pop("extends", None)
    if base is None:
        return body
    if not isinstance(base, str):
        raise ConfigError(f"{path}: 'extends' must be a file name, got {base!r}")
    return _vehicle_table(path.parent / base, seen | {path.resolve()}) | body


def _vehicle_value(path: Path, name: str, value: object) -> float | int:
    if name == "command_delay_steps":
        if isinstance(value, bool) or not isinstance(value, int) or not (
                0 <= value <= MAX_COMMAND_DELAY_STEPS):
            raise ConfigError(f"{path}: '{name}' must be a whole number of steps in "
                              f"0..{MAX_COMMAND_DELAY_STEPS}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{path}: '{name}' must be a number, got {value!r}")
    if value < 0 or (value == 0 and name != "motor_time_constant"):
        raise ConfigError(f"{path}: '{name}' must be a positive number, got {value!r}")
    return float(value)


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
