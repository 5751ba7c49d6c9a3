"""A property-based fuzzer over every ground-station handler (issue 11): commands, offboard
setpoints, the mission protocol, the parameter protocol, the telemetry builders and the log
and FTP servers (nothing outside the log folder ever sent, one reply per request), fed
hypothesis-drawn messages through the real link (loopback sockets) against a real vehicle on
the shared simulation loop. The properties: no handler raises, every command gets exactly one
COMMAND_ACK, and nothing invalid is accepted (an independent oracle below says what is valid).

CI runs ``HSMO_FUZZ_EXAMPLES`` examples per handler (default 100); run many more on demand:

    HSMO_FUZZ_EXAMPLES=20000 .venv/bin/python -m pytest tests/sim/test_gcs_fuzz.py
"""

from __future__ import annotations

import copy
import math
import os
import socket
import struct
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as M

from autopilot.estimation.interface import VehicleEstimate
from autopilot.gcs import ftp as F
from autopilot.gcs.checks import item_limits
from autopilot.gcs.link import Channel, GcsLink, Peer
from autopilot.gcs.logs import LogServer
from autopilot.gcs.missions import MissionServer, validate_for_type
from autopilot.gcs.params.protocol import ParameterServer
from autopilot.gcs.params.table import ParameterTable
from autopilot.gcs.telemetry import STREAMS, VehicleView
from autopilot.gcs.wire import fit
from autopilot.mission.store import MISSION, MISSION_TYPES, MissionStore
from autopilot.settings import FlightSettings
from sitl_common.quaternions import quaternion_from_euler
from tests.sim.test_commander import Flight
from tests.sim.test_gcs_commands import HOME, Station

EXAMPLES = int(os.environ.get("HSMO_FUZZ_EXAMPLES", "100"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
LIMITS = FlightSettings()  # the defaults the vehicles below fly with
INT32 = (-(2**31), 2**31 - 1)

# Values chosen where checks tend to break, mixed with anything a float32 can hold.
SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, 8.0, 90.0, 90.0001, -90.0, 180.0, 180.0001, 500.0,
           1000.0, 1e6, 3e38, -3e38, 2.0**31, 47.397742, 8.545594, 488.0, 988.0, 21196.0,
           math.pi / 2, math.nan, math.inf, -math.inf]
floats = st.one_of(st.sampled_from(SPECIAL), st.floats(width=32))
int32s = st.one_of(st.sampled_from([0, 2**31 - 1, -(2**31), 0x7FF80000, 473977420, 85455940,
                                    950_000_000, -1]), st.integers(*INT32))
commands = st.one_of(st.sampled_from([
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_MISSION_START,
    M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_PREFLIGHT_STORAGE]),
    st.integers(0, 65535))
frames = st.one_of(st.sampled_from([0, 3, 5, 6, 1, 7, 8, 9, 12]), st.integers(0, 255))


# --- oracles: what a valid value is, written from MAVLink and the limits, not from the code ---

def _rel_altitude(value: float, relative: bool) -> float:
    return value if relative else value - HOME.alt_m


def _distance_m(lat: float, lon: float) -> float:
    """Small-distance approximation, enough to tell 1 km from 1.1 km."""
    north = math.radians(lat - HOME.lat_deg) * 6_371_000
    east = math.radians(lon - HOME.lon_deg) * 6_371_000 * math.cos(math.radians(HOME.lat_deg))
    return math.hypot(north, east)


def valid_reposition(msg: M.MAVLink_message, is_int: bool) -> bool:
    if is_int:
        if msg.frame not in (0, 3, 5, 6):
            return False
        unchanged = msg.x == msg.y == 2**31 - 1
        lat, lon = (None, None) if unchanged else (msg.x / 1e7, msg.y / 1e7)
        alt, relative = msg.z, msg.frame in (3, 6)
    else:
        lat = None if math.isnan(msg.param5) else msg.param5
        lon = None if math.isnan(msg.param6) else msg.param6
        alt, relative = msg.param7, False
    if (lat is None) != (lon is None):
        return False
    if lat is not None and lon is not None and not (
            abs(lat) <= 90 and abs(lon) <= 180 and _distance_m(lat, lon) <= 1000 * 1.01):
        return False
    if not math.isnan(alt) and not (
            math.isfinite(alt) and -1e-3 <= _rel_altitude(alt, relative) <= 500 + 1e-3):
        return False
    return not (math.isinf(msg.param1) or math.isinf(msg.param4))


def valid(msg: M.MAVLink_message, is_int: bool) -> bool:
    """Whether a command with these parameters may be accepted at all."""
    c = msg.command
    if c == M.MAV_CMD_DO_REPOSITION:
        return valid_reposition(msg, is_int)
    if c == M.MAV_CMD_NAV_TAKEOFF:
        alt = msg.z if is_int else msg.param7
        relative = is_int and msg.frame in (3, 6)
        return math.isnan(alt) or (math.isfinite(alt)
                                   and -0.5 <= _rel_altitude(alt, relative) <= 500)
    if c == M.MAV_CMD_DO_CHANGE_SPEED:  # MAVLink gives param2 no NaN meaning (issue 22)
        return msg.param2 == -1 or 0.1 <= msg.param2 <= 12.0
    if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
        return msg.param1 in (0.0, 1.0)
    return True


@FUZZ
@given(command=commands, is_int=st.booleans(), frame=frames, params=st.lists(
    floats, min_size=7, max_size=7), x=int32s, y=int32s)
def test_fuzz_commands(hovering: Flight,
                       command: int, is_int: bool, frame: int, params: list[float],
                       x: int, y: int) -> None:
    flight = copy.deepcopy(hovering)
    s = Station(flight)
    try:
        if is_int:
            msg = M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *params[:4], x, y,
                                                params[6])
        else:
            msg = M.MAVLink_command_long_message(1, 1, command, 0, *params)
        received = s.wire(msg)
        result, texts = s.command(msg)  # exactly one ACK, no exception
        if result == M.MAV_RESULT_DENIED:
            assert texts, "a refusal says why"
        if result == M.MAV_RESULT_ACCEPTED:
            assert valid(received, is_int), f"accepted an invalid {received}"
        flight.run(0.02)
        sp = flight.commander.setpoints.setpoint()
        assert all(math.isfinite(v) for v in (*sp.position, *sp.velocity, sp.yaw))
        assert math.hypot(*sp.position[:2]) <= 1000 and -0.5 <= sp.position[2] <= 500
    finally:
        s.close()


