"""Controller and observer gains: a typed dataclass loaded from a gain file (TOML).

``missions/gains/paper_sec41.toml`` holds the gains of Section 4.1; other files hold tuned sets.
Each gain is declared once on its field (:func:`autopilot.parameters.param`): its MAVLink names,
range and description serve the gain-file loader, ``__post_init__`` and the parameter table.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.parameters import ParamSpec, check_declared, declared, param
from sitl.common.config import ConfigError, read_toml

Triple = tuple[float, float, float]

GAIN_MIN, GAIN_MAX = 1e-3, 1e4  # range of every real-valued gain
NTSM_EXPONENT_MAX = 99
# What the observers can take as their known input; the index is the HSMO_OBS_IN value.
OBSERVER_INPUTS = ("commanded", "applied")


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
    # What the observers take as the known input (Eq. 11-13, 17-19): "commanded" virtual
    # controls (the paper's a_u of Eq. 21 and tau_i of Eq. 23) or "applied" ones (what the
    # limited rotors produce at the measured attitude).
    observer_input: str = "commanded"

    def __post_init__(self) -> None:
        check_declared(self)
        if self.observer_input not in OBSERVER_INPUTS:
            raise ConfigError(
                f"observer_input must be 'commanded' or 'applied', got {self.observer_input!r}"
            )
        for m, n in zip(self.m, self.n, strict=True):  # NTSM exponents, Eq. 22
            if not m < n < 2 * m:
                raise ConfigError(f"need m < n < 2m, got m={m:g} n={n:g}")


# The gain-file layout: [section] key -> Gains field.
_SECTIONS = {
    "position_observer": {"l_po": "l_po"},
    "position_controller": {"k1": "k_p1", "k2": "k_p2"},
    "attitude_observer": {"l_ao": "l_ao"},
    "attitude_controller": {"m": "m", "n": "n", "c": "c", "k": "k"},
}


def load_gains(path: str | Path) -> Gains:
    """Read a gain file; every gain must be in it (a truncated file is not a gain set).

    Raises :class:`ConfigError` naming the file, the section and key, and the reason; the
    ranges are the fields' declarations.
    """
    path = Path(path)
    data = read_toml(path, "gain file")
    if "observer_input" not in data:
        raise ConfigError(f"{path}: missing key 'observer_input'")
    values: dict[str, Any] = {"name": str(data.get("name", path.stem)),
                              "observer_input": str(data["observer_input"])}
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


def _gain(raw: object, spec: ParamSpec, where: str) -> tuple[float, ...]:
    """A gain file's list of numbers, checked against the field's declaration."""
    if not isinstance(raw, list):
        raise ConfigError(f"{where} must be a list of {len(spec.names)} numbers, got {raw!r}")
    reason = spec.field_problem(tuple(raw))
    if reason is not None:
        raise ConfigError(f"{where} {reason}")
    return tuple(float(v) for v in raw)
