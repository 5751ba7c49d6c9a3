"""The airframe description both processes load: the plant as the true vehicle, the autopilot
as its model of it (they may be given different files to study model error).

A vehicle file is TOML; see ``missions/vehicles/zhao2020_table1.toml`` (the paper's) and
``missions/vehicles/px4_quad_x.toml`` (a typical PX4 SITL quadrotor). Besides mass, inertia and
drag it describes the rotors:

* **geometry** (``frame``): ``"+"`` as in the paper (Fig. 1, Eq. 1: rotor 1 on +x (front), 2
  on +y (left), 3 on -x (back), 4 on -y (right); 1 and 3 counter-clockwise seen from above),
  ``"x"`` as PX4's quad X (rotor 1 front-right, 2 back-left, 3 front-left, 4 back-right; 1 and
  2 counter-clockwise), both with ``arm_length`` from the centre, or ``"custom"`` with a list of
  four ``rotors``, each a ``position = [x, y]`` (m, body x forward, y left) and a
  ``spin = "ccw"`` or ``"cw"`` (seen from above). The rotors' order is their order on the wire:
  HIL_ACTUATOR_CONTROLS ``controls[i]`` drives rotor i + 1.
* **command type** (``command``): what ``controls[i]`` means, ``"rotor_speed_fraction"``
  (omega_i / omega_max, the project's original link) or ``"thrust_fraction"`` (T_i / T_max, as
  PX4's mixer outputs for a multicopter: 0..1 of the rotor's maximum thrust).
* **rotor strength**: Eq. 1's ``lift_coefficient`` k_L and ``yaw_coefficient`` b, or the
  maximum thrust and yaw torque of one rotor (``max_thrust_per_rotor`` = k_L omega_max^2,
  ``max_yaw_torque_per_rotor`` = b omega_max^2, the numbers a motor test stand gives), with
  ``max_rotor_speed`` (or ``max_rotor_speed_rpm``).
* **motor lag** (``motor_time_constant``, first order on rotor speed) and a command delay in
  physics steps (``command_delay_steps``).

Eq. 1 and its inverse Eq. 25 are derived from the geometry (:attr:`VehicleParams.geometry`,
:attr:`VehicleParams.mixer_matrix`); for the paper's "+" frame they are the paper's
coefficients exactly, so its flights are unchanged bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

from sitl_common.config import (
    REQUIRED,
    ConfigError,
    Required,
    check_keys,
    check_number,
    read_number,
    read_string,
    read_table,
    read_toml,
    referred_by,
    resolved,
)
from sitl_common.frames import RAD_S_TO_RPM
from sitl_common.jit import kernel, square

CCW, CW = 1, -1  # spin seen from above
ROTOR_SPEED_FRACTION = "rotor_speed_fraction"
THRUST_FRACTION = "thrust_fraction"
COMMAND_TYPES = (ROTOR_SPEED_FRACTION, THRUST_FRACTION)
FRAMES = ("+", "x", "custom")
Rotors = tuple[float, float, float, float]


@dataclass(frozen=True)
class Rotor:
    """One rotor: where it is (body FLU, m) and which way it spins seen from above."""

    x: float  # forward
    y: float  # left
    spin: int  # CCW (+1) or CW (-1)


def plus_frame(arm: float) -> tuple[Rotor, ...]:
    """The paper's "+" frame (Fig. 1): front, left, back, right; 1 and 3 counter-clockwise."""
    return (Rotor(arm, 0.0, CCW), Rotor(0.0, arm, CW), Rotor(-arm, 0.0, CCW),
            Rotor(0.0, -arm, CW))


def x_frame(arm: float) -> tuple[Rotor, ...]:
    """PX4's quad X (airframe reference "Quadrotor x"): front-right, back-left, front-left,
    back-right; 1 and 2 counter-clockwise."""
    c = arm * math.sqrt(0.5)
    return (Rotor(c, -c, CCW), Rotor(-c, c, CCW), Rotor(c, c, CW), Rotor(-c, -c, CW))