def _turn(v: tuple[float, float, float], yaw_ned: float) -> tuple[float, float, float]:
    """Heading frame (forward, right, down) -> NED, written independently of frames.py."""
    c, s = math.cos(yaw_ned), math.sin(yaw_ned)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def valid_offboard(msg: M.MAVLink_message, here_ned, yaw_ned: float) -> bool:
    frame, mask = msg.coordinate_frame, msg.type_mask
    if frame not in (1, 7, 8, 9):
        return False
    p_bits, v_bits = mask & 0b111, (mask >> 3) & 0b111
    if p_bits not in (0, 0b111) or v_bits not in (0, 0b111) or (p_bits and v_bits):
        return False
    if not (mask & (1 << 10)) and math.isinf(msg.yaw):
        return False
    if not p_bits:
        p = (msg.x, msg.y, msg.z)
        if not all(math.isfinite(c) for c in p):
            return False
        if frame == 9:
            p = _turn(p, yaw_ned)
        if frame in (7, 9):
            p = tuple(a + b for a, b in zip(here_ned, p, strict=True))
        if not (math.hypot(p[0], p[1]) <= 1000 * 1.0001 and -500.0001 <= p[2] <= 1e-6):
            return False
    if not v_bits:
        v = (msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(c) for c in v):
            return False
        if frame in (8, 9):
            v = _turn(v, yaw_ned)
        if not (math.hypot(v[0], v[1]) <= 12.0001 and -3.0001 <= v[2] <= 1.5001):
            return False
    return True


@FUZZ
@given(frame=frames, mask=st.one_of(st.sampled_from([0b0000_1101_1100_0111,
                                                     0b0000_1101_1111_1000,
                                                     0b0000_1001_1100_0000, 0]),
                                    st.integers(0, 0xFFFF)),
       values=st.lists(floats, min_size=7, max_size=7))
