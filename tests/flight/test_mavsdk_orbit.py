"""MAVSDK's ``action.do_orbit`` against the running pair (paced lockstep at 1x, as ``sitl fly``
flies for a ground station): the command is accepted in the air (it used to be answered
UNSUPPORTED) and the vehicle then circles the commanded centre at the commanded radius."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync, OrbitYawBehavior  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

from tests.flight.test_mavsdk import (  # noqa: E402
    HOME,
    Record,
    _action,
    _connect,
    _distance,
    _first,
    _follow,
    _offset,
    _ready,
    _take_off,
    fly_with_mavsdk,
)

BUDGET = 120.0  # wall seconds for the whole test
ALTITUDE = 5.0  # m above home
RADIUS = 4.0  # m
SPEED = 2.0  # m/s
TOLERANCE = 0.5  # m from the circle while orbiting
ON_CIRCLE = 8.0  # wall seconds the vehicle must stay on the circle


async def _orbit(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_position(), lambda p: setattr(rec, "position", p)),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
        )]
        try:
            await _ready(telemetry, rec)
            await _take_off(telemetry, action, ALTITUDE, rec)
            centre = _offset(6.0, 0.0)
            await _action("do_orbit", action.do_orbit(
                RADIUS, SPEED, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, centre[0],
                centre[1], HOME[2] + ALTITUDE), rec)
            await _first(telemetry.subscribe_position(), lambda p: abs(
                _distance(p.latitude_deg, p.longitude_deg, centre) - RADIUS) < TOLERANCE,
                30.0, f"on the circle (at {rec.position})", rec)
            distances, t0 = [], time.monotonic()
            while time.monotonic() - t0 < ON_CIRCLE:
                p = rec.position
                distances.append(_distance(p.latitude_deg, p.longitude_deg, centre))
                await asyncio.sleep(0.2)
            assert max(abs(d - RADIUS) for d in distances) < TOLERANCE, (distances,
                                                                        rec.summary())
            await _action("land", action.land(), rec)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def test_mavsdk_do_orbit(tmp_path: Path) -> None:
    fly_with_mavsdk(tmp_path, _orbit, BUDGET, speed=1.0)