@dataclass(frozen=True)
class VehicleParams:
    """Rigid-body and rotor parameters (Table 1 of the paper for the default vehicle)."""

    name: str
    mass: float  # m [kg]
    jx: float  # [kg m^2]
    jy: float
    jz: float
    arm_length: float  # l [m]: the rotors' distance from the centre (the largest, if unequal)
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
    frame: str = "+"
    # The rotors in wire order; empty: the frame's (``plus_frame`` or ``x_frame`` of the arm).
    rotors: tuple[Rotor, ...] = field(default=())
    command: str = ROTOR_SPEED_FRACTION  # what the wire's controls[i] mean

    def __post_init__(self) -> None:
        if not self.rotors:
            made = x_frame(self.arm_length) if self.frame == "x" else plus_frame(self.arm_length)
            object.__setattr__(self, "rotors", made)

    @property
    def inertia(self) -> tuple[float, float, float]:
        return (self.jx, self.jy, self.jz)

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed [rad/s] at which all rotors together carry the weight."""
        return math.sqrt(self.mass * self.gravity / (len(self.rotors) * self.lift_coefficient))

    @property
    def max_thrust_per_rotor(self) -> float:
        """T_max = k_L omega_max^2 [N] (Eq. 1 at full speed)."""
        return self.lift_coefficient * self.max_rotor_speed ** 2

    @property
    def max_thrust(self) -> float:
        """All rotors at full speed [N]: what a normalised collective thrust of 1 means (PX4's
        thrust setpoints, SET_ATTITUDE_TARGET's ``thrust``, are fractions of it)."""
        return len(self.rotors) * self.max_thrust_per_rotor

    @property
    def hover_thrust(self) -> float:
        """The collective thrust fraction that carries the weight, m g / max_thrust (PX4's
        MPC_THR_HOVER, known here rather than estimated)."""
        return self.mass * self.gravity / self.max_thrust

    def thrust_newtons(self, fraction: float) -> float:
        """A collective thrust fraction (PX4's 0..1, clamped to it) in newtons."""
        return min(max(fraction, 0.0), 1.0) * self.max_thrust

    @cached_property
    def geometry(self) -> tuple[float, ...]:
        """Eq. 1's coefficients per rotor, (roll, pitch, yaw) x 4 flattened: y_i / l, -x_i / l
        and the yaw torque's sign (-1 for a counter-clockwise rotor, whose drag turns the body
        clockwise). For the "+" frame these are the paper's 0 and +-1."""
        out: list[float] = []
        for r in self.rotors:
            out += [r.y / self.arm_length, -r.x / self.arm_length, float(-r.spin)]
        return tuple(out)

    @cached_property
    def mixer_matrix(self) -> tuple[float, ...]:
        """Eq. 25: the inverse of Eq. 1 in normalised units, row-major 4 x 4. Row i gives
        omega_i^2 from (U_L / k_L, tau_x / (l k_L), tau_y / (l k_L), tau_z / b)."""
        g = self.geometry
        rows = [[1.0] * 4, [g[3 * i] for i in range(4)], [g[3 * i + 1] for i in range(4)],
                [g[3 * i + 2] for i in range(4)]]
        inverse = _inverse(rows)
        return tuple(inverse[i][j] for i in range(4) for j in range(4))

    @cached_property
    def mixer(self) -> tuple[Any, ...]:
        """What the Eq. 25 kernel takes: (k_L, l k_L, b, omega_max^2, the mixer matrix)."""
        k_l = self.lift_coefficient
        return (k_l, self.arm_length * k_l, self.yaw_coefficient, self.max_rotor_speed ** 2,
                self.mixer_matrix)

    @cached_property
    def rotor_model(self) -> tuple[Any, ...]:
        """What the Eq. 1 kernel takes: (k_L, l k_L, b, the geometry)."""
        k_l = self.lift_coefficient
        return (k_l, self.arm_length * k_l, self.yaw_coefficient, self.geometry)

    def command_of(self, speed_fractions: Rotors) -> Rotors:
        """Rotor speeds as fractions of omega_max -> the wire's controls in the vehicle's
        command type: themselves, or thrust fractions T / T_max = (omega / omega_max)^2
        (Eq. 1)."""
        if self.command == THRUST_FRACTION:
            f1, f2, f3, f4 = speed_fractions
            return (square(f1), square(f2), square(f3), square(f4))
        return speed_fractions

    def commanded_speed(self, fraction: float) -> float:
        """One wire control -> the rotor speed it asks for [rad/s], within [0, omega_max]
        (:func:`commanded_speeds`)."""
        return commanded_speeds((fraction, fraction, fraction, fraction),
                                self.max_rotor_speed, self.command == THRUST_FRACTION)[0]


@kernel
def _unit(f: float) -> float:
    """f within [0, 1]: ``min(max(f, 0.0), 1.0)`` as the builtins decide it (-0.0 and NaN go
    through), written out so that numba decides it the same way."""
    return 0.0 if f < 0.0 else 1.0 if f > 1.0 else f


@kernel
def commanded_speeds(fractions: Rotors, max_speed: float, thrust: bool) -> Rotors:
    """The four wire controls -> the rotor speeds they ask for [rad/s], each within
    [0, omega_max]: f omega_max for rotor-speed fractions, sqrt(f) omega_max for thrust
    fractions (T / T_max = (omega / omega_max)^2, Eq. 1)."""
    f1, f2, f3, f4 = (_unit(fractions[0]), _unit(fractions[1]), _unit(fractions[2]),
                      _unit(fractions[3]))
    if thrust:
        return (math.sqrt(f1) * max_speed, math.sqrt(f2) * max_speed,
                math.sqrt(f3) * max_speed, math.sqrt(f4) * max_speed)
    return (f1 * max_speed, f2 * max_speed, f3 * max_speed, f4 * max_speed)


def _inverse(rows: list[list[float]]) -> list[list[float]]:
    """The inverse of a square matrix by Gauss-Jordan elimination with partial pivoting (for
    the "+" frame's 0, +-1 entries every step is exact, so Eq. 25 is the paper's). Raises
    ValueError if it is singular."""
    n = len(rows)
    a = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(rows)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(a[r][col]))
        if abs(a[pivot][col]) < 1e-9:
            raise ValueError("singular")
        a[col], a[pivot] = a[pivot], a[col]
        p = a[col][col]
        a[col] = [v / p for v in a[col]]
        for r in range(n):
            if r != col and a[r][col] != 0.0:
                f = a[r][col]
                a[r] = [v - f * w for v, w in zip(a[r], a[col], strict=True)]
    return [row[n:] for row in a]


