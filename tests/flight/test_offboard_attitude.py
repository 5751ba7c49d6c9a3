"""SET_ATTITUDE_TARGET from pymavlink against the running pair: body-rate targets (PX4's type
mask: the attitude ignored) are flown, a target the door refuses is said, and when the stream
stops the vehicle says so and holds, as it does after a position stream (COM_OF_LOSS_T)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from sitl_common.airframe import load_vehicle
from tests.flight.live_pair import live_pair, sent_at, wait_ready_to_arm
from tests.flight.test_gcs_protocols import command, recv
from tests.load import HANG_S
from tests.paths import MISSIONS, ROOT

RATES_ONLY = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # 128: roll, pitch, yaw rates + thrust
YAW_RATE = 0.5  # rad/s, FRD (clockwise seen from above)
OFFBOARD = 6  # PX4's main mode


def hover_thrust() -> float:
    """The collective thrust fraction that carries the ground-station scenario's vehicle."""
    return load_vehicle(MISSIONS / "vehicles" / "zhao2020_table1.toml").hover_thrust


@contextmanager
def streaming(conn: mavutil.mavfile, mask: int, q: list[float], rates: tuple[float, ...],
              thrust: float, hz: float = 100.0) -> Iterator[None]:
    """SET_ATTITUDE_TARGET from a thread at ``hz`` (wall clock) until the block ends."""
    def send() -> None:
        conn.mav.set_attitude_target_send(0, 1, 1, mask, q, *rates, thrust)

    with sent_at(hz, send):
        yield


def _main_mode(conn: mavutil.mavfile) -> int:
    hb = recv(conn, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert hb is not None
    return int((hb.custom_mode >> 16) & 0xFF)


def test_body_rate_targets_then_loss_of_stream(tmp_path: Path) -> None:
    with live_pair(tmp_path) as pair:
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{pair.gcs_port}",
                                         source_system=255, source_component=190)
        try:
            assert gcs.wait_heartbeat(timeout=HANG_S), "no HEARTBEAT from the vehicle"
            _fly_rates_and_lose_the_stream(gcs)
        finally:
            gcs.close()


def _fly_rates_and_lose_the_stream(gcs: mavutil.mavfile) -> None:
    # COM_OF_LOSS_T counts simulated time; a 100 Hz stream on the wall clock keeps a margin
    # of 2 s at up to 200x real time (test_gcs_protocols says why)
    gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.0, M.MAV_PARAM_TYPE_REAL32)
    assert recv(gcs, "PARAM_VALUE", 5, lambda m: m.param_id == "COM_OF_LOSS_T") is not None
    wait_ready_to_arm(gcs, HANG_S)
    assert command(gcs, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
    ack = command(gcs, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 488.0 + 5)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert recv(gcs, "LOCAL_POSITION_NED", 60, lambda m: m.z < -4.8) is not None, "no climb"
    nan_q = [math.nan, 0.0, 0.0, 0.0]
    gcs.mav.set_attitude_target_send(0, 1, 1, 0b111, nan_q, 0, 0, 0, 0.5)
    refused = recv(gcs, "STATUSTEXT", 10, lambda m: "quaternion" in m.text)
    assert refused is not None and "not finite" in refused.text
    with streaming(gcs, RATES_ONLY, [1.0, 0.0, 0.0, 0.0], (0.0, 0.0, YAW_RATE),
                   hover_thrust()):
        time.sleep(0.2)
        ack = command(gcs, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                      OFFBOARD, 0)
        assert ack.result == M.MAV_RESULT_ACCEPTED
        assert recv(gcs, "ATTITUDE", 20, lambda m: m.yawspeed > 0.8 * YAW_RATE) is not None
        # once turning: the yaw rate is the target's, roll and pitch stay level (rates 0)
        turning = [recv(gcs, "ATTITUDE", 5) for _ in range(100)]
        rates = [m.yawspeed for m in turning if m is not None]
        assert len(rates) > 50
        assert abs(sum(rates) / len(rates) - YAW_RATE) < 0.1 * YAW_RATE, rates
        tilts = [max(abs(m.roll), abs(m.pitch)) for m in turning if m is not None]
        assert max(tilts) < math.radians(5.0), tilts
    lost = recv(gcs, "STATUSTEXT", 15, lambda m: "Offboard setpoints lost" in m.text)
    assert lost is not None, "the stream stopped and the vehicle did not say so"
    assert _main_mode(gcs) == 4  # AUTO (Hold)
    # held: the turn stops and the vehicle stays in the air
    held = recv(gcs, "ATTITUDE", 20, lambda m: abs(m.yawspeed) < 0.05)
    assert held is not None, "the vehicle kept turning after the stream was lost"
    still = recv(gcs, "LOCAL_POSITION_NED", 20, lambda m: abs(m.vz) < 0.2)
    assert still is not None and still.z < -3.0, still


def test_a_controller_without_the_attitude_entry_is_denied_offboard(tmp_path: Path) -> None:
    """A plug-in controller with no ``update_attitude`` (the worked SE(3) example): attitude
    targets are refused with the reason and Offboard start is DENIED saying it, not a crash;
    the vehicle flies on."""
    se3 = f"{ROOT / 'examples' / 'se3_controller.py'}:Se3Controller"
    with live_pair(tmp_path, extra_autopilot=["--controller", se3]) as pair:
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{pair.gcs_port}",
                                         source_system=255, source_component=190)
        try:
            assert gcs.wait_heartbeat(timeout=HANG_S), "no HEARTBEAT from the vehicle"
            wait_ready_to_arm(gcs, HANG_S)
            with streaming(gcs, 0b111, [1.0, 0.0, 0.0, 0.0], (0.0, 0.0, 0.0), 0.3):
                said = recv(gcs, "STATUSTEXT", 10, lambda m: "update_attitude" in m.text
                            or "attitude-setpoint" in m.text)
                assert said is not None, "the refusal was not said"
                ack = command(gcs, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              OFFBOARD, 0)
                assert ack.result == M.MAV_RESULT_DENIED
            assert _main_mode(gcs) != OFFBOARD
            assert recv(gcs, "HEARTBEAT", 5) is not None  # still answering
        finally:
            gcs.close()
