"""The ground-station face with a scripted pymavlink client against the running pair
(two OS processes, lockstep): identity, telemetry, commands, parameters, the mission protocol's
edge cases, offboard, and a second client on the same port."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from autopilot.mission.files import load_mission
from tests.flight.live_pair import LivePair, ground_station, live_pair, sent_at
from tests.load import HANG_S

ROOT = Path(__file__).resolve().parents[2]
SQUARE = ROOT / "missions" / "plans" / "takeoff_square_land.waypoints"
SURVEY = ROOT / "missions" / "plans" / "survey.plan"


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LivePair]:
    logs = tmp_path_factory.mktemp("gcs")
    extra = ["--mission", str(SQUARE), "--params", str(logs / "params.txt")]
    with live_pair(logs, extra_autopilot=extra) as p:
        yield p


@pytest.fixture(scope="module")
def gcs(pair: LivePair) -> Iterator[mavutil.mavfile]:
    with ground_station(pair) as conn:
        yield conn


def vehicle_address(conn: mavutil.mavfile) -> tuple[str, int]:
    """The vehicle's ground-station socket, as a udpin connection saw it."""
    assert len(conn.clients) == 1, conn.clients
    return next(iter(conn.clients))


def recv(conn: mavutil.mavfile, kind: str | list[str], timeout: float = 5.0, cond=None):
    """The next message of a type (matching ``cond``), or None after ``timeout`` wall seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and (cond is None or cond(msg)):
            return msg
    return None


def command(conn, cmd: int, *params: float, timeout: float = 5.0):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return recv(conn, "COMMAND_ACK", timeout, lambda m: m.command == cmd)


def test_identity_and_px4_mode_encoding(gcs) -> None:
    hb = recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.get_srcSystem() == 1
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert (hb.custom_mode >> 16) & 0xFF == 4 and (hb.custom_mode >> 24) & 0xFF == 3  # AUTO.LOITER
    assert gcs.flightmode == "LOITER"  # pymavlink's own PX4 decoding


def test_telemetry_streams(gcs) -> None:
    wanted = ["SYS_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
              "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "EXTENDED_SYS_STATE",
              "VFR_HUD", "BATTERY_STATUS", "SYSTEM_TIME", "MISSION_CURRENT"]
    seen: dict[str, object] = {}
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and len(seen) < len(wanted):
        msg = gcs.recv_match(type=wanted, blocking=True, timeout=0.5)
        if msg is not None:
            seen.setdefault(msg.get_type(), msg)
    assert set(seen) == set(wanted), f"missing {set(wanted) - set(seen)}"
    g = seen["GLOBAL_POSITION_INT"]
    assert abs(g.lat * 1e-7 - 47.397742) < 1e-5 and abs(g.lon * 1e-7 - 8.545594) < 1e-5
    assert abs(g.relative_alt) < 50  # mm: on the ground
    assert seen["GPS_RAW_INT"].fix_type == 3
    assert seen["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    s = seen["SYS_STATUS"]
    gyro_accel = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    assert s.onboard_control_sensors_health & gyro_accel == gyro_accel
    assert 0 < s.battery_remaining <= 100
    assert seen["MISSION_CURRENT"].total == len(load_mission(SQUARE).items)


def test_autopilot_version_and_capabilities(gcs) -> None:
    ack = command(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert ack.target_system == 255 and ack.target_component == 190  # addressed to the asker
    v = recv(gcs, "AUTOPILOT_VERSION")
    assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert v.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


def test_unknown_command_is_unsupported_not_silence(gcs) -> None:
    ack = command(gcs, M.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED


def test_refused_modes_say_why(gcs) -> None:
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ack = command(gcs, M.MAV_CMD_DO_SET_MODE, base, 6, 0)  # Offboard without a setpoint stream
    assert ack.result == M.MAV_RESULT_DENIED
    text = recv(gcs, "STATUSTEXT", cond=lambda m: "Offboard" in m.text)
    assert text is not None and "setpoint" in text.text
    ack = command(gcs, M.MAV_CMD_DO_SET_MODE, base, 1, 0)  # Manual: no RC here
    assert ack.result == M.MAV_RESULT_DENIED
    assert recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1).custom_mode == (
        (4 << 16) | (3 << 24))


def test_set_message_interval_changes_the_rate(gcs) -> None:
    ack = command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, 20_000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    time.sleep(0.2)
    gcs.recv_match(type="NOPE", blocking=False)
    count, start = 0, time.monotonic()
    while time.monotonic() - start < 1.0:
        if gcs.recv_match(type="VFR_HUD", blocking=True, timeout=0.1):
            count += 1
    assert count > 25  # 50 Hz asked; the default is 4 Hz
    ack = command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, 99999, 1000)  # no such message
    assert ack.result != M.MAV_RESULT_ACCEPTED
    command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, 0)  # default again


def test_timesync_and_ping(gcs) -> None:
    gcs.mav.timesync_send(0, 123456789)
    ts = recv(gcs, "TIMESYNC", cond=lambda m: m.ts1 == 123456789 and m.tc1 != 0)
    assert ts is not None
    gcs.mav.ping_send(42, 7, 0, 0)
    ping = recv(gcs, "PING", cond=lambda m: m.seq == 7)
    assert ping is not None and ping.target_system == 255 and ping.time_usec == 42


def test_out_of_range_parameter_is_refused_and_unchanged(gcs) -> None:
    gcs.mav.param_request_read_send(1, 1, b"HSMO_LPO_X", -1)
    before = recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "HSMO_LPO_X")
    assert before is not None
    flown = before.param_value  # the scenario's gain file's l_po x (live.toml: 14)
    assert flown == pytest.approx(14.0)
    gcs.mav.param_set_send(1, 1, b"HSMO_LPO_X", 1e9, M.MAV_PARAM_TYPE_REAL32)
    echo = recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "HSMO_LPO_X")
    assert echo.param_value == pytest.approx(flown)
    text = recv(gcs, "STATUSTEXT", cond=lambda m: "HSMO_LPO_X" in m.text)
    assert text is not None and "range" in text.text
    gcs.mav.param_set_send(1, 1, b"HSMO_LPO_X", 25.0, M.MAV_PARAM_TYPE_REAL32)
    after = recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "HSMO_LPO_X")
    assert after.param_value == pytest.approx(25.0)
    gcs.mav.param_set_send(1, 1, b"HSMO_LPO_X", flown, M.MAV_PARAM_TYPE_REAL32)
    assert recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "HSMO_LPO_X"
                and m.param_value == pytest.approx(flown)) is not None


def test_parameters_save_to_and_load_from_a_file(gcs, pair: LivePair) -> None:
    path = pair.log_dir / "params.txt"
    gcs.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 4.0, M.MAV_PARAM_TYPE_REAL32)
    assert recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "MPC_XY_CRUISE") is not None
    ack = command(gcs, M.MAV_CMD_PREFLIGHT_STORAGE, 1)  # save
    assert ack.result == M.MAV_RESULT_ACCEPTED
    text = path.read_text()
    assert "MPC_XY_CRUISE\t4" in text and "HSMO_LPO_X" in text
    gcs.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 6.0, M.MAV_PARAM_TYPE_REAL32)
    assert recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "MPC_XY_CRUISE"
                and m.param_value == pytest.approx(6.0)) is not None
    ack = command(gcs, M.MAV_CMD_PREFLIGHT_STORAGE, 0)  # load: back to the saved 4 m/s
    assert ack.result == M.MAV_RESULT_ACCEPTED
    gcs.mav.param_request_read_send(1, 1, b"MPC_XY_CRUISE", -1)
    assert recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "MPC_XY_CRUISE"
                and m.param_value == pytest.approx(4.0)) is not None
    gcs.mav.param_set_send(1, 1, b"MPC_XY_CRUISE", 5.0, M.MAV_PARAM_TYPE_REAL32)


def _download(conn) -> list:
    conn.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    count = recv(conn, "MISSION_COUNT")
    assert count is not None
    items = []
    for seq in range(count.count):
        conn.mav.mission_request_int_send(1, 1, seq, M.MAV_MISSION_TYPE_MISSION)
        item = recv(conn, "MISSION_ITEM_INT", cond=lambda m, s=seq: m.seq == s)
        assert item is not None, f"no item {seq}"
        items.append(item)
    conn.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)
    return items


def _same_items(downloaded, file_items) -> None:
    assert len(downloaded) == len(file_items)
    for got, want in zip(downloaded, file_items, strict=True):
        assert (got.seq, got.frame, got.command, got.x, got.y) == (
            want.seq, want.frame, want.command, want.x, want.y)
        for a, b in ((got.param1, want.param1), (got.param2, want.param2),
                     (got.param3, want.param3), (got.param4, want.param4), (got.z, want.z)):
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, abs=1e-6)


def test_mission_loaded_from_file_downloads_as_the_file(gcs) -> None:
    _same_items(_download(gcs), load_mission(SQUARE).items)


def test_upload_with_a_lost_request_and_a_duplicate_item(gcs) -> None:
    items = load_mission(SURVEY).items
    gcs.mav.mission_count_send(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
    lost_once = duplicated = False
    started = time.monotonic()
    while True:
        msg = recv(gcs, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 10)
        assert msg is not None, "the vehicle stopped asking"
        if msg.get_type() == "MISSION_ACK":
            assert msg.type == M.MAV_MISSION_ACCEPTED
            break
        if msg.seq == 1 and not lost_once:
            lost_once = True  # pretend this request was lost: the vehicle must ask again
            t_lost = time.monotonic()
            continue
        if msg.seq == 1:
            assert time.monotonic() - t_lost > 0.5  # re-sent after its timeout
        item = items[msg.seq].to_message(1, 1)
        gcs.mav.send(item)
        if msg.seq == 2 and not duplicated:
            duplicated = True
            gcs.mav.send(item)  # the same item twice: the second is ignored
        assert time.monotonic() - started < 30
    assert lost_once and duplicated
    _same_items(_download(gcs), items)


def test_an_unflyable_item_is_refused_and_the_mission_kept(gcs) -> None:
    before = _download(gcs)
    good = load_mission(SQUARE).items
    gcs.mav.mission_count_send(1, 1, 2, M.MAV_MISSION_TYPE_MISSION)
    req = recv(gcs, "MISSION_REQUEST_INT", cond=lambda m: m.seq == 0)
    assert req is not None
    gcs.mav.send(good[0].to_message(1, 1))
    recv(gcs, "MISSION_REQUEST_INT", cond=lambda m: m.seq == 1)
    bad = M.MAVLink_mission_item_int_message(1, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                             M.MAV_CMD_DO_SET_SERVO, 0, 1, 1, 1500, 0, 0,
                                             473977420, 85455940, 10.0)
    gcs.mav.send(bad)
    ack = recv(gcs, "MISSION_ACK")
    assert ack is not None and ack.type == M.MAV_MISSION_UNSUPPORTED
    after = _download(gcs)
    assert [(m.seq, m.command, m.x, m.y) for m in after] == [
        (m.seq, m.command, m.x, m.y) for m in before]


def test_fence_and_rally_download_empty(gcs) -> None:
    for kind in (M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY):
        gcs.mav.mission_request_list_send(1, 1, kind)
        count = recv(gcs, "MISSION_COUNT", cond=lambda m, k=kind: m.mission_type == k)
        assert count is not None and count.count == 0


def test_second_client_on_the_same_port(gcs, pair: LivePair) -> None:
    """Another client talks to the vehicle's ground-station socket from its own port: it gets
    telemetry too, and replies go to whoever asked."""
    hb = recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert hb is not None
    host, port = vehicle_address(gcs)
    other = mavutil.mavlink_connection(f"udpout:{host}:{port}",
                                       source_system=254, source_component=191)
    try:
        other.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        ack = command(other, M.MAV_CMD_DO_SET_SERVO)
        assert ack is not None and ack.target_system == 254 and ack.target_component == 191
        assert recv(other, "ATTITUDE") is not None  # now a peer: it gets telemetry
        gcs_ack = recv(gcs, "COMMAND_ACK", timeout=1.0,
                       cond=lambda m: m.command == M.MAV_CMD_DO_SET_SERVO)
        assert gcs_ack is None or gcs_ack.target_system == 254  # addressed to the asker
    finally:
        other.close()


def test_malformed_datagrams_to_the_gcs_socket_change_nothing(gcs) -> None:
    hb = recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for payload in (b"\xfd\x05garbage", b"", b"\xfe" * 30):
        junk.sendto(payload, vehicle_address(gcs))
    junk.close()
    assert hb is not None
    ack = command(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == M.MAV_RESULT_ACCEPTED


@contextmanager
def streaming_setpoints(conn, target, mask: int, hz: float = 100.0) -> Iterator[None]:
    """Stream SET_POSITION_TARGET_LOCAL_NED from a thread at ``hz`` (wall clock), as an
    offboard API client does, until the block ends."""
    def send() -> None:
        conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask,
                                                    *target, 0, 0, 0, 0, 0, 0, 0, 0)

    with sent_at(hz, send):
        yield


def test_arm_takeoff_offboard_and_loss_of_stream(gcs) -> None:
    # COM_OF_LOSS_T counts simulated time, as PX4's does in lockstep, while the client streams
    # on the wall clock: at N times real time a stream at f Hz arrives every N/f simulated
    # seconds. 100 Hz and 2 s keep a margin up to 200x real time.
    gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.0, M.MAV_PARAM_TYPE_REAL32)
    assert recv(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "COM_OF_LOSS_T"
                and m.param_value == 2.0) is not None
    ack = command(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    ack = command(gcs, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 488.0 + 4)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    up = recv(gcs, "LOCAL_POSITION_NED", 40, lambda m: m.z < -3.9)
    assert up is not None, "did not climb to 4 m"
    mask = 0b0000_1111_1111_1000  # position only, no yaw
    target = (3.0, 2.0, -4.0)  # NED: 3 m north, 2 m east, 4 m up
    with streaming_setpoints(gcs, target, mask):
        time.sleep(0.2)
        ack = command(gcs, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        arrived = recv(gcs, "LOCAL_POSITION_NED", 40,
                       lambda m: math.dist((m.x, m.y, m.z), target) < 0.1)
    assert arrived is not None, "offboard target not reached"
    lost = recv(gcs, "STATUSTEXT", 10, lambda m: "Offboard setpoints lost" in m.text)
    assert lost is not None  # the stream stopped: the vehicle says so and holds
    hb = recv(gcs, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert (hb.custom_mode >> 16) & 0xFF == 4 and (hb.custom_mode >> 24) & 0xFF == 3
    # DO_REPOSITION (COMMAND_INT, global): 4 m south-west of home at 6 m above it
    lat = round((47.397742 - 4 / 111_195) * 1e7)
    lon = round((8.545594 - 4 / (111_195 * math.cos(math.radians(47.397742)))) * 1e7)
    gcs.mav.command_int_send(1, 1, M.MAV_FRAME_GLOBAL, M.MAV_CMD_DO_REPOSITION, 0, 0,
                             -1, 0, 0, math.nan, lat, lon, 488.0 + 6)
    ack = recv(gcs, "COMMAND_ACK", 5, lambda m: m.command == M.MAV_CMD_DO_REPOSITION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    there = recv(gcs, "LOCAL_POSITION_NED", 40,
                 lambda m: math.dist((m.x, m.y, m.z), (-4.0, -4.0, -6.0)) < 0.15)
    assert there is not None, "reposition target not reached"
    ack = command(gcs, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    disarmed = recv(gcs, "HEARTBEAT", 90, lambda m: m.get_srcComponent() == 1
                    and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    assert disarmed is not None, "did not return, land and disarm"
    pos = recv(gcs, "LOCAL_POSITION_NED")
    assert math.hypot(pos.x, pos.y) < 0.3 and abs(pos.z) < 0.05


def test_free_run_at_1x_moves_in_real_time(tmp_path: Path) -> None:
    """What a person watching in a ground station needs: simulated time keeps wall time."""
    with live_pair(tmp_path, free_run=True, speed=1.0) as p:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{p.gcs_port}", source_system=255)
        try:
            assert conn.wait_heartbeat(timeout=HANG_S)
            first = recv(conn, "SYSTEM_TIME", 5, lambda m: m.time_boot_ms > 0)
            wall0 = time.monotonic()
            time.sleep(3.0)
            while conn.recv_match(blocking=False) is not None:
                pass  # drop what queued up while we slept: only a fresh SYSTEM_TIME counts
            last = recv(conn, "SYSTEM_TIME", 5)
            wall = time.monotonic() - wall0
        finally:
            conn.close()
    sim = (last.time_boot_ms - first.time_boot_ms) / 1000
    assert sim == pytest.approx(wall, rel=0.15)


def test_one_command_ack_per_command_and_the_version_hash(gcs) -> None:
    """Each COMMAND_LONG is answered by exactly one COMMAND_ACK (MAVSDK sends REQUEST_MESSAGE
    for AUTOPILOT_VERSION twice on connect, 0.2 s apart, both confirmation 0: two commands,
    two ACKs, as PX4), and AUTOPILOT_VERSION carries the git hash, not NUL bytes."""
    gcs.recv_match(blocking=False)  # drain what is queued
    while gcs.recv_match(blocking=False) is not None:
        pass
    for msg_id in (M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, M.MAVLINK_MSG_ID_HOME_POSITION):
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)
        acks, versions = [], []
        deadline = time.monotonic() + 2.0  # MAVSDK's command timeout is 0.5 s: 4 of them
        while time.monotonic() < deadline:
            msg = gcs.recv_match(type=["COMMAND_ACK", "AUTOPILOT_VERSION"], blocking=True,
                                 timeout=0.2)
            if msg is not None and msg.get_type() == "COMMAND_ACK":
                acks.append(msg)
            elif msg is not None:
                versions.append(msg)
        assert [(a.command, a.result) for a in acks] == [(M.MAV_CMD_REQUEST_MESSAGE,
                                                          M.MAV_RESULT_ACCEPTED)]
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            assert len(versions) == 1
            custom = bytes(versions[0].flight_custom_version)
            assert custom != b"\0" * 8 and len(custom[::-1].hex()) == 16