# Physical range of each vehicle value (every one must also be positive): wide enough for any
# multicopter from a 20 g toy to a 1 t cargo drone, narrow enough to refuse a typo like 1e308.
VEHICLE_RANGES: dict[str, float] = {
    "mass": 1000.0, "jx": 1000.0, "jy": 1000.0, "jz": 1000.0, "arm_length": 10.0,
    "lift_coefficient": 1.0, "yaw_coefficient": 1.0, "drag_coefficient": 100.0,
    "max_rotor_speed": 20_000.0, "gravity": 100.0,
}
MAX_THRUST_PER_ROTOR_N = 100_000.0
MAX_YAW_TORQUE_PER_ROTOR_N_M = 10_000.0
MAX_MOTOR_TIME_CONSTANT_S = 10.0
MAX_COMMAND_DELAY_STEPS = 1000
_ROTOR_KEYS = {"frame", "rotors", "command", "max_thrust_per_rotor", "max_yaw_torque_per_rotor"}


def load_vehicle(path: str | Path) -> VehicleParams:
    """Read a vehicle TOML file. Every number must be positive and within its physical range
    (:data:`VEHICLE_RANGES`; the actuator-realism values may be zero, the delay a whole number
    of steps), the rotors must be able to lift the weight and their geometry must give every
    torque (module docstring). A file may start from another one with
    ``extends = "other.toml"`` (relative to its folder) and change some values.
    Raises :class:`ConfigError` naming the file and the key."""
    path = Path(path)
    body, where = _vehicle_table(path, set())
    check_keys(body, {"name", "max_rotor_speed_rpm", "motor_time_constant",
                      "command_delay_steps", *VEHICLE_RANGES, *_ROTOR_KEYS}, where)
    values: dict[str, Any] = {"name": read_string(body, "name", where, default=path.stem)}
    if "max_rotor_speed_rpm" in body:
        if "max_rotor_speed" in body:
            raise ConfigError(f"{where} give max_rotor_speed or max_rotor_speed_rpm, not both")
        rpm = read_number(body, "max_rotor_speed_rpm", where, low=0.0,
                          high=VEHICLE_RANGES["max_rotor_speed"] * RAD_S_TO_RPM, low_open=True)
        values["max_rotor_speed"] = rpm / RAD_S_TO_RPM
    frame, rotors = _rotors(body, where)
    values["frame"], values["rotors"] = frame, rotors
    if rotors:
        values["arm_length"] = max(math.hypot(r.x, r.y) for r in rotors)
    for name, high in VEHICLE_RANGES.items():
        if name in values or _strength_given(body, name, where):
            continue
        default: float | Literal[Required.KEY] = 9.81 if name == "gravity" else REQUIRED
        values[name] = read_number(body, name, where, default=default, low=0.0, high=high,
                                   low_open=True)
    _strength(body, where, values)
    values["command"] = read_string(body, "command", where, default=ROTOR_SPEED_FRACTION)
    if values["command"] not in COMMAND_TYPES:
        raise ConfigError(f"{where} 'command' must be one of {', '.join(COMMAND_TYPES)}, got "
                          f"{values['command']!r}")
    values["motor_time_constant"] = read_number(body, "motor_time_constant", where,
                                                default=0.0, low=0.0,
                                                high=MAX_MOTOR_TIME_CONSTANT_S)
    values["command_delay_steps"] = int(read_number(
        body, "command_delay_steps", where, default=0, low=0, high=MAX_COMMAND_DELAY_STEPS,
        integer=True))
    vehicle = VehicleParams(**values)
    try:
        vehicle.mixer_matrix  # noqa: B018 (derived here so a bad geometry fails at the door)
    except ValueError:
        raise ConfigError(f"{where} 'rotors': this geometry cannot produce every torque "
                          "(Eq. 1 has no inverse)") from None
    max_lift = 4 * vehicle.lift_coefficient * vehicle.max_rotor_speed ** 2
    if max_lift <= vehicle.mass * vehicle.gravity:
        raise ConfigError(f"{where} the rotors cannot lift the vehicle: 4 k_L omega_max^2 = "
                          f"{max_lift:.4g} N, weight {vehicle.mass * vehicle.gravity:.4g} N")
    return vehicle


