"""MANUAL_CONTROL over the wire (pymavlink) against the running pair, paced at 1x as ``sitl
fly`` flies for a joystick: sticks aimed at another system are ignored, Position mode takes off
on the throttle and flies north on a forward stick, HEARTBEAT shows Altitude mode with
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, and when the stick stream stops the vehicle returns
(NAV_RCL_ACT 2) after COM_RC_LOSS_T (set to 2 s), said in a STATUSTEXT."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as M

from tests.flight.live_pair import live_pair, sent_at
from tests.flight.test_gcs_protocols import command, recv
from tests.load import HANG_S

CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
POSCTL, ALTCTL = 3, 2  # PX4 main modes
RTL = (4 << 16) | (5 << 24)  # AUTO.RTL
LOSS_T = 2.0  # s, COM_RC_LOSS_T in this test


@contextmanager
def joystick(conn: mavutil.mavfile, sticks: list[int], target: int = 1,
             hz: float = 20.0) -> Iterator[None]:
    """Stream MANUAL_CONTROL (x, y, z, r in ``sticks``, read afresh each time) at ``hz`` wall
    clock, as QGroundControl's joystick does, until the block ends."""
    def send() -> None:
        x, y, z, r = sticks
        conn.mav.manual_control_send(target, x, y, z, r, 0)

    with sent_at(hz, send):
        yield


def heartbeat(conn: mavutil.mavfile) -> M.MAVLink_heartbeat_message:
    beat = recv(conn, "HEARTBEAT", cond=lambda m: m.get_srcComponent() == 1)
    assert beat is not None
    return beat


def test_joystick_flies_position_mode_and_its_loss_returns(tmp_path: Path) -> None:
    with live_pair(tmp_path, speed=1.0) as pair:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{pair.gcs_port}",
                                          source_system=255, source_component=190)
        assert conn.wait_heartbeat(timeout=HANG_S), "no HEARTBEAT from the vehicle"
        # 2 s of COM_RC_LOSS_T (PX4: 0.5): this test's own joystick thread may stall on a
        # loaded machine while the pair flies on
        conn.mav.param_set_send(1, 1, b"COM_RC_LOSS_T", LOSS_T, M.MAV_PARAM_TYPE_REAL32)
        assert recv(conn, "PARAM_VALUE", 5, lambda m: m.param_id == "COM_RC_LOSS_T"
                    and m.param_value == LOSS_T) is not None
        sticks = [0, 0, 500, 0]
        with joystick(conn, sticks, target=42):  # another system's joystick
            time.sleep(0.5)
            ack = command(conn, M.MAV_CMD_DO_SET_MODE, CUSTOM, POSCTL, 0)
            assert ack.result == M.MAV_RESULT_DENIED
        with joystick(conn, sticks):
            time.sleep(0.5)
            assert command(conn, M.MAV_CMD_DO_SET_MODE, CUSTOM, POSCTL, 0).result == (
                M.MAV_RESULT_ACCEPTED)
            assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == (
                M.MAV_RESULT_ACCEPTED)
            sticks[2] = 1000  # full throttle: climb out at MPC_Z_VEL_MAX_UP
            assert recv(conn, "LOCAL_POSITION_NED", 30, lambda m: m.z < -5.0) is not None
            sticks[2] = 500
            assert recv(conn, "LOCAL_POSITION_NED", 10, lambda m: abs(m.vz) < 0.2)
            sticks[0] = 1000  # forward, heading north: north
            fast = recv(conn, "LOCAL_POSITION_NED", 20, lambda m: m.vx > 4.0)
            assert fast is not None and abs(fast.vy) < 0.5, fast
            sticks[0] = 0
            assert recv(conn, "LOCAL_POSITION_NED", 20,
                        lambda m: math.hypot(m.vx, m.vy) < 0.2) is not None
            assert command(conn, M.MAV_CMD_DO_SET_MODE, CUSTOM, ALTCTL, 0).result == (
                M.MAV_RESULT_ACCEPTED)
            beat = heartbeat(conn)
            assert (beat.custom_mode >> 16) & 0xFF == ALTCTL
            assert beat.base_mode & M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        stopped = time.monotonic()
        lost = recv(conn, "STATUSTEXT", 20, lambda m: "Manual control lost" in m.text)
        assert lost is not None and "Return" in lost.text
        waited = time.monotonic() - stopped
        # COM_RC_LOSS_T of simulated time, which paced at 1x never runs ahead of the wall
        # clock (a loaded machine only makes it later)
        assert waited > LOSS_T - 0.1, waited
        assert recv(conn, "HEARTBEAT", 5, lambda m: m.get_srcComponent() == 1
                    and m.custom_mode == RTL) is not None
        conn.close()
