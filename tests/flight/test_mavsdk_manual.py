"""MAVSDK's manual_control plugin against the running pair (paced lockstep at 1x, as ``sitl
fly`` flies for a ground station), the way MAVSDK-Python's ``manual_control.py`` example uses
it: sticks set before arming, takeoff, ``start_position_control`` (PX4's POSCTL; it used to
change nothing since MANUAL_CONTROL was ignored), a forward stick flies north, centred sticks
stop, ``start_altitude_control`` shows ALTCTL, and a joystick that stops returns the vehicle
(NAV_RCL_ACT 2)."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

from tests.flight.test_mavsdk import (  # noqa: E402
    Record,
    _connect,
    _follow,
    _ready,
    _take_off,
    _until,
    fly_with_mavsdk,
)

BUDGET = 120.0  # wall seconds for the whole test
ALTITUDE = 5.0  # m above home


async def _joystick(manual: ManualControlAsync, sticks: list[float]) -> None:
    """MANUAL_CONTROL at 20 Hz (MAVSDK: "a good minimum rate is 10 Hz") until cancelled."""
    while True:
        await manual.set_manual_control_input(*sticks)
        await asyncio.sleep(0.05)


async def _manual(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        manual = ManualControlAsync(system)
        velocity: list[float] = [0.0, 0.0, 0.0]
        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_position(), lambda p: setattr(rec, "position", p)),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
            (telemetry.subscribe_velocity_ned(), lambda v: velocity.__setitem__(
                slice(None), [v.north_m_s, v.east_m_s, v.down_m_s])),
        )]
        sticks = [0.0, 0.0, 0.5, 0.0]  # x (forward), y (right), z (throttle 0..1), r
        joystick = asyncio.create_task(_joystick(manual, sticks))
        try:
            await _ready(telemetry, rec)
            # 2 s of COM_RC_LOSS_T (PX4: 0.5), so a stall of this process on a loaded machine
            # is no loss of the joystick
            await ParamAsync(system).set_param_float("COM_RC_LOSS_T", 2.0)
            await _take_off(telemetry, action, ALTITUDE, rec)
            await manual.start_position_control()
            await _until(lambda: bool(rec.modes) and rec.modes[-1] == FlightMode.POSCTL, 5.0,
                         "Position mode", rec)
            sticks[0] = 1.0
            await _until(lambda: velocity[0] > 4.0, 20.0, "flying north", rec)
            assert abs(velocity[1]) < 0.5, velocity
            sticks[0] = 0.0
            await _until(lambda: math.hypot(velocity[0], velocity[1]) < 0.2, 20.0, "stopped",
                         rec)
            await manual.start_altitude_control()
            await _until(lambda: rec.modes[-1] == FlightMode.ALTCTL, 5.0, "Altitude mode", rec)
            joystick.cancel()  # the joystick goes away
            await _until(lambda: rec.modes[-1] == FlightMode.RETURN_TO_LAUNCH, 20.0,
                         "Return after the sticks stopped", rec)
            assert any("Manual control lost" in t for t in rec.texts), rec.summary()
        finally:
            joystick.cancel()
            for task in tasks:
                task.cancel()
            await asyncio.gather(joystick, *tasks, return_exceptions=True)


def test_mavsdk_manual_control(tmp_path: Path) -> None:
    fly_with_mavsdk(tmp_path, _manual, BUDGET, speed=1.0)