def _strength_given(body: Mapping[str, Any], name: str, where: str) -> bool:
    """Whether ``name`` (k_L or b) is given as a per-rotor maximum instead; both is an error."""
    other = {"lift_coefficient": "max_thrust_per_rotor",
             "yaw_coefficient": "max_yaw_torque_per_rotor"}.get(name)
    if other is None or other not in body:
        return False
    if name in body:
        raise ConfigError(f"{where} give {name} or {other}, not both")
    return True


def _strength(body: Mapping[str, Any], where: str, values: dict[str, Any]) -> None:
    """k_L and b from the per-rotor maxima (T_max = k_L omega_max^2, Q_max = b omega_max^2)."""
    w_max = values["max_rotor_speed"]
    assert isinstance(w_max, float)
    if "max_thrust_per_rotor" in body:
        thrust = read_number(body, "max_thrust_per_rotor", where, low=0.0,
                             high=MAX_THRUST_PER_ROTOR_N, low_open=True)
        values["lift_coefficient"] = thrust / w_max ** 2
    if "max_yaw_torque_per_rotor" in body:
        torque = read_number(body, "max_yaw_torque_per_rotor", where, low=0.0,
                             high=MAX_YAW_TORQUE_PER_ROTOR_N_M, low_open=True)
        values["yaw_coefficient"] = torque / w_max ** 2


def _rotors(body: Mapping[str, Any], where: str) -> tuple[str, tuple[Rotor, ...]]:
    """The frame's name and, for ``"custom"``, its four rotors (else empty: the frame's own,
    made from ``arm_length``)."""
    frame = read_string(body, "frame", where, default="+")
    if frame not in FRAMES:
        raise ConfigError(f"{where} 'frame' must be one of {', '.join(FRAMES)}, got {frame!r}")
    if frame != "custom":
        if "rotors" in body:
            raise ConfigError(f"{where} 'rotors' is for frame = \"custom\" (the {frame!r} "
                              "frame has its own)")
        return frame, ()
    if "arm_length" in body:
        raise ConfigError(f"{where} 'arm_length': a custom frame's rotors give their positions")
    table = body.get("rotors")
    if not isinstance(table, list) or len(table) != 4:
        raise ConfigError(f"{where} 'rotors' must be a list of four rotors (a quadrotor: the "
                          f"wire carries four), got {table!r}")
    rotors = tuple(_rotor(entry, f"{where} rotors[{i}]") for i, entry in enumerate(table))
    _check_balanced(rotors, where)
    return frame, rotors


