"""UDP endpoint robustness (bad datagrams counted and dropped) and the plant's lockstep
exchange (re-send on timeout, stale replies ignored, give up with LinkTimeout)."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from mavlink_link import codec
from mavlink_link.lockstep import LinkTimeout, PlantLockstep
from mavlink_link.udp import UdpEndpoint
from sitl.common.samples import ActuatorCommand, ImuSample

HOST = "127.0.0.1"


@pytest.fixture
def pair():
    a = UdpEndpoint(HOST, 0, 1, 1)
    b = UdpEndpoint(HOST, 0, 2, 1)
    try:
        yield a, b
    finally:
        a.close()
        b.close()


def heartbeat():
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, mavlink.MAV_STATE_ACTIVE, 3)


def good_bytes(endpoint: UdpEndpoint) -> bytes:
    return heartbeat().pack(endpoint.link)


def receive_until(endpoint: UdpEndpoint, datagrams: int, timeout: float = 2.0):
    """Drain the socket until ``datagrams`` datagrams have arrived (or timeout)."""
    out = []
    deadline = time.monotonic() + timeout
    while endpoint.stats.datagrams_in < datagrams and time.monotonic() < deadline:
        if endpoint.wait(deadline - time.monotonic()):
            out.extend(endpoint.receive())
    out.extend(endpoint.receive())
    return out


def bad_payloads(sender: UdpEndpoint) -> dict[str, bytes]:
    data = good_bytes(sender)
    assert data[0] == 0xFD and len(data) == 12 + 9  # MAVLink 2 header + CRC, 9-byte payload
    crc_hi = bytes([data[-1] ^ 0x5A])
    return {
        "garbage": bytes((i * 37 + 11) % 251 for i in range(40)),  # no 0xFD / 0xFE magic
        "truncated": data[:-3],
        "bad_crc": data[:-1] + crc_hi,
        "empty": b"",
    }


@pytest.mark.parametrize("case", ["garbage", "truncated", "bad_crc", "empty"])
def test_bad_datagram_yields_nothing_and_good_one_still_arrives(pair, case):
    a, b = pair
    bad = bad_payloads(a)[case]
    a.send(bad, b.address)
    a.send(good_bytes(a), b.address)
    got = receive_until(b, 2)
    assert b.stats.datagrams_in == 2
    assert [m.get_type() for m, _ in got] == ["HEARTBEAT"]
    msg, addr = got[0]
    assert addr == a.address
    assert msg.get_srcSystem() == 1 and msg.type == mavlink.MAV_TYPE_QUADROTOR


@pytest.mark.parametrize(
    "case",
    [
        "garbage",
        "truncated",
        "bad_crc",
        "empty",
    ],
)
def test_bad_datagram_is_counted(pair, case):
    a, b = pair
    a.send(bad_payloads(a)[case], b.address)
    a.send(good_bytes(a), b.address)
    receive_until(b, 2)
    assert b.stats.datagrams_in == 2
    assert b.stats.bad_datagrams == 1


def test_all_bad_kinds_in_a_row_then_good(pair):
    a, b = pair
    for bad in bad_payloads(a).values():
        a.send(bad, b.address)
    a.send(good_bytes(a), b.address)
    got = receive_until(b, 5)
    assert [m.get_type() for m, _ in got] == ["HEARTBEAT"]
    assert b.stats.bad_datagrams == len(bad_payloads(a))


def test_good_datagram_with_several_messages(pair):
    a, b = pair
    imu = ImuSample(10, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), (0.2, 0.0, 0.4), 1000.0, 0.0, 20.0)
    data = codec.pack_all(a.link, [heartbeat(), codec.encode_imu(imu)])
    a.send(data, b.address)
    got = receive_until(b, 1)
    assert [m.get_type() for m, _ in got] == ["HEARTBEAT", "HIL_SENSOR"]
    assert b.stats.bad_datagrams == 0
    assert got[1][0].zacc == pytest.approx(-9.81, rel=1e-6)


# --------------------------------------------------------------------------------- lockstep


def sensor_datagram(endpoint: UdpEndpoint, time_usec: int) -> bytes:
    imu = ImuSample(time_usec, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), (0.2, 0.0, 0.4), 1000.0,
                    0.0, 20.0)
    return codec.encode_imu(imu).pack(endpoint.link)


class FakeAutopilot(threading.Thread):
    """Ignores the first HIL_SENSOR, then answers each one with a stale reply followed by the
    right one."""

    def __init__(self, endpoint: UdpEndpoint, fractions) -> None:
        super().__init__(daemon=True)
        self.endpoint = endpoint
        self.fractions = fractions
        self.stop = threading.Event()
        self.sensors_seen = 0
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            while not self.stop.is_set():
                if not self.endpoint.wait(0.02):
                    continue
                for msg, addr in self.endpoint.receive():
                    if msg.get_type() != "HIL_SENSOR":
                        continue
                    self.sensors_seen += 1
                    if self.sensors_seen == 1:
                        continue  # "lost"
                    for t in (msg.time_usec - 4000, msg.time_usec):
                        reply = codec.encode_actuators(
                            ActuatorCommand(t, self.fractions if t == msg.time_usec
                                            else (0.9, 0.9, 0.9, 0.9), armed=True))
                        self.endpoint.send_message(reply, addr)
        except BaseException as exc:  # surfaced by the test
            self.error = exc


def test_lockstep_resends_and_ignores_stale_replies(pair):
    plant_ep, ap_ep = pair
    fractions = (0.41, 0.42, 0.43, 0.44)
    autopilot = FakeAutopilot(ap_ep, fractions)
    autopilot.start()
    try:
        lockstep = PlantLockstep(plant_ep, resend_timeout=0.05, give_up_after=3.0)
        t_usec = 1_004_000
        command = lockstep.exchange(sensor_datagram(plant_ep, t_usec), t_usec, ap_ep.address)
    finally:
        autopilot.stop.set()
        autopilot.join(timeout=2.0)
    assert not autopilot.is_alive()
    assert autopilot.error is None
    assert command.time_usec == t_usec
    assert command.rotor_fractions == pytest.approx(fractions, abs=1e-7)
    assert command.armed and command.lockstep
    assert lockstep.stats.resends >= 1
    assert lockstep.stats.stale_replies >= 1
    assert lockstep.stats.steps == 1
    assert autopilot.sensors_seen >= 2


def test_lockstep_gives_up_when_nobody_answers(pair):
    plant_ep, silent = pair  # ``silent`` is bound but never reads or answers
    lockstep = PlantLockstep(plant_ep, resend_timeout=0.02, give_up_after=0.2)
    started = time.monotonic()
    with pytest.raises(LinkTimeout):
        lockstep.exchange(sensor_datagram(plant_ep, 5000), 5000, silent.address)
    elapsed = time.monotonic() - started
    assert 0.2 <= elapsed < 2.0
    assert lockstep.stats.resends >= 5
    assert lockstep.stats.steps == 0
