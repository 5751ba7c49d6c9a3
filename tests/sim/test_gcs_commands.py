"""Commands and offboard setpoints from a ground station, through the real link (loopback
sockets, pymavlink on both ends) to a vehicle flying on the shared simulation loop: PX4's
DO_REPOSITION semantics (yaw in radians, frames, INT32_MAX / NaN unchanged), body-frame
offboard, and every hostile command of issue 11 refused with MAV_RESULT_DENIED and a reason,
the vehicle flying on where it was."""

from __future__ import annotations

import math
import socket
import time
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.commander.commander import Mode
from autopilot.gcs.commands import CommandHandler
from autopilot.gcs.link import Channel, GcsLink, Peer
from autopilot.gcs.telemetry import Telemetry, VehicleView
from sitl_common.quaternions import euler_from_quaternion, wrap_pi
from tests.sim.inprocess import SCENARIO, Flight

HOME = SCENARIO.home
INT32_MAX = 2**31 - 1
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAN = math.nan
BODY_VELOCITY = 0b0000_1101_1100_0111  # MAVSDK set_velocity_body: velocity only, no yaw
POSITION_ONLY = 0b0000_1101_1111_1000  # position, no yaw


class Station:
    """A pymavlink ground station on a real socket, talking to the vehicle's command handler
    through a real GcsLink."""

    def __init__(self, flight: Flight) -> None:
        self.flight = flight
        self.link = GcsLink([Channel("gcs", None)])
        self.client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client.bind(("127.0.0.1", 0))
        self.client.setblocking(False)  # loopback delivers before sendto returns
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.link.channels["gcs"].peers.clear()
        self.client.sendto(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(self.mav),
                           self.link.channels["gcs"].address)
        while not self.link.poll():
            time.sleep(0.001)
        self.peer = Peer("gcs", self.client.getsockname(), 255, 190)
        view = VehicleView(HOME, flight.stack)
        self.handler = CommandHandler(flight.commander, Telemetry(view), self.link, HOME)

    def close(self) -> None:
        self.client.close()
        self.link.close()

    def wire(self, msg: M.MAVLink_message) -> M.MAVLink_message:
        """``msg`` as the vehicle receives it (packed and parsed: float32 fields)."""
        (parsed,) = M.MAVLink(None).parse_buffer(msg.pack(self.mav))
        return parsed

    def replies(self) -> list[M.MAVLink_message]:
        parser, out = M.MAVLink(None), []
        while True:
            try:
                out.extend(parser.parse_buffer(self.client.recv(65535)) or [])
            except BlockingIOError:
                return out

    def command(self, msg: M.MAVLink_message) -> tuple[int, list[str]]:
        """The COMMAND_ACK result (exactly one) and the STATUSTEXTs that came with it."""
        self.handler.handle_command(self.wire(msg), self.peer)
        replies = self.replies()
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == msg.command
        return acks[0].result, texts(replies)

    def offboard(self, frame: int, mask: int, xyz=(0.0, 0.0, 0.0), vxyz=(0.0, 0.0, 0.0),
                 yaw: float = 0.0) -> list[str]:
        msg = M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, frame, mask, *xyz, *vxyz, 0, 0, 0, yaw, 0)
        self.handler.handle_offboard(self.wire(msg), self.peer, self.flight.commander.t)
        return texts(self.replies())


def texts(replies: list[M.MAVLink_message]) -> list[str]:
    """The STATUSTEXTs among ``replies``, chunks of one text (same id) joined."""
    joined: dict[tuple[int, int], str] = {}
    for k, m in enumerate(r for r in replies if r.get_type() == "STATUSTEXT"):
        key = (m.id, 0) if m.id else (0, k)
        joined[key] = joined.get(key, "") + m.text
    return list(joined.values())


def long(command: int, *params: float) -> M.MAVLink_message:
    p = [*params] + [0.0] * (7 - len(params))
    return M.MAVLink_command_long_message(1, 1, command, 0, *p)


def reposition_int(frame: int, x: int, y: int, z: float, yaw: float = NAN,
                   speed: float = -1) -> M.MAVLink_message:
    return M.MAVLink_command_int_message(1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0,
                                         speed, 1, 0, yaw, x, y, z)


def yaw_of(f: Flight) -> float:
    return euler_from_quaternion(f.plant.body.state.attitude)[2]


def test_reposition_yaw_is_in_radians(station: Station, flying: Flight) -> None:
    """MAVSDK goto_location(yaw=90 deg) sends param4 = pi/2 (NED yaw: east)."""
    result, _ = station.command(long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.pi / 2,
                                     NAN, NAN, NAN))
    assert result == M.MAV_RESULT_ACCEPTED
    flying.run(6)
    assert wrap_pi(yaw_of(flying) - (-math.pi / 2)) == pytest.approx(0.0, abs=0.02)  # NWU
    assert flying.position == pytest.approx((0.0, 0.0, 10.0), abs=0.1)  # NaN: unchanged