def _rotor(entry: object, where: str) -> Rotor:
    if not isinstance(entry, Mapping):
        raise ConfigError(f"{where} must be a table with 'position' and 'spin', got {entry!r}")
    check_keys(entry, {"position", "spin"}, where)
    position = entry.get("position")
    if not isinstance(position, list) or len(position) != 2:
        raise ConfigError(f"{where} 'position' must be [x, y] in metres, got {position!r}")
    x, y = (check_number(v, f"{where} 'position'", low=-VEHICLE_RANGES["arm_length"],
                         high=VEHICLE_RANGES["arm_length"]) for v in position)
    if math.hypot(x, y) < 1e-3:
        raise ConfigError(f"{where} 'position' is at the centre: a rotor needs an arm")
    spin = read_string(entry, "spin", where)
    if spin not in ("ccw", "cw"):
        raise ConfigError(f"{where} 'spin' must be \"ccw\" or \"cw\" (seen from above), got "
                          f"{spin!r}")
    return Rotor(x, y, CCW if spin == "ccw" else CW)


def _check_balanced(rotors: tuple[Rotor, ...], where: str) -> None:
    """Equal rotor speeds must give pure lift: the rotors centred on the centre of mass and two
    spinning each way (the mixer moves the collective lift by speeding all rotors alike)."""
    arm = max(math.hypot(r.x, r.y) for r in rotors)
    cx, cy = sum(r.x for r in rotors), sum(r.y for r in rotors)
    if math.hypot(cx, cy) > 1e-6 * arm:
        raise ConfigError(f"{where} 'rotors': their positions must be centred on the centre of "
                          f"mass (they sum to [{cx:.4g}, {cy:.4g}] m)")
    if sum(r.spin for r in rotors) != 0:
        raise ConfigError(f"{where} 'rotors': two must spin \"ccw\" and two \"cw\"")


def _vehicle_table(path: Path, seen: set[Path]) -> tuple[dict[str, object], str]:
    """The file's [vehicle] keys over those of the file it ``extends`` (if any), and where to
    say a problem is."""
    if resolved(path, "vehicle") in seen:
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
        parent, _ = _vehicle_table(path.parent / base, seen | {resolved(path, "vehicle")})
    return parent | body, where


@kernel
def wrench_kernel(w1: float, w2: float, w3: float, w4: float,
                  model: tuple[Any, ...]) -> tuple[float, float, float, float]:
    """Eq. 1 for any geometry: rotor speeds [rad/s] -> (U_L, tau_x, tau_y, tau_z), body FLU.
    U_L = k_L sum w_i^2, tau_x = l k_L sum (y_i / l) w_i^2, tau_y = l k_L sum (-x_i / l) w_i^2,
    tau_z = b sum (-spin_i) w_i^2 (``model`` is :attr:`VehicleParams.rotor_model`); for the "+"
    frame term for term the paper's (U_L = k_L (w1^2 + w2^2 + w3^2 + w4^2),
    tau_x = l k_L (w2^2 - w4^2), tau_y = l k_L (w3^2 - w1^2), tau_z = b (-w1^2 + w2^2 - w3^2 +
    w4^2))."""
    k_l, arm_k_l, b, g = model
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    return (
        k_l * (s1 + s2 + s3 + s4),
        arm_k_l * (g[0] * s1 + g[3] * s2 + g[6] * s3 + g[9] * s4),
        arm_k_l * (g[1] * s1 + g[4] * s2 + g[7] * s3 + g[10] * s4),
        b * (g[2] * s1 + g[5] * s2 + g[8] * s3 + g[11] * s4),
    )


def rotor_wrench(vehicle: VehicleParams, omega: Rotors) -> tuple[float, float, float, float]:
    """Eq. 1: rotor speeds [rad/s] -> (U_L, tau_x, tau_y, tau_z), body FLU."""
    return wrench_kernel(omega[0], omega[1], omega[2], omega[3], vehicle.rotor_model)
