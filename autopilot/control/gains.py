"""Controller and observer gains: one typed dataclass per gain family, loaded from gain files.

A gain file (TOML) says which family it holds with a top-level ``family`` key; a file without
one holds the HSMO family, as before families existed:

* ``family = "hsmo"``: :class:`Gains`, for the composite controller and the traditional
  baseline of Zhao et al. (2020). ``missions/gains/paper_sec41.toml`` holds the gains of
  Section 4.1; other files hold tuned sets.
* ``family = "pid"``: :class:`PidGains`, for the PX4-style cascaded PID
  (:mod:`autopilot.control.pid`); the file's keys are the parameter names, values in PX4's
  units (degrees where PX4 uses degrees). ``missions/gains/px4_pid.toml`` is the tuned set.

Each gain is declared once on its field (:func:`autopilot.parameters.param`): its MAVLink names,
range and description serve the gain-file loader, ``__post_init__`` and the parameter table.
:func:`load_gains` returns the dataclass of the file's family; every gain must be in the file.
HSMO gains that break a stability condition the paper states (Theorem 2, Eq. 10, Eq. 16:
:func:`theorem_conditions`) fly with a warning on stderr naming the condition
(:func:`warn_theorem_conditions`, when a flight's inputs are loaded and checked).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from autopilot.parameters import ParamSpec, check_declared, declared, param
from autopilot.plugins import is_spec
from sitl_common.config import ConfigError, check_keys, read_string, read_toml

Triple = tuple[float, float, float]

GAIN_MIN, GAIN_MAX = 1e-3, 1e4  # range of every real-valued gain
NTSM_EXPONENT_MAX = 99
# What the observers can take as their known input; the index is the HSMO_OBS_IN value.
OBSERVER_INPUTS = ("commanded", "applied")
# Where the observers' first state starts; the index is the HSMO_OBS_START value.
OBSERVER_STARTS = ("measurement", "zero")


def _per_axis(doc: str, axes: str) -> tuple[str, ...]:
    """One description per axis: ``doc`` with ``{}`` replaced by each letter of ``axes``."""
    return tuple(doc.format(axis) for axis in axes)


@dataclass(frozen=True)
class Gains:
    """One gain set; each triple is (x, y, z) or (roll, pitch, yaw)."""

    name: str = "paper_sec41"
    # position HSMO gains, Eq. 10-13
    l_po: Triple = param((20.0, 20.0, 40.0), "HSMO_LPO_X", "HSMO_LPO_Y", "HSMO_LPO_Z",
                         min=GAIN_MIN, max=GAIN_MAX,
                         doc=_per_axis("Position HSMO gain L_po along {} (Eq. 11-13)", "XYZ"))
    # CNDI position gains k_x1, k_y1, k_z1, Eq. 21
    k_p1: Triple = param((4.0, 4.0, 4.0), "CNDI_K1_X", "CNDI_K1_Y", "CNDI_K1_Z",
                         min=GAIN_MIN, max=GAIN_MAX,
                         doc=_per_axis("CNDI position gain k_{}1 (Eq. 21)", "xyz"))
    # CNDI velocity gains k_x2, k_y2, k_z2, Eq. 21
    k_p2: Triple = param((4.0, 4.0, 4.0), "CNDI_K2_X", "CNDI_K2_Y", "CNDI_K2_Z",
                         min=GAIN_MIN, max=GAIN_MAX,
                         doc=_per_axis("CNDI velocity gain k_{}2 (Eq. 21)", "xyz"))
    # attitude HSMO gains, Eq. 16-19
    l_ao: Triple = param((200.0, 500.0, 50.0), "HSMO_LAO_R", "HSMO_LAO_P", "HSMO_LAO_Y",
                         min=GAIN_MIN, max=GAIN_MAX,
                         doc=_per_axis("Attitude HSMO gain L_ao, axis {} (Eq. 17-19)", "RPY"))
    # NTSM exponent numerators (positive odd), Eq. 22
    m: Triple = param((3.0, 3.0, 3.0), "NTSM_M_R", "NTSM_M_P", "NTSM_M_Y",
                      min=1, max=NTSM_EXPONENT_MAX, integer=True, odd=True,
                      doc=_per_axis("NTSM exponent numerator m, axis {}: odd, m < n < 2m "
                                    "(Eq. 22)", "RPY"))
    # NTSM exponent denominators, m < n < 2m, Eq. 22
    n: Triple = param((5.0, 5.0, 5.0), "NTSM_N_R", "NTSM_N_P", "NTSM_N_Y",
                      min=1, max=NTSM_EXPONENT_MAX, integer=True, odd=True,
                      doc=_per_axis("NTSM exponent denominator n, axis {}: odd, m < n < 2m "
                                    "(Eq. 22)", "RPY"))
    # sliding-surface weights, Eq. 22
    c: Triple = param((0.1, 0.1, 0.1), "NTSM_C_R", "NTSM_C_P", "NTSM_C_Y",
                      min=GAIN_MIN, max=GAIN_MAX,
                      doc=_per_axis("NTSM sliding-surface weight c, axis {} (Eq. 22)", "RPY"))
    # switching gains, Eq. 23
    k: Triple = param((2.0, 2.0, 0.5), "NTSM_K_R", "NTSM_K_P", "NTSM_K_Y",
                      min=GAIN_MIN, max=GAIN_MAX,
                      doc=_per_axis("NTSM switching gain k, axis {} (Eq. 23)", "RPY"))
    # boundary layer of Eq. 23's switching term: k sign(sigma) as printed for 0, else
    # k sat(sigma / phi), continuous inside |sigma| < phi (Slotine and Li 1991, Sec. 7.2)
    phi: Triple = param((0.0, 0.0, 0.0), "NTSM_PHI_R", "NTSM_PHI_P", "NTSM_PHI_Y",
                        min=0.0, max=10.0,
                        doc=_per_axis("NTSM boundary layer phi, axis {}: 0 is sign(sigma) as "
                                      "in Eq. 23, > 0 is sat(sigma / phi)", "RPY"))
    # Euler sub-steps per control tick for every HSMO (the measurement held): the discrete
    # observer's sign() terms chatter by 1.1 L dt a step, which sub-steps divide; 1 is one
    # step per tick, as before (Levant 2003 states the differentiator in continuous time)
    observer_substeps: float = param(1.0, "HSMO_SUBSTEPS", min=1, max=100, integer=True,
                                     doc="Euler sub-steps of the HSMOs per control tick "
                                     "(Eq. 11-13, 17-19)")
    # largest change of a rotor-speed command per second (a motor driver's slew limit); 0: none,
    # the rotor speeds of Eq. 25 as computed. At most 1e5 rad/s^2 (0 to 1100 rad/s in 11 ms,
    # faster than any motor): a larger one limits nothing and is a typo for 0
    rotor_slew: float = param(0.0, "CTRL_ROTOR_SLEW", min=0.0, max=1e5, unit="rad/s^2",
                              doc="Slew limit of the rotor-speed commands [rad/s^2], 0 for none")
    # What the observers take as the known input (Eq. 11-13, 17-19): "commanded" virtual
    # controls (the paper's a_u of Eq. 21 and tau_i of Eq. 23) or "applied" ones (what the
    # limited rotors produce at the measured attitude).
    observer_input: str = "commanded"
    # Where every observer starts (Eq. 11-13, 17-19 leave it open): "measurement" puts z1 at
    # the first measurement (the velocity, or the attitude error: 15 deg of heading in the
    # Section 4 experiment), "zero" puts it at 0; the derivative and disturbance states start
    # at 0 either way. The choice moves the paper's heading figures (README).
    observer_start: str = "measurement"
    # Fields whose rule involves both, so they may have to change together (from (3, 5) no
    # single change reaches (5, 7)): the parameter table lets one wait for the other.
    PAIRS: ClassVar[tuple[tuple[str, str], ...]] = (("m", "n"),)

    def __post_init__(self) -> None:
        check_declared(self)
        if self.observer_input not in OBSERVER_INPUTS:
            raise ConfigError(
                f"observer_input must be 'commanded' or 'applied', got {self.observer_input!r}"
            )
        if self.observer_start not in OBSERVER_STARTS:
            raise ConfigError(
                f"observer_start must be 'measurement' or 'zero', got {self.observer_start!r}"
            )
        for m, n in zip(self.m, self.n, strict=True):  # NTSM exponents, Eq. 22
            if not m < n < 2 * m:
                raise ConfigError(f"need m < n < 2m, got m={m:g} n={n:g}")


# The gain-file layout: [section] key -> Gains field.
_SECTIONS = {
    "position_observer": {"l_po": "l_po"},
    "position_controller": {"k1": "k_p1", "k2": "k_p2"},
    "attitude_observer": {"l_ao": "l_ao", "substeps": "observer_substeps"},
    "attitude_controller": {"m": "m", "n": "n", "c": "c", "k": "k", "phi": "phi"},
    "mixer": {"rotor_slew": "rotor_slew"},
}


def _load_hsmo(path: Path, data: dict[str, Any]) -> Gains:
    """An HSMO gain file; every gain must be in it (a truncated file is not a gain set). The
    ranges are the fields' declarations."""
    check_keys(data, {"family", "name", "observer_input", "observer_start", *_SECTIONS},
               f"{path}")
    values: dict[str, Any] = {"name": read_string(data, "name", f"{path}", default=path.stem),
                              "observer_input": read_string(data, "observer_input", f"{path}"),
                              "observer_start": read_string(data, "observer_start", f"{path}")}
    specs = {f.name: spec for f, spec in declared(Gains)}
    for section, keys in _SECTIONS.items():
        table = data.get(section)
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: missing section [{section}]")
        unknown = set(table) - set(keys)
        if unknown:
            raise ConfigError(f"{path}: [{section}] has unknown keys {sorted(unknown)}")
        for key, attr in keys.items():
            if key not in table:
                raise ConfigError(f"{path}: [{section}] missing key '{key}'")
            values[attr] = _gain(table[key], specs[attr], f"{path}: [{section}] {key}")
    try:
        return Gains(**values)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def theorem_conditions(gains: Gains, mass: float | None = None,
                       force_rate: Triple | None = None,
                       torque_rate: Triple | None = None) -> list[str]:
    """The stability conditions the paper states that ``gains`` break, each naming its
    condition (empty: none). Theorem 1's k_x1, k_x2, ... > 0 and Theorem 2's k_i > 0, c_i > 0
    and positive odd m_i < n_i < 2 m_i are errors already (the fields' ranges and
    ``__post_init__``: a gain set breaking them does not load). What a loadable set can break:

    * Theorem 2 is proved for Eq. 23 as printed, k sign(sigma); a boundary layer (phi > 0,
      k sat(sigma / phi)) brings sigma into |sigma| <= phi, not to zero in finite time;
    * given the disturbance's rate bounds (``force_rate`` |dF_d/dt| [N/s] per axis with the
      vehicle's ``mass``, ``torque_rate`` |d(tau_d)/dt| [rad/s^3] per axis): Eq. 10,
      l_po >= |dF_d/dt| / m, and Eq. 16, l_ao >= |dD_A/dt|, of which the torque's rate is a
      part (D_A = W tau_d - Theta_d''; Section 3.1), so l_ao below it breaks Eq. 16."""
    out = []
    if any(p > 0.0 for p in gains.phi):
        out.append(f"Theorem 2 (finite-time convergence, Eq. 23 with k sign(sigma)): phi = "
                   f"{_triple(gains.phi)} > 0 replaces sign(sigma) by sat(sigma / phi), so "
                   "sigma only reaches |sigma| <= phi")
    if force_rate is not None and mass is not None:
        need = tuple(abs(r) / mass for r in force_rate)
        if any(lp < n for lp, n in zip(gains.l_po, need, strict=True)):
            out.append(f"Eq. 10 (|dF_d/dt| / m <= l_po): l_po = {_triple(gains.l_po)} below "
                       f"{_triple(need)} m/s^3")
    if torque_rate is not None:
        need = tuple(abs(r) for r in torque_rate)
        if any(la < n for la, n in zip(gains.l_ao, need, strict=True)):
            out.append(f"Eq. 16 (|dD_A/dt| <= l_ao): l_ao = {_triple(gains.l_ao)} below the "
                       f"disturbance torque's own rate {_triple(need)} rad/s^3")
    return out


