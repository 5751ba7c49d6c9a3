"""The ground-station face sees the vehicle through a read model and a command port only
(DESIGN.md, "Commander, navigator and setpoints"), and the autopilot's enums reach MAVLink
through one mapping each."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.commander.commander import Commander
from autopilot.commander.events import Severity
from autopilot.commander.interface import CommandPort, Mode, VehicleStatus
from autopilot.commander.land_detector import LandedState
from autopilot.estimation.interface import VehicleEstimate
from autopilot.gcs.server import MAV_SEVERITY
from autopilot.gcs.telemetry import MAV_LANDED_STATE
from autopilot.settings import FlightSettings
from autopilot.ulog import LOG_LEVEL
from sitl_common.airframe import load_vehicle
from sitl_common.frames import Home
from tests.paths import VEHICLE

GCS = Path(__file__).resolve().parents[2] / "autopilot" / "gcs"


def _imports(path: Path) -> set[str]:
    """The modules ``path`` imports from (``from X import ...`` and ``import X``)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
    return names


@pytest.mark.parametrize("path", sorted(GCS.glob("*.py")), ids=lambda p: p.name)
def test_no_ground_station_module_imports_the_commander(path: Path) -> None:
    assert "autopilot.commander.commander" not in _imports(path)
    assert "Commander" not in path.read_text()  # nor names its class


def test_the_commander_takes_every_command_of_the_port_as_the_port_declares_it() -> None:
    declared = [name for name, _ in inspect.getmembers(CommandPort, inspect.isfunction)
                if not name.startswith("_")]
    assert {"arm", "disarm", "set_mode", "takeoff", "land", "return_to_launch",
            "start_mission", "reposition", "offboard_setpoint"} <= set(declared)
    for name in declared:
        port = inspect.signature(getattr(CommandPort, name))
        implemented = inspect.signature(getattr(Commander, name))
        assert list(port.parameters) == list(implemented.parameters), name
        assert [p.default for p in port.parameters.values()] == [
            p.default for p in implemented.parameters.values()], name


def test_the_vehicle_status_follows_the_commander_and_cannot_change_it() -> None:
    c = Commander(FlightSettings(), Home(), load_vehicle(VEHICLE))
    status = c.status
    assert isinstance(status, VehicleStatus)
    assert (status.armed, status.mode, status.terminated, status.failure) == (
        False, Mode.HOLD, False, False)
    assert status.estimate is None and not status.pre_flight_checks_pass  # no state yet
    assert status.landed_state is LandedState.ON_GROUND
    level = VehicleEstimate(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    c.update(0.0, level)
    assert status.estimate is level and status.pre_flight_checks_pass
    assert c.arm() is None and status.armed
    assert c.set_mode(Mode.LAND) is None and status.mode is Mode.LAND
    for name in ("armed", "mode", "settings", "estimate"):
        with pytest.raises(AttributeError):
            setattr(status, name, None)


def test_each_severity_and_landed_state_maps_to_its_mavlink_value() -> None:
    for severity in Severity:
        assert MAV_SEVERITY[severity] == getattr(mavlink, f"MAV_SEVERITY_{severity.name}")
        assert LOG_LEVEL[severity] == MAV_SEVERITY[severity]  # syslog's numbers, both
    for state in LandedState:
        assert MAV_LANDED_STATE[state] == getattr(mavlink, f"MAV_LANDED_STATE_{state.name}")
