"""The parameter table generated from the dataclass declarations (autopilot.gcs.params.definitions).

The names, ranges and descriptions are stated once, on the fields of Gains and FlightSettings;
these tests check that the table enforces exactly those, keeps the wire order ground stations
already know, and works the same for any other gains dataclass declared with ``param()``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from autopilot.control.gains import Gains
from autopilot.gcs.params.definitions import definitions_for
from autopilot.gcs.params.encoding import INT32, REAL32
from autopilot.gcs.params.files import load_params, save_params
from autopilot.gcs.params.table import ParameterTable
from autopilot.parameters import ParamSpec, check_declared, declared, param
from autopilot.settings import FlightSettings
from sitl_common.config import ConfigError

# Today's wire order (indices are what PARAM_REQUEST_READ by index and cached lists use).
HSMO_ORDER = [
    "HSMO_LPO_X", "HSMO_LPO_Y", "HSMO_LPO_Z", "CNDI_K1_X", "CNDI_K1_Y", "CNDI_K1_Z",
    "CNDI_K2_X", "CNDI_K2_Y", "CNDI_K2_Z", "HSMO_LAO_R", "HSMO_LAO_P", "HSMO_LAO_Y",
    "NTSM_M_R", "NTSM_M_P", "NTSM_M_Y", "NTSM_N_R", "NTSM_N_P", "NTSM_N_Y",
    "NTSM_C_R", "NTSM_C_P", "NTSM_C_Y", "NTSM_K_R", "NTSM_K_P", "NTSM_K_Y",
    "NTSM_PHI_R", "NTSM_PHI_P", "NTSM_PHI_Y",  # the boundary layer of Eq. 23, added
    "HSMO_SUBSTEPS", "CTRL_ROTOR_SLEW", "HSMO_OBS_IN", "HSMO_OBS_START", "CTRL_COMPOSITE",
]
SETTINGS_ORDER = [
    "MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN",
    "MPC_LAND_SPEED", "MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "NAV_ACC_RAD", "COM_OF_LOSS_T",
    "MPC_YAWRAUTO_MAX", "COM_DISARM_LAND", "COM_DISARM_PRFLT", "GF_MAX_HOR_DIST",
    "GF_MAX_VER_DIST",
    # the flight envelope and the geofence action, appended
    "MPC_ACC_UP_MAX", "MPC_ACC_DOWN_MAX", "MPC_JERK_AUTO", "MPC_TILTMAX_AIR", "NAV_MC_ALT_RAD",
    "GF_ACTION",
    # the failure detector and its response (issue 17), appended
    "FD_FAIL_R", "FD_FAIL_P", "FD_FAIL_R_TTRI", "FD_FAIL_P_TTRI", "CBRK_FLIGHTTERM",
    # the gyro calibration's offsets (issue 20), appended
    "CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF", "CAL_GYRO0_ZOFF",
    # the level-horizon calibration's board offsets (issue 20), appended
    "SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF",
    # manual control (issue 20), appended; COM_RC_IN_MODE was a read-only constant before
    "MPC_VEL_MANUAL", "MPC_MAN_Y_MAX", "MPC_MAN_Y_TAU", "MPC_HOLD_DZ", "MPC_XY_MAN_EXPO",
    "MPC_Z_MAN_EXPO", "MPC_YAW_EXPO", "MPC_MAN_TILT_MAX", "MPC_MANTHR_MIN", "COM_RC_LOSS_T",
    "NAV_RCL_ACT", "COM_RC_IN_MODE", "COM_RCL_EXCEPT",
    # Follow Me (issue 20), appended
    "FLW_TGT_HT", "FLW_TGT_DST", "FLW_TGT_FA", "FLW_TGT_RS", "FLW_TGT_ALT_M", "FLW_TGT_MAX_VEL",
    # failure injection (issue 20), appended
    "SYS_FAILURE_EN",
    # the offboard loss action (issue 20), appended
    "COM_OBL_RC_ACT",
]
CONSTANTS = ["SYS_AUTOSTART", "MAV_TYPE"]


def _declared_names(cls: type) -> list[tuple[str, str, int, ParamSpec]]:
    """(MAVLink name, field, element index, spec) of every declared name of ``cls``."""
    return [(name, f.name, i, spec) for f, spec in declared(cls)
            for i, name in enumerate(spec.names)]


DECLARED = [(cls, *entry) for cls in (Gains, FlightSettings) for entry in _declared_names(cls)]


def test_wire_order_is_unchanged() -> None:
    assert ParameterTable().names() == HSMO_ORDER + SETTINGS_ORDER + CONSTANTS


def test_names_are_unique_short_ascii_and_all_declared_ones_are_in_the_table() -> None:
    names = [name for _, name, *_ in DECLARED]
    assert len(names) == len(set(names))
    assert all(0 < len(n) <= 16 and n.isascii() and n == n.upper() for n in names)
    assert set(ParameterTable().names()) - set(names) == {"HSMO_OBS_IN", "HSMO_OBS_START",
                                                          "CTRL_COMPOSITE",
                                                          *CONSTANTS}


@pytest.mark.parametrize(("cls", "name", "attr", "index", "spec"), DECLARED,
                         ids=[name for _, name, *_ in DECLARED])
def test_the_table_enforces_the_declared_range(cls: type, name: str, attr: str, index: int,
                                               spec: ParamSpec) -> None:
    table = ParameterTable()
    defn = table.definition(name)
    assert (defn.min, defn.max, defn.odd, defn.unit) == (spec.min, spec.max, spec.odd, spec.unit)
    assert defn.type == (INT32 if spec.integer else REAL32)
    assert defn.description == spec.description(index)
    assert not spec.unit or f"[{spec.unit}]" in defn.description  # the doc shows the unit
    default = getattr(cls(), attr)
    element = default[index] if isinstance(default, tuple) else default
    assert defn.default == pytest.approx(spec.wire_value(element))
    if spec.integer:
        below, above = spec.min - 1, spec.max + 1
    else:
        below, above = math.nextafter(spec.min, -math.inf), math.nextafter(spec.max, math.inf)
    assert table.check(name, spec.min) is None and table.check(name, spec.max) is None
    assert "out of range" in str(table.check(name, below))
    assert "out of range" in str(table.check(name, above))
    # the dataclass's own check (check_declared) draws the line at the same place, through
    # the field's units (MPC_YAWRAUTO_MAX: deg/s on the wire, rad/s in the field)
    for wire, ok in ((spec.min, True), (spec.max, True), (below, False), (above, False)):
        assert (spec.problem(spec.field_value(wire)) is None) is ok, wire


# --- any gains dataclass declared with param() gets a working table -----------------------------

@dataclass(frozen=True)
class PidLikeGains:
    """A stand-in for another controller's gains: no observer_input, not the HSMO family."""

    label: str = "pid"
    kp: tuple[float, float] = param((1.0, 2.0), "TST_KP_X", "TST_KP_Y", min=0.0, max=10.0,
                                    unit="1/s", doc=("P gain x", "P gain y"))
    taps: int = param(3, "TST_TAPS", min=1, max=9, integer=True, odd=True, doc="Filter taps")
    slew: float = param(math.radians(30.0), "TST_SLEW", min=1.0, max=180.0, unit="deg/s",
                        to_wire=math.degrees, from_wire=math.radians, doc="Slew rate")

    def __post_init__(self) -> None:
        check_declared(self)
        if self.kp[0] > self.kp[1]:
            raise ConfigError("need kp x <= kp y")