def _triple(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


_WARNED: set[tuple[str, str]] = set()


def warn_theorem_conditions(path: Path | None, gains: object) -> list[str]:
    """Say on stderr, once per file and process, each stability condition of the paper that
    HSMO gains break (:func:`theorem_conditions`; other families: none); returns them. The
    autopilot and the in-process flight call it once their inputs are all checked, so a bad
    input stays a one-line error."""
    if not isinstance(gains, Gains):
        return []
    broken = theorem_conditions(gains)
    for condition in broken:
        if (str(path), condition) not in _WARNED:
            _WARNED.add((str(path), condition))
            print(f"warning: {path or gains.name}: {condition}", file=sys.stderr)
    return broken


def _gain(raw: object, spec: ParamSpec, where: str) -> tuple[float, ...] | float:
    """A gain file's list of numbers (one number for a single gain), checked against the
    field's declaration."""
    if len(spec.names) == 1:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ConfigError(f"{where} must be a number, got {raw!r}")
        reason = spec.field_problem(raw)
        if reason is not None:
            raise ConfigError(f"{where} {reason}")
        return float(raw)
    if not isinstance(raw, list):
        raise ConfigError(f"{where} must be a list of {len(spec.names)} numbers, got {raw!r}")
    reason = spec.field_problem(tuple(raw))
    if reason is not None:
        raise ConfigError(f"{where} {reason}")
    return tuple(float(v) for v in raw)


def _deg(doc: str) -> dict[str, Any]:
    """A parameter stored in radians (or rad/s), in degrees on the wire and in files."""
    return {"doc": doc, "to_wire": math.degrees, "from_wire": math.radians}


@dataclass(frozen=True)
class PidGains:
    """Gains of the PX4-style cascaded PID (:mod:`autopilot.control.pid`) under PX4's
    parameter names, each doc ending with PX4's default.

    The defaults are tuned for the Table 1 vehicle of Zhao et al. (2020) flying the Section 4
    spiral under its disturbances (``missions/gains/px4_pid.toml`` holds the same values):
    rate loop 60 rad/s, attitude 12 1/s, velocity 8 1/s, position 3 1/s (1.5 vertically), each
    loop at least 1.5 times slower than the one inside it. They are well above PX4's defaults,
    which suit real airframes with sensor noise and motor lag; this one has neither, a
    thrust/weight of 6, and must hold against a 5 m/s^2 disturbance. Vertical gains are kept
    where the take-off from 2 m below the reference leaves the rotors unsaturated. Ranges are
    PX4's, widened where these gains need it. The rate loop outputs angular acceleration, so
    MC_*RATE_P/I/D and MC_*R_INT_LIM are in rad/s^2 units and not comparable to PX4's values.
    """

    name: str = "px4_pid"
    # mc_pos_control: position P, velocity PID (outputs acceleration [m/s^2])
    xy_p: float = param(3.0, "MPC_XY_P", min=0.0, max=10.0, unit="1/s",
                        doc="Horizontal position P: velocity per position error (PX4 0.95)")
    z_p: float = param(1.5, "MPC_Z_P", min=0.1, max=10.0, unit="1/s",
                       doc="Vertical position P: velocity per position error (PX4 1.0)")
    xy_vel_p: float = param(8.0, "MPC_XY_VEL_P_ACC", min=1.2, max=30.0, unit="1/s",
                            doc="Horizontal velocity P: acceleration per velocity error (PX4 1.8)")
    xy_vel_i: float = param(20.0, "MPC_XY_VEL_I_ACC", min=0.0, max=60.0, unit="1/s^2",
                            doc="Horizontal velocity I: acceleration per velocity integral "
                            "(PX4 0.4)")
    xy_vel_d: float = param(0.2, "MPC_XY_VEL_D_ACC", min=0.0, max=2.0, unit="",
                            doc="Horizontal velocity D: acceleration per measured acceleration "
                            "(PX4 0.2)")
    z_vel_p: float = param(8.0, "MPC_Z_VEL_P_ACC", min=2.0, max=30.0, unit="1/s",
                           doc="Vertical velocity P: acceleration per velocity error (PX4 4.0)")
    z_vel_i: float = param(10.0, "MPC_Z_VEL_I_ACC", min=0.0, max=60.0, unit="1/s^2",
                           doc="Vertical velocity I: acceleration per velocity integral (PX4 2.0)")
    z_vel_d: float = param(0.0, "MPC_Z_VEL_D_ACC", min=0.0, max=2.0, unit="",
                           doc="Vertical velocity D: acceleration per measured acceleration "
                           "(PX4 0.0)")
    vel_deriv_cutoff: float = param(5.0, "MPC_VELD_LP", min=0.5, max=100.0, unit="Hz",
                                    doc="Low-pass cutoff of the measured acceleration for the "
                                    "D term (PX4 5)")
    thrust_min: float = param(0.12, "MPC_THR_MIN", min=0.05, max=0.5, unit="",
                              doc="Minimum collective thrust, fraction of the rotors' maximum "
                              "(PX4 0.12)")
    thrust_max: float = param(1.0, "MPC_THR_MAX", min=0.0, max=1.0, unit="",
                              doc="Maximum collective thrust, fraction of the rotors' maximum "
                              "(PX4 1.0)")
    # mc_att_control: quaternion attitude P (outputs body rates [rad/s])
    roll_p: float = param(12.0, "MC_ROLL_P", min=0.0, max=30.0, unit="1/s",
                          doc="Roll P: rate per attitude error (PX4 4.0, earlier 6.5)")
    pitch_p: float = param(12.0, "MC_PITCH_P", min=0.0, max=30.0, unit="1/s",
                           doc="Pitch P: rate per attitude error (PX4 4.0, earlier 6.5)")
    yaw_p: float = param(6.0, "MC_YAW_P", min=0.0, max=30.0, unit="1/s",
                         doc="Yaw P: rate per heading error (PX4 2.8)")
    yaw_weight: float = param(0.4, "MC_YAW_WEIGHT", min=0.0, max=1.0, unit="",
                              doc="Share of the heading error mixed into the tilt correction "
                              "(PX4 0.4)")
    roll_rate_max: float = param(math.radians(220.0), "MC_ROLLRATE_MAX", min=0.0, max=1800.0,
                                 unit="deg/s", **_deg("Roll-rate setpoint limit (PX4 220)"))
    pitch_rate_max: float = param(math.radians(220.0), "MC_PITCHRATE_MAX", min=0.0,
                                  max=1800.0, unit="deg/s",
                                  **_deg("Pitch-rate setpoint limit (PX4 220)"))
    yaw_rate_max: float = param(math.radians(200.0), "MC_YAWRATE_MAX", min=0.0, max=1800.0,
                                unit="deg/s", **_deg("Yaw-rate setpoint limit (PX4 200)"))
    # mc_rate_control: rate PID (outputs angular acceleration [rad/s^2], not PX4's units)
    roll_rate_p: float = param(60.0, "MC_ROLLRATE_P", min=0.0, max=500.0, unit="1/s",
                               doc="Roll-rate P: angular acceleration per rate error")
    roll_rate_i: float = param(60.0, "MC_ROLLRATE_I", min=0.0, max=1000.0, unit="1/s^2",
                               doc="Roll-rate I: angular acceleration per rate integral")
    roll_rate_d: float = param(0.5, "MC_ROLLRATE_D", min=0.0, max=5.0, unit="",
                               doc="Roll-rate D: angular acceleration per measured one")
    roll_rate_int_lim: float = param(10.0, "MC_RR_INT_LIM", min=0.0, max=100.0, unit="rad/s^2",
                                     doc="Roll-rate integrator limit")
    pitch_rate_p: float = param(60.0, "MC_PITCHRATE_P", min=0.0, max=500.0, unit="1/s",
                                doc="Pitch-rate P: angular acceleration per rate error")
    pitch_rate_i: float = param(60.0, "MC_PITCHRATE_I", min=0.0, max=1000.0, unit="1/s^2",
                                doc="Pitch-rate I: angular acceleration per rate integral")
    pitch_rate_d: float = param(0.5, "MC_PITCHRATE_D", min=0.0, max=5.0, unit="",
                                doc="Pitch-rate D: angular acceleration per measured one")
    pitch_rate_int_lim: float = param(10.0, "MC_PR_INT_LIM", min=0.0, max=100.0,
                                      unit="rad/s^2", doc="Pitch-rate integrator limit")
    yaw_rate_p: float = param(30.0, "MC_YAWRATE_P", min=0.0, max=500.0, unit="1/s",
                              doc="Yaw-rate P: angular acceleration per rate error")
    yaw_rate_i: float = param(60.0, "MC_YAWRATE_I", min=0.0, max=1000.0, unit="1/s^2",
                              doc="Yaw-rate I: angular acceleration per rate integral")
    yaw_rate_d: float = param(0.0, "MC_YAWRATE_D", min=0.0, max=5.0, unit="",
                              doc="Yaw-rate D: angular acceleration per measured one")
    yaw_rate_int_lim: float = param(10.0, "MC_YR_INT_LIM", min=0.0, max=100.0, unit="rad/s^2",
                                    doc="Yaw-rate integrator limit")
    rate_deriv_cutoff: float = param(30.0, "IMU_DGYRO_CUTOFF", min=1.0, max=500.0, unit="Hz",
                                     doc="Low-pass cutoff of the measured angular acceleration "
                                     "for the D term (PX4 30)")
    PAIRS: ClassVar[tuple[tuple[str, str], ...]] = (("thrust_min", "thrust_max"),)

    def __post_init__(self) -> None:
        check_declared(self)
        if not self.thrust_min < self.thrust_max:
            raise ConfigError(f"MPC_THR_MIN ({self.thrust_min:g}) must be below MPC_THR_MAX "
                              f"({self.thrust_max:g})")


GainSet = Gains | PidGains
MOVED_TO_SETTINGS = frozenset({"MPC_TILTMAX_AIR"})  # were PID gains, are FlightSettings now
FAMILIES: dict[str, type[Gains] | type[PidGains]] = {"hsmo": Gains, "pid": PidGains}


def family_of(gains: object) -> str:
    """The family name of a gain set (``"hsmo"``, ``"pid"``; a controller's own gain
    dataclass: its class name)."""
    for family, cls in FAMILIES.items():
        if type(gains) is cls:
            return family
    return type(gains).__name__


def _load_declared(cls: type[Any], path: Path, data: dict[str, Any]) -> Any:
    """A dataclass declared with ``param()`` from a flat table of its parameter names (a tuple
    field: one key per element's name), the values in wire units (as PX4 and the parameter
    table show them)."""
    by_name = {name: (f, index, spec) for f, spec in declared(cls)
               for index, name in enumerate(spec.names)}
    elements: dict[str, list[float]] = {f.name: [0.0] * len(spec.names)
                                        for f, spec in declared(cls)}
    for key, value in data.items():
        if key in ("family", "name"):
            continue
        if key in MOVED_TO_SETTINGS:
            raise ConfigError(f"{path}: {key} is a flight setting now, not a gain (the tilt "
                              f"limit is the flight envelope's, shared by every controller): "
                              f"set it as a parameter or in the scenario's [autopilot.params]")
        if key not in by_name:
            raise ConfigError(f"{path}: unknown {cls.__name__} parameter {key!r}")
        f, index, spec = by_name[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: {key} must be a number, got {value!r}")
        own = spec.field_value(float(value))
        reason = spec.problem(own)
        if reason is not None:
            raise ConfigError(f"{path}: {key}: {reason}")
        elements[f.name][index] = own
    missing = [name for name in by_name if name not in data]
    if missing:
        raise ConfigError(f"{path}: missing {', '.join(missing)} (a gain file holds every gain)")
    values: dict[str, object] = {"name": read_string(data, "name", f"{path}", default=path.stem)}
    for f, spec in declared(cls):
        own_values = elements[f.name]
        values[f.name] = tuple(own_values) if len(spec.names) > 1 else own_values[0]
    try:
        return cls(**values)
    except (ConfigError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def gain_file_family(path: str | Path) -> str:
    """The family a gain file declares (``"hsmo"`` without a ``family`` key; a controller's
    own gain class by its name)."""
    family = _family(Path(path), _read(Path(path)))
    return family if isinstance(family, str) else family.__name__


def _read(path: Path) -> dict[str, Any]:
    return read_toml(path, "gain file")


def _family(path: Path, data: dict[str, Any]) -> str | type:
    """A built-in family's name, or the gain dataclass of the controller a ``family`` of
    ``module:Class`` / ``file.py:Class`` names (a relative file from the gain file's folder)."""
    from autopilot.control.registry import PluginController, parse_controller  # it imports us

    family = data.get("family", "hsmo")
    if isinstance(family, str) and family in FAMILIES:
        return family
    if is_spec(family):
        kind = parse_controller(family, f"{path}: family", path.parent)
        assert isinstance(kind, PluginController)
        return kind.gains_type
    names = ", ".join(FAMILIES)
    raise ConfigError(f"{path}: unknown gain family {family!r} (expected one of: {names}, or "
                      "a controller's pkg.module:Class or file.py:Class)")


def load_gains(path: str | Path) -> Any:
    """Read a gain file into the dataclass of its family (a built-in one, or the gain class
    of the controller its ``family`` names). Raises :class:`ConfigError` naming the file and
    the bad entry."""
    path = Path(path)
    data = _read(path)
    family = _family(path, data)
    if family == "pid":
        return _load_declared(PidGains, path, data)
    if isinstance(family, type):
        return _load_declared(family, path, data)
    return _load_hsmo(path, data)
