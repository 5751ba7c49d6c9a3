"""Reading the project's data files and command-line values: one error type that names the file
and the key, and small checkers that every loader shares.

Every value a loader takes goes through one of these, so a bad one is a :class:`ConfigError`
naming where it is and why, never a traceback and never a silently different flight::

    data = read_toml(path, "sensor profile")
    where = f"{path}: [imu]"
    table = read_table(data, "imu", where)
    check_keys(table, {"rate_hz", "noise"}, where)
    rate = read_number(table, "rate_hz", where, low=1.0, high=10_000.0, default=250.0)
    noise = read_vector3(table, "noise", where, low=0.0, high=1.0)

Command-line options use :func:`cli_number` as their argparse ``type``.
"""

from __future__ import annotations

import argparse
import math
import tomllib
from collections.abc import Callable, Collection, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

MAX_FILE_BYTES = 64 << 20  # no data file of this project is anywhere near this


class ConfigError(ValueError):
    """A data file or command-line value is unusable; the message says where and why."""


REQUIRED: Any = object()  # the default of a key that must be given


def read_bytes(path: str | Path, what: str) -> bytes:
    """The bytes of a data file; a missing, unreadable or huge file is a ConfigError."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror or exc}") from exc
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f"{path}: {what} is larger than {MAX_FILE_BYTES >> 20} MiB")
    return data


def read_text(path: str | Path, what: str) -> str:
    """A data file as UTF-8 text (an optional byte-order mark is dropped); any problem is a
    ConfigError naming the file and ``what`` it was meant to be."""
    data = read_bytes(path, what)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: {what} is not UTF-8 text (byte {exc.start})") from exc
    if "\x00" in text:
        raise ConfigError(f"{path}: {what} contains NUL bytes (not a text file)")
    return text


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """Parse a TOML file; any problem (missing, unreadable, not UTF-8, bad syntax) is a
    :class:`ConfigError` naming the file and ``what`` it was meant to be."""
    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: {what} is not valid TOML: {exc}") from exc
    except RecursionError as exc:
        raise ConfigError(f"{path}: {what} is nested too deeply") from exc


def check_keys(table: Mapping[str, Any], allowed: Collection[str], where: str) -> None:
    """Refuse keys ``table`` should not have: a misspelt key would otherwise be ignored and its
    default flown."""
    unknown = sorted(str(k) for k in table if k not in allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown} (expected some of "
                          f"{sorted(allowed)})")


def read_table(parent: Mapping[str, Any], key: str, where: str,
               required: bool = False) -> Mapping[str, Any]:
    """``parent[key]`` as a table (empty if absent and not ``required``)."""
    if key not in parent:
        if required:
            raise ConfigError(f"{where}: missing [{key}] table")
        return {}
    value = parent[key]
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where}: '{key}' must be a table, got {value!r}")
    return value


def check_number(value: object, where: str, *, low: float = -math.inf,
                 high: float = math.inf, low_open: bool = False,
                 integer: bool = False) -> float:
    """``value`` as a float if it is a finite number in [low, high] (or (low, high] with
    ``low_open``); else a ConfigError that says ``where`` and why."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{where} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigError(f"{where} must be finite, got {value!r}")
    if integer and not number.is_integer():
        raise ConfigError(f"{where} must be a whole number, got {value!r}")
    below = number <= low if low_open else number < low
    if below or number > high:
        bracket = "(" if low_open else "["
        raise ConfigError(f"{where} must be in {bracket}{low:g}, {high:g}], got {value!r}")
    return number


def read_number(table: Mapping[str, Any], key: str, where: str, *, default: Any = REQUIRED,
                low: float = -math.inf, high: float = math.inf, low_open: bool = False,
                integer: bool = False) -> float:
    """``table[key]`` checked by :func:`check_number` (``default`` if absent; without a default
    the key is required)."""
    if key not in table:
        if default is REQUIRED:
            raise ConfigError(f"{where}: missing key '{key}'")
        return default
    return check_number(table[key], f"{where} '{key}'", low=low, high=high,
                        low_open=low_open, integer=integer)


def read_string(table: Mapping[str, Any], key: str, where: str,
                default: Any = REQUIRED) -> str:
    """``table[key]`` as a string (``default`` if absent; without one the key is required)."""
    if key not in table:
        if default is REQUIRED:
            raise ConfigError(f"{where}: missing key '{key}'")
        return default
    value = table[key]
    if not isinstance(value, str):
        raise ConfigError(f"{where} '{key}' must be a string, got {value!r}")
    return value


def read_vector3(table: Mapping[str, Any], key: str, where: str, *,
                 low: float = -math.inf, high: float = math.inf) -> tuple[float, float, float]:
    """``table[key]`` as three finite numbers in [low, high] (default zeros)."""
    value = table.get(key, [0.0, 0.0, 0.0])
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ConfigError(f"{where} '{key}' must be a list of 3 numbers, got {value!r}")
    x, y, z = (check_number(c, f"{where} '{key}'", low=low, high=high) for c in value)
    return (x, y, z)


def cli_number(low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
               integer: bool = False) -> Callable[[str], float]:
    """An argparse ``type`` for a finite number in [low, high] (or (low, high]): a bad value
    is argparse's usage error naming the option, exit code 2."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        try:
            return check_number(value, "the value", low=low, high=high, low_open=low_open,
                                integer=integer)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = "number"  # argparse names the type in "invalid number value"
    return parse


def check_port(value: float, where: str, allow_zero: bool = True) -> int:
    """A UDP port number (0: any free one, where ``allow_zero``)."""
    return int(check_number(value, where, low=0 if allow_zero else 1, high=65535, integer=True))


def cli_port(text: str) -> int:
    """An argparse ``type`` for a UDP port, 0 to 65535 (0: any free port)."""
    try:
        return check_port(float(text), "the port")
    except (ValueError, ConfigError) as exc:
        raise argparse.ArgumentTypeError(f"not a port (0-65535): {text!r}") from exc


@contextmanager
def referred_by(where: str) -> Iterator[None]:
    """Put ``where`` (the file and key, or option, that names another file) in front of a
    ConfigError raised while that file is read: ``scenario.toml: [scenario] vehicle: ...``."""
    try:
        yield
    except ConfigError as exc:
        raise type(exc)(f"{where}: {exc}") from exc