def test_another_gains_dataclass_gets_its_own_table() -> None:
    table = ParameterTable(PidLikeGains())
    assert table.names() == ["TST_KP_X", "TST_KP_Y", "TST_TAPS", "TST_SLEW",
                             *SETTINGS_ORDER, *CONSTANTS]  # no HSMO switches
    assert table.definition("TST_TAPS").type == INT32 and table.get("TST_TAPS") == 3
    assert table.get("TST_SLEW") == pytest.approx(30.0)
    seen: list[object] = []
    table.on_change.append(lambda g, s, c: seen.append(g))
    assert table.set_many({"TST_KP_Y": 4.5, "TST_TAPS": 5, "TST_SLEW": 90.0}) is None
    (gains,) = seen
    assert isinstance(gains, PidLikeGains) and gains == table.gains()
    assert gains.kp == (1.0, 4.5) and gains.taps == 5 and isinstance(gains.taps, int)
    assert gains.slew == pytest.approx(math.pi / 2) and gains.label == "pid"
    assert table.set("TST_TAPS", 4) == "TST_TAPS: 4 must be odd"
    assert table.set("TST_KP_X", 11) == "TST_KP_X: 11 out of range [0, 10]"
    assert table.set("TST_KP_X", 5) == "TST_KP_X: need kp x <= kp y"  # the class's own rule
    assert table.set("MPC_XY_CRUISE", 7.5) is None and table.settings().cruise_speed == 7.5
    assert table.gains() == gains and len(seen) == 2


def test_another_gains_dataclass_saves_and_loads(tmp_path: Path) -> None:
    source = ParameterTable(PidLikeGains())
    assert source.set_many({"TST_KP_X": 0.5, "TST_SLEW": 45.0}) is None
    path = tmp_path / "pid.params"
    save_params(source, path)
    target = ParameterTable(PidLikeGains())
    assert load_params(target, path) == []
    assert target.values() == source.values() and target.gains() == source.gains()


def test_gains_with_an_observer_input_get_hsmo_obs_in_and_only_hsmo_gains_ctrl_composite() -> None:
    @dataclass(frozen=True)
    class Observed:
        k: float = param(1.0, "TST_K", min=0.0, max=2.0, doc="K")
        observer_input: str = "applied"

    names = [d.name for d in definitions_for(Observed)]
    assert names[:2] == ["TST_K", "HSMO_OBS_IN"] and "CTRL_COMPOSITE" not in names
    assert ParameterTable(Observed()).get("HSMO_OBS_IN") == 1
    assert definitions_for(Gains) is definitions_for(Gains)  # generated once per class


def test_a_clash_with_a_settings_name_is_refused() -> None:
    @dataclass(frozen=True)
    class Clashing:
        speed: float = param(1.0, "MPC_XY_CRUISE", min=0.0, max=2.0, doc="clash")

    with pytest.raises(ValueError, match="duplicate parameter names"):
        ParameterTable(Clashing())


def test_hsmo_table_with_loaded_gains_reads_them() -> None:
    gains = replace(Gains(), l_ao=(100.0, 200.0, 300.0), observer_input="applied")
    table = ParameterTable(gains, FlightSettings(max_yaw_rate=math.radians(90.0)))
    assert [table.get(f"HSMO_LAO_{a}") for a in "RPY"] == [100.0, 200.0, 300.0]
    assert table.get("HSMO_OBS_IN") == 1
    assert table.get("MPC_YAWRAUTO_MAX") == pytest.approx(90.0)


def test_the_ground_station_doc_counts_the_table() -> None:
    """docs/ground-station.md says how many parameters a ground station lists: the table's
    length, not a number typed by hand (four engineers appended parameters at once)."""
    text = (Path(__file__).parents[2] / "docs" / "ground-station.md").read_text()
    count = re.search(r"the flight settings \((\d+) with the HSMO gains\)", text)
    assert count is not None
    assert int(count.group(1)) == len(definitions_for(Gains))
