"""Parameters declared once, on the dataclass field they set (DESIGN.md, "Parameters").

A gain or flight setting is a field of a typed dataclass (``Gains``, ``FlightSettings``, ...)
declared with :func:`param`: its default, its MAVLink name(s), range, unit and description live
there and nowhere else. The range check of a file loader, of ``__post_init__`` and of a
PARAM_SET, and the ground station's parameter table, are all generated from these declarations.

Example::

    @dataclass(frozen=True)
    class HoverGains:
        k_z: float = param(2.0, "HOV_K_Z", min=0.0, max=50.0, unit="1/s",
                           doc="Altitude gain")

        def __post_init__(self) -> None:
            check_declared(self)

A tuple field takes one MAVLink name per element (``("CNDI_K1_X", "CNDI_K1_Y", "CNDI_K1_Z")``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from sitl.common.config import ConfigError

PARAM_ID_LEN = 16  # MAVLink param_id: at most 16 ASCII characters


@dataclass(frozen=True)
class ParamSpec:
    """One field's parameter declaration; ``names`` has one entry per element of the field."""

    names: tuple[str, ...]
    min: float
    max: float
    doc: str
    unit: str = ""
    integer: bool = False  # MAV_PARAM_TYPE_INT32 on the wire
    odd: bool = False  # integers that must be odd (NTSM exponents)
    to_wire: Callable[[float], float] | None = None  # e.g. math.degrees for a deg/s parameter
    from_wire: Callable[[float], float] | None = None

    def __post_init__(self) -> None:
        for name in self.names:
            if not (0 < len(name) <= PARAM_ID_LEN and name.isascii()):
                raise ValueError(f"parameter name {name!r} must be 1..16 ASCII characters")
        if not self.min <= self.max:
            raise ValueError(f"{self.names}: min {self.min} > max {self.max}")

    def problem(self, value: object) -> str | None:
        """Why ``value`` (in the field's own units) is not allowed, or None."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"{value!r} is not a number"
        if not math.isfinite(value):
            return f"{value} is not finite"
        wire = self.to_wire(value) if self.to_wire else value
        if self.integer and float(wire) != int(wire):
            return f"{value} is not an integer"
        if self.odd and int(wire) % 2 == 0:
            return f"{value:g} must be odd"
        if not self.min <= wire <= self.max:
            unit = f" {self.unit}" if self.unit else ""
            return f"{wire:g}{unit} is outside [{self.min:g}, {self.max:g}]{unit}"
        return None


def param(default: Any, *names: str, min: float, max: float, doc: str, unit: str = "",
          integer: bool = False, odd: bool = False,
          to_wire: Callable[[float], float] | None = None,
          from_wire: Callable[[float], float] | None = None) -> Any:
    """A dataclass field that is also a MAVLink parameter (see the module docstring)."""
    spec = ParamSpec(tuple(names), min, max, doc, unit, integer, odd, to_wire, from_wire)
    length = len(default) if isinstance(default, tuple) else 1
    if length != len(names):
        raise ValueError(f"{names}: {len(names)} names for a field of {length} values")
    return dataclasses.field(default=default, metadata={"param": spec})


def declared(cls_or_obj: Any) -> Iterator[tuple[dataclasses.Field[Any], ParamSpec]]:
    """The fields of a dataclass that are declared with :func:`param`, in order."""
    for f in dataclasses.fields(cls_or_obj):
        spec = f.metadata.get("param")
        if spec is not None:
            yield f, spec


def check_declared(obj: Any) -> None:
    """Raise ConfigError naming the first declared field whose value is not allowed."""
    for f, spec in declared(obj):
        value = getattr(obj, f.name)
        values = value if isinstance(value, tuple) else (value,)
        if len(values) != len(spec.names):
            raise ConfigError(f"'{f.name}' needs {len(spec.names)} values, got {value!r}")
        for name, v in zip(spec.names, values, strict=True):
            reason = spec.problem(v)
            if reason is not None:
                raise ConfigError(f"'{f.name}' ({name}): {reason}")
