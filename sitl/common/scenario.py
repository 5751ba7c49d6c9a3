"""Scenario files: one TOML file describing an experiment, read by both processes.

``[scenario]`` holds what both sides need (name, duration, physics rate, vehicle, home);
``[plant]`` (initial state, disturbances, sensors) belongs to the plant and ``[autopilot]``
(trajectory, gains, controller, model) to the autopilot; each side reads only its own table.
Relative paths are resolved against the scenario file's folder.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sitl.common.config import ConfigError
from sitl.common.frames import Home


@dataclass(frozen=True)
class Scenario:
    path: Path
    name: str
    duration: float  # s of simulated time
    physics_rate_hz: float
    vehicle_path: Path
    home: Home
    plant: dict[str, Any] = field(default_factory=dict)
    autopilot: dict[str, Any] = field(default_factory=dict)

    def resolve(self, relative: str | Path) -> Path:
        """A path written in the scenario file, relative to the file's folder."""
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p).resolve()


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file. Raises :class:`ConfigError` naming the file and key."""
    path = Path(path).resolve()
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read scenario: {exc}") from exc
    common = data.get("scenario")
    if not isinstance(common, dict):
        raise ConfigError(f"{path}: missing [scenario] table")
    try:
        duration = float(common["duration_s"])
        rate = float(common.get("physics_rate_hz", 1000.0))
        vehicle = str(common["vehicle"])
    except KeyError as exc:
        raise ConfigError(f"{path}: [scenario] needs {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: [scenario]: {exc}") from exc
    if not duration > 0 or not rate > 0:
        raise ConfigError(f"{path}: duration_s and physics_rate_hz must be positive")
    if (1e6 / rate) != int(1e6 / rate):
        raise ConfigError(
            f"{path}: physics_rate_hz={rate} must give a whole number of microseconds"
        )
    home_cfg = common.get("home", {})
    home = Home(**{k: float(v) for k, v in home_cfg.items()}) if home_cfg else Home()
    scenario = Scenario(
        path=path, name=str(common.get("name", path.stem)), duration=duration,
        physics_rate_hz=rate, vehicle_path=Path(), home=home,
        plant=dict(data.get("plant", {})), autopilot=dict(data.get("autopilot", {})),
    )
    return Scenario(**{**scenario.__dict__, "vehicle_path": scenario.resolve(vehicle)})
