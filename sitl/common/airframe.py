"""The airframe description both processes load: the plant as the true vehicle, the autopilot
as its model of it (they may be given different files to study model error).

A vehicle file is TOML; see ``missions/vehicles/zhao2020_table1.toml``. Rotor numbering, arm
geometry and spin directions are the paper's (Fig. 1, Eq. 1): a "+" frame with rotor 1 on +x
(front), 2 on +y (left), 3 on -x (back), 4 on -y (right); rotors 1 and 3 spin counter-clockwise
seen from above, 2 and 4 clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from sitl.common.config import (
    REQUIRED,
    ConfigError,
    check_keys,
    read_number,
    read_string,
    read_table,
    read_toml,
    referred_by,
)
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


# Physical range of each vehicle value (every one must also be positive): wide enough for any
# multicopter from a 20 g toy to a 1 t cargo drone, narrow enough to refuse a typo like 1e308.
VEHICLE_RANGES: dict[str, float] = {
    "mass": 1000.0, "jx": 1000.0, "jy": 1000.0, "jz": 1000.0, "arm_length": 10.0,
    "lift_coefficient": 1.0, "yaw_coefficient": 1.0, "drag_coefficient": 100.0,
    "max_rotor_speed": 20_000.0, "gravity": 100.0,
}
MAX_MOTOR_TIME_CONSTANT_S = 10.0
MAX_COMMAND_DELAY_STEPS = 1000


def load_vehicle(path: str | Path) -> VehicleParams:
    """Read a vehicle TOML file. Every number must be positive and within its physical range
    (:data:`VEHICLE_RANGES`; the actuator-realism values may be zero, the delay a whole number
    of steps), and the rotors must be able to lift the weight. A file may start from another
    one with ``extends = "other.toml"`` (relative to its folder) and change some values.
    Raises :class:`ConfigError` naming the file and the key."""
    path = Path(path)
    body, where = _vehicle_table(path, set())
    check_keys(body, {"name", "max_rotor_speed_rpm", "motor_time_constant",
                      "command_delay_steps", *VEHICLE_RANGES}, where)
    values: dict[str, object] = {"name": read_string(body, "name", where, default=path.stem)}
    if "max_rotor_speed_rpm" in body:
        if "max_rotor_speed" in body:
            raise ConfigError(f"{where} give max_rotor_speed or max_rotor_speed_rpm, not both")
        rpm = read_number(body, "max_rotor_speed_rpm", where, low=0.0,
                          high=VEHICLE_RANGES["max_rotor_speed"] * RAD_S_TO_RPM, low_open=True)
        values["max_rotor_speed"] = rpm / RAD_S_TO_RPM
    for name, high in VEHICLE_RANGES.items():
        if name in values:
            continue
        default: object = 9.81 if name == "gravity" else REQUIRED
        values[name] = read_number(body, name, where, default=default, low=0.0, high=high,
                                   low_open=True)
    values["motor_time_constant"] = read_number(body, "motor_time_constant", where,
                                                default=0.0, low=0.0,
                                                high=MAX_MOTOR_TIME_CONSTANT_S)
    values["command_delay_steps"] = int(read_number(
        body, "command_delay_steps", where, default=0, low=0, high=MAX_COMMAND_DELAY_STEPS,
        integer=True))
    vehicle = VehicleParams(**values)  # type: ignore[arg-type]
    max_lift = 4 * vehicle.lift_coefficient * vehicle.max_rotor_speed ** 2
    if max_lift <= vehicle.mass * vehicle.gravity:
        raise ConfigError(f"{where} the rotors cannot lift the vehicle: 4 k_L omega_max^2 = "
                          f"{max_lift:.4g} N, weight {vehicle.mass * vehicle.gravity:.4g} N")
    return vehicle


def _vehicle_table(path: Path, seen: set[Path]) -> tuple[dict[str, object], str]:
    """The file's [vehicle] keys over those of the file it ``extends`` (if any), and where to
    say a problem is."""
    if path.resolve() in seen:
        raise ConfigError(f"{path}: 'extends' goes round in a circle")
    data = read_toml(path, "vehicle file")
    body = dict(read_table(data, "vehicle", f"{path}") if "vehicle" in data else data)
    where = f"{path}:" + (" [vehicle]" if "vehicle" in data else "")
    base = body.pop("extends", None)
    if base is None:
        return body, where
    if not isinstance(base, str):
        raise ConfigError(f"{where} 'extends' must be a file name, got {base!r}")
    with referred_by(f"{where} extends"):
        parent, _ = _vehicle_table(path.parent / base, seen | {path.resolve()})
    return parent | body, where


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