def test_qgc_pause_stops_ahead_instead_of_flying_back(station: Station, flying: Flight) -> None:
    """QGroundControl's pause is DO_REPOSITION with every coordinate NaN: the vehicle brakes
    and holds where it comes to rest, within the tilt limit, not back where it was paused."""
    north = round((HOME.lat_deg + math.degrees(60.0 / 6_378_137.0)) * 1e7)
    result, _ = station.command(reposition_int(M.MAV_FRAME_GLOBAL_INT, north,
                                               round(HOME.lon_deg * 1e7), HOME.alt_m + 10.0))
    assert result == M.MAV_RESULT_ACCEPTED
    assert flying.run(30, until=lambda: flying.speed() > 4.0)
    paused_at = flying.position[0]
    result, texts_ = station.command(long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN))
    assert result == M.MAV_RESULT_ACCEPTED
    flying.run(8)
    assert flying.speed() < 0.05
    assert flying.position[0] > paused_at + 1.0  # braked forward, did not fly back
    assert math.degrees(flying.max_tilt) < math.degrees(flying.commander.settings.tilt_max)


def test_command_int_relative_altitude_and_int32_max_unchanged(station: Station,
                                                               flying: Flight) -> None:
    result, _ = station.command(reposition_int(REL, INT32_MAX, INT32_MAX, 8.0))
    assert result == M.MAV_RESULT_ACCEPTED
    flying.run(6)
    assert flying.position == pytest.approx((0.0, 0.0, 8.0), abs=0.05)  # not 8 m AMSL


def test_command_int_amsl_frame_and_a_coordinate(station: Station, flying: Flight) -> None:
    north = 6.0  # m
    lat = round((HOME.lat_deg + math.degrees(north / 6_378_137.0)) * 1e7)
    lon = round(HOME.lon_deg * 1e7)
    result, _ = station.command(reposition_int(M.MAV_FRAME_GLOBAL_INT, lat, lon,
                                               HOME.alt_m + 12.0))
    assert result == M.MAV_RESULT_ACCEPTED
    flying.run(8)
    assert flying.position == pytest.approx((north, 0.0, 12.0), abs=0.1)


def test_command_long_altitude_is_amsl(station: Station, flying: Flight) -> None:
    result, _ = station.command(long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN,
                                     HOME.alt_m + 7.0))
    assert result == M.MAV_RESULT_ACCEPTED
    flying.run(6)
    assert flying.position[2] == pytest.approx(7.0, abs=0.05)


HOSTILE = {
    "reposition lat 95": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 95.0, 8.5, 500.0),
    "reposition lon 500": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.4, 500.0, 500.0),
    "reposition lat 3e38": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 3e38, 3e38, 500.0),
    "reposition lat inf": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, math.inf, 8.5, 500.0),
    "reposition only lat": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 47.4, NAN, 500.0),
    "reposition 3e38 m": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, 3e38),
    "reposition -inf m": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, -math.inf),
    "reposition underground": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, NAN, NAN, 400.0),
    "reposition 600 m up": reposition_int(REL, INT32_MAX, INT32_MAX, 600.0),
    "reposition 5 km away": reposition_int(REL, round((HOME.lat_deg + 0.045) * 1e7),
                                           round(HOME.lon_deg * 1e7), 10.0),
    "reposition lat 0 lon 0": reposition_int(REL, 0, 0, 10.0),
    "reposition int lat 95": reposition_int(REL, 950_000_000, 85_000_000, 10.0),
    "reposition NaN as int": reposition_int(REL, 0x7FF80000, 0x7FF80000, 10.0),
    "reposition local frame": reposition_int(M.MAV_FRAME_LOCAL_NED, 1, 1, 10.0),
    "reposition yaw inf": long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.inf, NAN, NAN, NAN),
    "reposition speed 1e9": long(M.MAV_CMD_DO_REPOSITION, 1e9, 1, 0, NAN, NAN, NAN, NAN),
    "reposition speed inf": long(M.MAV_CMD_DO_REPOSITION, math.inf, 1, 0, NAN, NAN, NAN, NAN),
    "takeoff 3e38 m": long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 3e38),
    "takeoff inf": long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, math.inf),
    "takeoff 900 m": long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, HOME.alt_m + 900),
    "takeoff lat 95": long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 95.0, 8.5, HOME.alt_m + 5),
    "change speed 1e9": long(M.MAV_CMD_DO_CHANGE_SPEED, 1, 1e9),
    "change speed inf": long(M.MAV_CMD_DO_CHANGE_SPEED, 1, math.inf),
    "change speed NaN": long(M.MAV_CMD_DO_CHANGE_SPEED, 1, NAN),  # issue 22
    "takeoff 498 m below home": long(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN,
                                     HOME.alt_m - 498.0),  # issue 22: was accepted in the air
    "disarm with param1 NaN": long(M.MAV_CMD_COMPONENT_ARM_DISARM, NAN, 21196),
    "disarm with param1 0.4": long(M.MAV_CMD_COMPONENT_ARM_DISARM, 0.4, 21196),
}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_a_hostile_command_is_denied_with_a_reason(station: Station, flying: Flight,
                                                   name: str) -> None:
    flying.set_params(GF_MAX_HOR_DIST=1000.0, GF_MAX_VER_DIST=500.0)  # PX4 ships 0 (off)
    result, texts = station.command(HOSTILE[name])
    assert result == M.MAV_RESULT_DENIED
    assert texts and all(t for t in texts)
    c = flying.commander
    assert c.armed and c.mode is Mode.HOLD
    flying.run(1)
    assert flying.position == pytest.approx((0.0, 0.0, 10.0), abs=0.1)