def test_fuzz_offboard(hovering: Flight, frame: int, mask: int,  # noqa: F811
                       values: list[float]) -> None:
    flight = copy.deepcopy(hovering)
    s = Station(flight)
    try:
        msg = M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, mask, *values[:6], 0, 0, 0, values[6], 0)
        received = s.wire(msg)
        state = flight.stack.state
        assert state is not None
        here = (state.position[0], -state.position[1], -state.position[2])
        refusals = s.offboard(frame, mask, tuple(values[:3]), tuple(values[3:6]), values[6])
        accepted = not refusals
        if accepted:
            assert valid_offboard(received, here, -state.euler[2]), f"accepted {received}"
        flight.run(0.02)
        sp = flight.commander.setpoints.setpoint()
        assert all(math.isfinite(v) for v in (*sp.position, *sp.velocity, sp.yaw))
    finally:
        s.close()


# --- the mission protocol: any sequence of messages from two stations ------------------------

def mission_messages() -> st.SearchStrategy[M.MAVLink_message]:
    kinds = st.one_of(st.sampled_from(MISSION_TYPES), st.integers(0, 255))
    item = st.builds(
        lambda seq, frame, cmd, cur, p, x, y, z, t: M.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, cur, 1, *p, x, y, z, t),
        st.integers(0, 5), frames, st.sampled_from([16, 17, 19, 20, 21, 22, 178, 183, 5001,
                                                    5003, 5100]),
        st.integers(0, 2), st.lists(floats, min_size=4, max_size=4), int32s, int32s, floats,
        kinds)
    legacy = st.builds(lambda seq, frame, cmd, p, z, t: M.MAVLink_mission_item_message(
        1, 1, seq, frame, cmd, 0, 1, *p, z, t), st.integers(0, 5), frames,
        st.sampled_from([16, 22, 21]), st.lists(floats, min_size=6, max_size=6), floats, kinds)
    return st.one_of(
        st.builds(lambda n, t: M.MAVLink_mission_count_message(1, 1, n, t),
                  st.one_of(st.integers(0, 6), st.integers(0, 65535)), kinds),
        item, item, item, legacy,
        st.builds(lambda s, t: M.MAVLink_mission_request_int_message(1, 1, s, t),
                  st.integers(0, 65535), kinds),
        st.builds(lambda t: M.MAVLink_mission_request_list_message(1, 1, t), kinds),
        st.builds(lambda r, t: M.MAVLink_mission_ack_message(1, 1, r, t),
                  st.integers(0, 255), kinds),
        st.builds(lambda t: M.MAVLink_mission_clear_all_message(1, 1, t), kinds),
        st.builds(lambda s: M.MAVLink_mission_set_current_message(1, 1, s),
                  st.integers(0, 65535)),
    )


@pytest.fixture
def sink() -> Iterator[socket.socket]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    yield sock
    sock.close()


def drain(sock: socket.socket) -> None:
    try:
        while sock.recv(65535):
            pass
    except BlockingIOError:
        pass


@FUZZ
@given(steps=st.lists(st.tuples(st.booleans(), mission_messages(), st.floats(0, 3)),
                      max_size=40))
def test_fuzz_mission_protocol(sink: socket.socket, steps) -> None:
    link = GcsLink([Channel("gcs", None)])
    store = MissionStore()
    server = MissionServer(store, link, limits=lambda i: item_limits(i, HOME, LIMITS))
    stations = [Peer("gcs", sink.getsockname(), 255, 190), Peer("gcs", sink.getsockname(),
                                                                66, 190)]
    sender = M.MAVLink(None, srcSystem=255, srcComponent=190)
    now = 0.0
    try:
        for second, msg, dt in steps:
            (received,) = M.MAVLink(None).parse_buffer(msg.pack(sender))
            now += dt
            server.handle(received, stations[second], now)
            server.tick(now)
            for kind in MISSION_TYPES:  # nothing stored that the vehicle would refuse
                for seq, stored in enumerate(store.items(kind)):
                    assert stored.seq == seq
                    assert validate_for_type(stored, kind) is None
                    if kind == MISSION:
                        assert item_limits(stored, HOME, LIMITS) is None
            drain(sink)
    finally:
        link.close()


