"""MAVSDK's guided calls against the running pair (issue 7): ``goto_location(..., yaw_deg=90)``
ends facing east (MAVSDK sends DO_REPOSITION's yaw in radians, as PX4 reads it; it used to end
at 1.57 deg), and ``offboard.set_velocity_body`` (MAV_FRAME_BODY_NED) flies forward along that
heading instead of being refused 12-20 times a second and falling back to Hold."""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402
from mavsdk.plugins.offboard import VelocityBodyYawspeed  # noqa: E402

from tests.flight.test_mavsdk import (  # noqa: E402
    HOME,
    Record,
    _action,
    _connect,
    _follow,
    _offset,
    _ready,
    _take_off,
    fly_with_mavsdk,
)

BUDGET = 120.0  # wall seconds for the whole test
ALTITUDE = 5.0  # m above home


def _angle(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


async def _guided(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action, offboard = (TelemetryAsync(system), ActionAsync(system),
                                       OffboardAsync(system))
        headings: list[float] = []

        def position(p: Any) -> None:
            rec.position = p

        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_position(), position),
            (telemetry.subscribe_heading(), lambda h: headings.append(h.heading_deg)),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
        )]
        try:
            await _ready(telemetry, rec)
            await _take_off(telemetry, action, ALTITUDE, rec)

            # --- goto_location with a yaw: MAVSDK sends param4 in radians ---------------------
            lat, lon = _offset(3.0, 0.0)
            await _action("goto_location",
                          action.goto_location(lat, lon, HOME[2] + ALTITUDE, 90.0), rec)
            deadline = time.monotonic() + 20.0
            while not (headings and _angle(headings[-1], 90.0) < 2.0):
                assert time.monotonic() < deadline, f"heading {headings[-1:]}: {rec.summary()}"
                await asyncio.sleep(0.1)

            # --- body-frame velocity: forward (east, at heading 90) at 2 m/s -----------------
            forward = VelocityBodyYawspeed(2.0, 0.0, 0.0, 0.0)
            await offboard.set_velocity_body(forward)
            await offboard.start()
            start = rec.position

            def flown() -> tuple[float, float]:
                """East and north of the offboard start [m]."""
                now = rec.position
                east = math.radians(now.longitude_deg - start.longitude_deg) * 6_378_137.0 * (
                    math.cos(math.radians(HOME[0])))
                return east, math.radians(now.latitude_deg - start.latitude_deg) * 6_378_137.0

            # fly until 3 m east, whatever the wall clock (a loaded machine runs the paced
            # pair below real time); MAVSDK re-sends the setpoint at 20 Hz
            deadline = time.monotonic() + 30.0
            while flown()[0] < 3.0 and time.monotonic() < deadline:
                await offboard.set_velocity_body(forward)
                await asyncio.sleep(0.05)
            east, north = flown()
            assert rec.modes[-1] == FlightMode.OFFBOARD, rec.summary()
            # forward is east to within the 2 deg the heading was waited for: the sideways
            # drift grows with the distance flown
            sideways = 0.5 + east * math.tan(math.radians(2.0))
            assert east > 3.0 and abs(north) < sideways, (east, north, rec.summary())
            assert not [t for t in rec.texts if t.startswith("Offboard:")], rec.texts
            await offboard.stop()
            await _action("land", action.land(), rec)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def test_mavsdk_goto_yaw_and_body_velocity(tmp_path: Path) -> None:
    # paced lockstep at 1x, as `sitl fly` flies for a ground station by default (and PX4
    # SITL): MAVSDK streams offboard setpoints at 20 Hz of wall time and COM_OF_LOSS_T
    # counts simulated time, which pacing keeps at most the wall clock's (unpaced, the
    # pair at 30x real time loses the stream between two setpoints)
    fly_with_mavsdk(tmp_path, _guided, BUDGET, speed=1.0)
