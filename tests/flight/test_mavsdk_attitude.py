"""MAVSDK's offboard attitude control (the pattern of its ``offboard_attitude`` example: roll,
pitch and yaw targets with a collective thrust) against the running pair, paced lockstep at 1x as
``sitl fly`` flies for a ground station: offboard start is ACCEPTED once attitude targets stream
(it used to be DENIED), and the vehicle's attitude follows each target. The thrusts are the
example's idea scaled to this vehicle (thrust/weight 6, not the 1.6 of PX4's iris the example's
0.6-0.7 suit): a climb, then the hover thrust over the tilt's cosine."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

from tests.flight.test_mavsdk import (  # noqa: E402
    Record,
    _action,
    _connect,
    _follow,
    _ready,
    _until,
    fly_with_mavsdk,
)
from tests.flight.test_offboard_attitude import hover_thrust  # noqa: E402

BUDGET = 150.0  # wall seconds for the whole test
REACH = 20.0  # wall seconds for the attitude to come within TOLERANCE of a target
TOLERANCE = 3.0  # deg from the target, once reached ...
HELD = 5.0  # deg ... and while held
HOLD_FOR = 1.0  # wall seconds each target is held after it was reached
# (roll, pitch, yaw) [deg], NED as MAVSDK's Attitude
TARGETS = ((30.0, 0.0, 0.0), (-30.0, 0.0, 0.0), (0.0, 20.0, 0.0), (0.0, -20.0, 45.0),
           (0.0, 0.0, 0.0))


def _error_deg(euler: Any, target: tuple[float, float, float]) -> float:
    """The largest of the roll, pitch and yaw errors [deg] (yaw the short way round)."""
    roll, pitch, yaw = target
    d_yaw = (euler.yaw_deg - yaw + 180.0) % 360.0 - 180.0
    return max(abs(euler.roll_deg - roll), abs(euler.pitch_deg - pitch), abs(d_yaw))


async def _attitude_flight(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    hover = hover_thrust()
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action, offboard = (TelemetryAsync(system), ActionAsync(system),
                                       OffboardAsync(system))
        attitude: list[Any] = []
        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_position(), lambda p: setattr(rec, "position", p)),
            (telemetry.subscribe_attitude_euler(), attitude.append),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
        )]
        try:
            await _ready(telemetry, rec)
            await _action("arm", action.arm(), rec)
            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
            await offboard.start()  # raises OffboardError unless ACCEPTED
            await _until(lambda: FlightMode.OFFBOARD in rec.modes, 10.0, "mode OFFBOARD", rec)
            await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 1.5 * hover))
            await _until(lambda: rec.position is not None
                         and rec.position.relative_altitude_m > 3.0, REACH, "climb", rec)
            for roll, pitch, yaw in TARGETS:
                tilt = math.acos(math.cos(math.radians(roll)) * math.cos(math.radians(pitch)))
                await offboard.set_attitude(Attitude(roll, pitch, yaw, hover / math.cos(tilt)))
                target = (roll, pitch, yaw)
                await _until(lambda t=target: bool(attitude)  # type: ignore[misc]
                             and _error_deg(attitude[-1], t) < TOLERANCE, REACH,
                             f"attitude {target} (at {attitude[-1:]})", rec)
                start = len(attitude)
                await asyncio.sleep(HOLD_FOR)
                errors = [_error_deg(e, target) for e in attitude[start:]]
                assert errors and max(errors) < HELD, (target, errors, rec.summary())
            await offboard.stop()
            await _until(lambda: rec.modes[-1:] == [FlightMode.HOLD], 10.0, "mode HOLD", rec)
            await _action("land", action.land(), rec)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def test_mavsdk_offboard_attitude(tmp_path: Path) -> None:
    fly_with_mavsdk(tmp_path, _attitude_flight, BUDGET, speed=1.0)
