"""The controllers a scenario, the command line or a parameter can select, by name.

Each kind names a controller class and the gain family it takes (:mod:`autopilot.control.gains`);
``make_controller`` is the one place that turns a name into a controller.
"""

from __future__ import annotations

from enum import Enum

from autopilot.control.gains import Gains
from autopilot.control.hsmo_controller import HsmoController
from autopilot.control.interface import Controller
from sitl.common.airframe import VehicleParams
from sitl.common.config import ConfigError


class ControllerKind(Enum):
    """Selectable controllers; the value is the name used in files and on the command line."""

    COMPOSITE = "composite"  # Zhao et al. (2020): HSMO + CNDI + CNTSM
    TRADITIONAL = "traditional"  # the paper's baseline: same loops, no disturbance estimates

    @staticmethod
    def parse(name: object, where: str = "controller") -> ControllerKind:
        """The kind called ``name``; a ConfigError listing the valid names otherwise."""
        for kind in ControllerKind:
            if kind.value == name:
                return kind
        names = ", ".join(k.value for k in ControllerKind)
        raise ConfigError(f"{where}: unknown controller {name!r} (expected one of: {names})")


HSMO_KINDS = frozenset({ControllerKind.COMPOSITE, ControllerKind.TRADITIONAL})


def make_controller(kind: ControllerKind, model: VehicleParams, gains: Gains) -> Controller:
    """A fresh controller of ``kind`` for the vehicle ``model`` with ``gains``."""
    if kind in HSMO_KINDS:
        return HsmoController(model, gains, composite=kind is ControllerKind.COMPOSITE)
    raise AssertionError(kind)  # every kind is handled above


def retarget(controller: Controller, kind: ControllerKind, model: VehicleParams,
             gains: object) -> Controller:
    """``controller`` set to ``kind`` with ``gains`` (a parameter change in flight): the
    composite and traditional laws share their observers, so switching between them keeps the
    observers' state; any other change of kind starts a fresh controller."""
    if isinstance(controller, HsmoController) and kind in HSMO_KINDS:
        controller.gains = gains  # type: ignore[assignment]
        controller.composite = kind is ControllerKind.COMPOSITE
        return controller
    return make_controller(kind, model, gains)  # type: ignore[arg-type]