# --- the parameter protocol ------------------------------------------------------------------

@FUZZ
@given(sets=st.lists(st.tuples(
    st.one_of(st.sampled_from(ParameterTable().names()), st.binary(max_size=16)),
    floats, st.integers(0, 12)), max_size=20))
def test_fuzz_parameters(sink: socket.socket, sets) -> None:
    link = GcsLink([Channel("gcs", None)])
    table = ParameterTable()
    server = ParameterServer(table, link)
    peer = Peer("gcs", sink.getsockname(), 255, 190)
    sender = M.MAVLink(None, srcSystem=255, srcComponent=190)
    try:
        for name, value, ptype in sets:
            raw = name.encode() if isinstance(name, str) else name
            msg = M.MAVLink_param_set_message(1, 1, raw, value, ptype)
            (received,) = M.MAVLink(None).parse_buffer(msg.pack(sender))
            server.handle(received, peer)
            read = M.MAVLink_param_request_read_message(1, 1, raw, int(value)
                                                        if math.isfinite(value)
                                                        and abs(value) < 2**15 else -1)
            (received,) = M.MAVLink(None).parse_buffer(read.pack(sender))
            server.handle(received, peer)
            for n in table.names():  # every value still within its declaration
                assert table.check(n, table.get(n)) is None, n
            drain(sink)
        FlightSettings(**{f: getattr(table.settings(), f)
                          for f in FlightSettings.__dataclass_fields__})  # still valid
    finally:
        link.close()


# --- the log folder: MAVLink FTP and the log protocol ----------------------------------------

SECRET = b"SECRET-OUTSIDE-THE-LOG-FOLDER"
path_parts = st.sampled_from(["", ".", "..", "flight.ulg", "sub", "out", "link.ulg",
                              "fs", "microsd", "log", "secret.txt", "a" * 120])
paths = st.one_of(st.lists(path_parts, max_size=8).map(lambda p: "/".join(p).encode()),
                  st.binary(max_size=239))
ftp_requests = st.tuples(
    st.one_of(st.sampled_from([0, 1, 2, 3, 4, 5, 14, 15]), st.integers(0, 255)),  # opcode
    st.integers(0, 5), st.integers(0, 255), st.integers(0, 2**32 - 1),  # session, size, ofs
    paths, st.booleans(), st.floats(0, 20))  # path, NUL-terminated, dt


@FUZZ
@given(requests=st.lists(ftp_requests, max_size=30))
def test_fuzz_ftp_and_logs(sink: socket.socket, tmp_path: Path, requests) -> None:
    root = tmp_path / "log"
    if not root.exists():
        (root / "sub").mkdir(parents=True)
        (root / "flight.ulg").write_bytes(b"ULog" * 700)
        (root / "sub" / "old.ulg").write_bytes(b"old" * 50)
        (tmp_path / "secret.txt").write_bytes(SECRET)
        (root / "link.ulg").symlink_to(tmp_path / "secret.txt")
        (root / "out").symlink_to(tmp_path)
    link = GcsLink([Channel("gcs", None)])
    server, logs = F.FtpServer(root, link), LogServer(root, link)
    peer = Peer("gcs", sink.getsockname(), 255, 190)
    parser = M.MAVLink(None)
    now = 0.0
    try:
        for opcode, session, size, offset, path, terminated, dt in requests:
            data = path + b"\0" if terminated else path
            payload = struct.pack("<HBBBBBxI", 1, session, opcode, size, 0, 0, offset) + data
            msg = M.MAVLink_file_transfer_protocol_message(0, 1, 1,
                                                           list(payload[:251].ljust(251, b"\0")))
            now += dt
            server.handle(msg, peer, now)
            for _ in range(3):
                server.tick(now)
                logs.tick(now)
            replies = [bytes(m.payload) for m in _received(sink, parser)
                       if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
            if opcode != F.BURST_READ:
                assert [r[5] for r in replies if r[0:2] == b"\x02\x00"] == [opcode]  # one reply
            assert not any(SECRET in r for r in replies)
            for s in server.sessions.values():  # every open file is a file inside the folder
                real = os.path.realpath(f"/proc/self/fd/{s.file.fileno()}")
                assert real.startswith(str(root.resolve()) + os.sep)
        logs.handle(M.MAVLink_log_request_list_message(1, 1, 0, 0xFFFF), peer)
        logs.tick(now + 1)
        assert {log.path.name for log in logs.logs or []} == {"flight.ulg", "old.ulg"}
    finally:
        server.close()
        link.close()


def _received(sink: socket.socket, parser: M.MAVLink) -> list[M.MAVLink_message]:
    out: list[M.MAVLink_message] = []
    try:
        while True:
            out += parser.parse_buffer(sink.recv(65535)) or []
    except BlockingIOError:
        pass
    return out


# --- telemetry builders with any state -------------------------------------------------------

@FUZZ
@given(values=st.lists(st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e300]),
                                 st.floats()), min_size=10, max_size=10))