def test_hostile_offboard_setpoints_are_refused_and_the_stream_times_out(
        station: Station, flying: Flight) -> None:
    """Issue 11: offboard x = 3e38 or z = -1e6 climbed at full thrust to 1.2-1.5 km."""
    c = flying.commander
    assert station.offboard(M.MAV_FRAME_LOCAL_NED, POSITION_ONLY, (0.0, 0.0, -10.0)) == []
    assert c.set_mode(Mode.OFFBOARD) is None
    hostile = [((3e38, 0.0, -10.0), (0.0, 0.0, 0.0), POSITION_ONLY),
               ((0.0, 0.0, -1e6), (0.0, 0.0, 0.0), POSITION_ONLY),
               ((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), POSITION_ONLY),  # underground
               ((0.0, 0.0, 0.0), (0.0, 0.0, -50.0), BODY_VELOCITY),  # 50 m/s up
               ((0.0, 0.0, 0.0), (1e30, 0.0, 0.0), BODY_VELOCITY),
               ((0.0, 0.0, 0.0), (math.nan, 0.0, 0.0), BODY_VELOCITY)]
    said: list[str] = []
    for k in range(2000):  # 2 s of a 20 Hz stream of hostile setpoints
        if k % 50 == 0:
            xyz, vxyz, mask = hostile[(k // 50) % len(hostile)]
            said += station.offboard(M.MAV_FRAME_LOCAL_NED, mask, xyz, vxyz)
        flying.step()
    assert c.mode is Mode.HOLD  # nothing accepted: the stream counts as lost
    assert flying.position == pytest.approx((0.0, 0.0, 10.0), abs=0.2)
    # each reason at most once a second, not with every setpoint (20 a second)
    assert len(set(said)) == len(hostile) and len(said) <= 2 * len(hostile)


def test_body_frame_offboard_velocity_is_turned_by_the_yaw(station: Station,
                                                          flying: Flight) -> None:
    """MAVSDK set_velocity_body (BODY_NED, velocity only) facing east: forward is east."""
    c = flying.commander
    station.command(long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.pi / 2, NAN, NAN, NAN))
    flying.run(5)
    forward = (2.0, 0.0, 0.0)
    assert station.offboard(M.MAV_FRAME_BODY_NED, BODY_VELOCITY, vxyz=forward) == []
    assert c.set_mode(Mode.OFFBOARD) is None
    start = flying.position
    for k in range(3000):
        if k % 50 == 0:
            assert station.offboard(M.MAV_FRAME_BODY_NED, BODY_VELOCITY, vxyz=forward) == []
        flying.step()
    assert c.mode is Mode.OFFBOARD
    moved = [b - a for a, b in zip(start, flying.position, strict=True)]
    assert moved[1] < -4.0 and abs(moved[0]) < 0.3 and abs(moved[2]) < 0.3  # NWU: east is -y


def test_body_offset_position_is_relative_to_the_vehicle_and_its_heading(
        station: Station, flying: Flight) -> None:
    c = flying.commander
    c.settings = replace(c.settings, offboard_timeout=60.0)  # one setpoint, no stream
    station.command(long(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.pi / 2, NAN, NAN, NAN))
    flying.run(5)
    here = flying.position
    assert station.offboard(M.MAV_FRAME_BODY_OFFSET_NED, POSITION_ONLY, (3.0, 0.0, -2.0),
                            yaw=math.pi / 2) == []
    assert c.set_mode(Mode.OFFBOARD) is None
    flying.run(6)
    expected = (here[0], here[1] - 3.0, here[2] + 2.0)  # 3 m forward = east (-y), 2 m up
    assert flying.position == pytest.approx(expected, abs=0.1)
