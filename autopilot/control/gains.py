"""Controller and observer gains: a typed dataclass loaded from a gain file (TOML).

``missions/gains/paper_sec41.toml`` holds the gains of Section 4.1; other files hold tuned sets.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path

from sitl.common.config import ConfigError

Triple = tuple[float, float, float]


@dataclass(frozen=True)
class Gains:
    """One gain set; each triple is (x, y, z) or (roll, pitch, yaw)."""

    name: str = "paper_sec41"
    l_po: Triple = (20.0, 20.0, 40.0)  # position HSMO gains, Eq. 10-13
    k_p1: Triple = (4.0, 4.0, 4.0)  # CNDI position gains k_x1, k_y1, k_z1, Eq. 21
    k_p2: Triple = (4.0, 4.0, 4.0)  # CNDI velocity gains k_x2, k_y2, k_z2, Eq. 21
    l_ao: Triple = (200.0, 500.0, 50.0)  # attitude HSMO gains, Eq. 16-19
    m: Triple = (3.0, 3.0, 3.0)  # NTSM exponent numerators (positive odd), Eq. 22
    n: Triple = (5.0, 5.0, 5.0)  # NTSM exponent denominators, m < n < 2m, Eq. 22
    c: Triple = (0.1, 0.1, 0.1)  # sliding-surface weights, Eq. 22
    k: Triple = (2.0, 2.0, 0.5)  # switching gains, Eq. 23
    # What the observers take as the known input (Eq. 11-13, 17-19): "commanded" virtual
    # controls (the paper's a_u of Eq. 21 and tau_i of Eq. 23) or "applied" ones (what the
    # limited rotors produce at the measured attitude).
    observer_input: str = "commanded"

    def __post_init__(self) -> None:
        if self.observer_input not in ("commanded", "applied"):
            raise ConfigError(
                f"observer_input must be 'commanded' or 'applied', got {self.observer_input!r}"
            )
        for f in fields(self):
            if f.name in ("name", "observer_input"):
                continue
            value = getattr(self, f.name)
            if len(value) != 3 or not all(isinstance(v, int | float) and math.isfinite(v)
                                          and v > 0 for v in value):
                raise ConfigError(f"gain '{f.name}' must be 3 positive numbers, got {value!r}")
        for i in range(3):
            m, n = self.m[i], self.n[i]
            odd = m == int(m) and n == int(n) and int(m) % 2 == 1 and int(n) % 2 == 1
            if not odd or not m < n < 2 * m:
                raise ConfigError(
                    f"NTSM exponents m={m}, n={n} (axis {i}) must be positive odd integers with "
                    "m < n < 2m (Eq. 22)"
                )


_SECTIONS = {
    "position_observer": {"l_po": "l_po"},
    "position_controller": {"k1": "k_p1", "k2": "k_p2"},
    "attitude_observer": {"l_ao": "l_ao"},
    "attitude_controller": {"m": "m", "n": "n", "c": "c", "k": "k"},
}


def load_gains(path: str | Path) -> Gains:
    """Read a gain file. Raises :class:`ConfigError` naming the file and the bad entry."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read gain file: {exc}") from exc
    values: dict[str, object] = {"name": str(data.get("name", path.stem))}
    if "observer_input" in data:
        values["observer_input"] = str(data["observer_input"])
    for section, keys in _SECTIONS.items():
        table = data.get(section, {})
        unknown = set(table) - set(keys)
        if unknown:
            raise ConfigError(f"{path}: [{section}] has unknown keys {sorted(unknown)}")
        for key, attr in keys.items():
            if key in table:
                try:
                    values[attr] = tuple(float(v) for v in table[key])
                except (TypeError, ValueError) as exc:
                    raise ConfigError(f"{path}: [{section}] {key}: {exc}") from exc
    try:
        return Gains(**values)  # type: ignore[arg-type]
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