def test_fuzz_telemetry_builders(hovering: Flight, values: list[float]) -> None:  # noqa: F811
    stack = copy.deepcopy(hovering).stack
    yaw = values[6]
    q = quaternion_from_euler(0, 0, yaw) if math.isfinite(yaw) else (yaw,) * 4
    stack.state = VehicleEstimate(1, tuple(values[0:3]), tuple(values[3:6]), q,
                                  (values[7], values[8], yaw), (values[9],) * 3)
    stack.rotor_fraction = values[9]
    view = VehicleView(HOME, stack)
    for builder, _ in STREAMS.values():
        msg = builder(view)  # must not raise
        if msg is not None and fit(msg):
            M.MAVLink(None).decode(bytearray(msg.pack(M.MAVLink(None, 1, 1))))


# --- issue 22: the signed link's door -----------------------------------------------------

SIGNING_KEY = bytes(range(32))
UNSIGNED_OK = [M.MAVLink_radio_status_message(200, 190, 100, 90, 80, 0, 0),
               M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
               M.MAVLink_command_long_message(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0)]


@pytest.fixture(scope="module")
def signed_key_file(tmp_path_factory: pytest.TempPathFactory):
    path = tmp_path_factory.mktemp("signing") / "signing.key"
    path.write_text(SIGNING_KEY.hex() + "\n")
    path.chmod(0o600)
    return path


@FUZZ
@given(frames_=st.lists(st.tuples(st.sampled_from(range(len(UNSIGNED_OK))),
                                  st.sampled_from(["none", "good", "junk", "flag only"]),
                                  st.integers(0, 255), st.integers(0, 2**47)),
                        min_size=1, max_size=6),
       signing_on=st.booleans())
def test_fuzz_signed_link_door(signed_key_file, frames_, signing_on: bool) -> None:
    """Frames unsigned, well signed, signed with junk, or with only the signed flag set: with
    signing on, only a well-signed message makes its sender a peer (the unsigned exceptions
    such as RADIO_STATUS never do); with it off, a frame with the signed flag is dropped."""
    from autopilot.gcs.signing import Signing

    signing = Signing(signed_key_file) if signing_on else None
    link = GcsLink([Channel("gcs", None)], signing=signing)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    try:
        trusted = False
        for index, how, link_id, stamp in frames_:
            mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
            if how in ("good", "junk"):
                mav.signing.secret_key = SIGNING_KEY if how == "good" else bytes(32)
                mav.signing.sign_outgoing = True
                mav.signing.link_id = link_id
                mav.signing.timestamp = max(stamp, signing.state.timestamp + 1
                                            if signing else stamp)
            data = bytearray(UNSIGNED_OK[index].pack(mav))
            if how == "flag only":
                data[2] |= M.MAVLINK_IFLAG_SIGNED
            client.sendto(bytes(data), link.channels["gcs"].address)
            trusted |= how == ("good" if signing_on else "none")  # the only ones heard
            before = link.stats.datagrams_in
            for _ in range(100):
                got = link.poll()
                if link.stats.datagrams_in > before:
                    break
            for msg, _ in got:
                assert not (msg.get_signed() and not signing_on), "a signed frame read unsigned"
        assert bool(link.channels["gcs"].peers) == trusted
    finally:
        client.close()
        link.close()
