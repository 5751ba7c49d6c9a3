"""MAV_CMD_INJECT_FAILURE from a scripted pymavlink client against the running pair (two OS
processes, lockstep, ``typical`` sensors so that a stuck sensor differs from a live one): one
test per failure unit, each seen where a ground station sees it (HIGHRES_IMU, GPS_RAW_INT,
BATTERY_STATUS / SYS_STATUS, the link's silence, the vehicle's attitude), and the refusals
(DENIED while SYS_FAILURE_EN is 0, UNSUPPORTED for what is not simulated)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.failure_injection import GPS_WRONG_OFFSET_M, METRES_PER_DEG_LAT
from sitl_common.samples import SENSOR_ACCEL, SENSOR_BARO, SENSOR_GYRO, SENSOR_MAG
from tests.flight.live_pair import LivePair, ground_station, live_pair, wait_ready_to_arm
from tests.flight.test_gcs_protocols import command, recv
from tests.load import HANG_S

INJECT = M.MAV_CMD_INJECT_FAILURE
TYPICAL = ["--sensors", "typical"]


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LivePair]:
    logs = tmp_path_factory.mktemp("failures")
    with live_pair(logs, extra_autopilot=TYPICAL, extra_plant=TYPICAL) as p:
        yield p


@pytest.fixture(scope="module")
def gcs(pair: LivePair) -> Iterator[mavutil.mavfile]:
    with ground_station(pair) as conn:
        yield conn


def set_param(conn: mavutil.mavfile, name: str, value: int) -> None:
    conn.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_INT32)
    echo = recv(conn, "PARAM_VALUE", 5.0, lambda m: m.param_id == name)
    assert echo is not None, f"no PARAM_VALUE for {name}"


def inject(conn: mavutil.mavfile, unit: int, kind: int, instance: int = 0,
           value: float = 0.0) -> int:
    ack = command(conn, INJECT, unit, kind, instance, value)
    assert ack is not None, f"no COMMAND_ACK for INJECT_FAILURE {unit} {kind} {instance}"
    return int(ack.result)


@pytest.fixture(scope="module")
def enabled(gcs: mavutil.mavfile) -> mavutil.mavfile:
    """SYS_FAILURE_EN 1, after the refusal while it is 0 was seen."""
    assert inject(gcs, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_DENIED
    text = recv(gcs, "STATUSTEXT", 5.0, lambda m: "SYS_FAILURE_EN" in m.text)
    assert text is not None and "disabled" in text.text
    set_param(gcs, "SYS_FAILURE_EN", 1)
    return gcs


def test_refused_while_disabled_then_unsupported_combinations(enabled) -> None:
    for unit, kind, instance in ((M.FAILURE_UNIT_SENSOR_OPTICAL_FLOW, M.FAILURE_TYPE_OFF, 0),
                                 (M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_GARBAGE, 1),
                                 (M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 5),
                                 (M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_SLOW, 0)):
        assert inject(enabled, unit, kind, instance) == M.MAV_RESULT_UNSUPPORTED


def _imu(conn: mavutil.mavfile, n: int) -> list[object]:
    out = []
    for _ in range(n):
        msg = recv(conn, "HIGHRES_IMU", 5.0)
        assert msg is not None, "no HIGHRES_IMU"
        out.append(msg)
    return out


SENSORS = {  # unit -> (fields_updated bits, HIGHRES_IMU fields)
    M.FAILURE_UNIT_SENSOR_ACCEL: (SENSOR_ACCEL, ("xacc", "yacc", "zacc")),
    M.FAILURE_UNIT_SENSOR_GYRO: (SENSOR_GYRO, ("xgyro", "ygyro", "zgyro")),
    M.FAILURE_UNIT_SENSOR_MAG: (SENSOR_MAG, ("xmag", "ymag", "zmag")),
    M.FAILURE_UNIT_SENSOR_BARO: (SENSOR_BARO, ("abs_pressure",)),
}


@pytest.mark.parametrize("unit", list(SENSORS), ids=["accel", "gyro", "mag", "baro"])
def test_imu_sensor_off_and_stuck(enabled, unit: int) -> None:
    bits, fields = SENSORS[unit]
    ack = command(enabled, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HIGHRES_IMU, 20_000)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    live = _imu(enabled, 6)
    assert len({tuple(getattr(m, f) for f in fields) for m in live}) > 1  # noisy when live
    assert inject(enabled, unit, M.FAILURE_TYPE_OFF) == M.MAV_RESULT_ACCEPTED
    assert recv(enabled, "HIGHRES_IMU", 5.0, lambda m: not m.fields_updated & bits)
    assert all(not m.fields_updated & bits for m in _imu(enabled, 5))
    assert inject(enabled, unit, M.FAILURE_TYPE_STUCK) == M.MAV_RESULT_ACCEPTED
    assert recv(enabled, "HIGHRES_IMU", 5.0, lambda m: m.fields_updated & bits == bits)
    stuck = _imu(enabled, 5)
    assert len({tuple(getattr(m, f) for f in fields) for m in stuck}) == 1
    assert all(m.fields_updated & bits == bits for m in stuck)
    assert inject(enabled, unit, M.FAILURE_TYPE_OK) == M.MAV_RESULT_ACCEPTED
    _imu(enabled, 3)
    assert len({tuple(getattr(m, f) for f in fields) for m in _imu(enabled, 6)}) > 1


def test_gps_wrong_stuck_off_and_ok(enabled) -> None:
    def fix() -> object:
        msg = recv(enabled, "GPS_RAW_INT", 5.0)
        assert msg is not None, "no GPS_RAW_INT"
        return msg

    before = fix()
    assert inject(enabled, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_WRONG) == \
        M.MAV_RESULT_ACCEPTED
    shift = GPS_WRONG_OFFSET_M / METRES_PER_DEG_LAT * 1e7
    moved = recv(enabled, "GPS_RAW_INT", 5.0, lambda m: m.lat - before.lat > 0.8 * shift)
    assert moved is not None and moved.lat - before.lat < 1.2 * shift
    assert inject(enabled, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_STUCK) == \
        M.MAV_RESULT_ACCEPTED
    fix()
    stuck = [fix() for _ in range(4)]
    assert len({(m.lat, m.lon, m.alt) for m in stuck}) == 1
    assert len({m.time_usec for m in stuck}) > 1  # still arriving
    assert inject(enabled, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF) == \
        M.MAV_RESULT_ACCEPTED
    recv(enabled, "GPS_RAW_INT", 1.0)  # one already on its way
    assert recv(enabled, "GPS_RAW_INT", 2.0) is None  # no receiver: no fix reported
    status = recv(enabled, "SYS_STATUS", 5.0)
    assert status is not None and not status.onboard_control_sensors_health & \
        M.MAV_SYS_STATUS_SENSOR_GPS
    assert inject(enabled, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OK) == \
        M.MAV_RESULT_ACCEPTED
    back = recv(enabled, "GPS_RAW_INT", 5.0)
    assert back is not None and abs(back.lat - before.lat) < 0.1 * shift


def test_battery_wrong_off_and_ok(enabled) -> None:
    assert recv(enabled, "BATTERY_STATUS", 5.0, lambda m: m.battery_remaining > 90)
    assert inject(enabled, M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_WRONG) == \
        M.MAV_RESULT_ACCEPTED
    assert recv(enabled, "BATTERY_STATUS", 5.0, lambda m: m.battery_remaining == 6)
    assert inject(enabled, M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_OFF) == \
        M.MAV_RESULT_ACCEPTED
    recv(enabled, "BATTERY_STATUS", 1.2)  # one already on its way
    assert recv(enabled, "BATTERY_STATUS", 2.5) is None
    status = recv(enabled, "SYS_STATUS", 5.0)
    assert status is not None and status.battery_remaining == -1
    assert inject(enabled, M.FAILURE_UNIT_SYSTEM_BATTERY, M.FAILURE_TYPE_OK) == \
        M.MAV_RESULT_ACCEPTED
    assert recv(enabled, "BATTERY_STATUS", 5.0, lambda m: m.battery_remaining > 90)


def test_link_off_silences_the_autopilot_and_ok_restores_it(enabled) -> None:
    assert inject(enabled, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, M.FAILURE_TYPE_OFF) == \
        M.MAV_RESULT_ACCEPTED
    recv(enabled, "HEARTBEAT", 0.5)  # what left before the link went quiet
    assert enabled.recv_match(blocking=True, timeout=2.0) is None
    assert enabled.recv_match(blocking=True, timeout=1.0) is None
    ack = command(enabled, INJECT, M.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL, M.FAILURE_TYPE_OK)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert recv(enabled, "HEARTBEAT", 3.0) is not None


def test_motor_off_in_hover_brings_the_vehicle_down(enabled) -> None:
    """Last: it ends the flight. One rotor of four off: no controller here holds it (nor does
    PX4's without CA_FAILURE_MODE), and the failure detector fires."""
    wait_ready_to_arm(enabled, HANG_S)
    ack = command(enabled, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    ack = command(enabled, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan,
                  488.0 + 5.0)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert recv(enabled, "GLOBAL_POSITION_INT", 60.0, lambda m: m.relative_alt > 4000)
    assert inject(enabled, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 1) == \
        M.MAV_RESULT_ACCEPTED
    said = recv(enabled, "STATUSTEXT", 30.0, lambda m: "ttitude failure" in m.text
                or "rash" in m.text)
    assert said is not None, "no attitude failure or crash after a motor went off"
