"""Reading the project's data files (scenarios, vehicles, gains, trajectories): one error type
that names the file and the key, and readers that check what they read."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any


class ConfigError(ValueError):
    """A data file or command-line value is unusable; the message says where and why."""


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; any problem (missing, unreadable, not UTF-8, bad syntax) is a
    :class:`ConfigError` naming the file and ``what`` it was meant to be."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: {what} is not UTF-8 text (byte {exc.start})") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: {what} is not valid TOML: {exc}") from exc


def read_vector3(table: Mapping[str, Any], key: str, where: str) -> tuple[float, float, float]:
    """``table[key]`` as three floats (default zeros); ``where`` names the table in errors."""
    value = table.get(key, [0.0, 0.0, 0.0])
    try:
        if isinstance(value, str) or len(value) != 3:
            raise TypeError
        x, y, z = (float(c) for c in value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where} '{key}' must be a list of 3 numbers, got {value!r}") from exc
    return (x, y, z)
