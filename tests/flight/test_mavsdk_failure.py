"""MAVSDK's failure plugin against the running pair (paced lockstep at 1x, as ``sitl fly``
flies), the steps of MAVSDK-Python's ``failure_injection`` example: with SYS_FAILURE_EN 0 an
injection is refused; with 1 the GPS is turned off in the air, the autopilot says so, and its
estimator failsafe lands the vehicle, as PX4 does when its position estimate is lost (the
example used to end in TIMEOUT: the parameter did not exist)."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.failure import (  # noqa: E402
    FailureAsync,
    FailureError,
    FailureResult,
    FailureType,
    FailureUnit,
)
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

from tests.flight.test_mavsdk import (  # noqa: E402
    Record,
    _connect,
    _follow,
    _ready,
    _take_off,
    _until,
    fly_with_mavsdk,  # noqa: E402
)

BUDGET = 150.0  # wall seconds for the whole test
ALTITUDE = 5.0  # m above home


async def _gps_failure(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        failure, param = FailureAsync(system), ParamAsync(system)
        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_position(), lambda p: setattr(rec, "position", p)),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
        )]
        try:
            await _ready(telemetry, rec)
            assert await param.get_param_int("SYS_FAILURE_EN") == 0  # PX4's default
            with pytest.raises(FailureError) as refused:  # MAVSDK refuses it itself
                await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
            assert refused.value.result == FailureResult.DISABLED, refused.value
            await param.set_param_int("SYS_FAILURE_EN", 1)
            # MAVSDK 4's failure plugin reads SYS_FAILURE_EN once, when it is made (3.x's, which
            # the example runs on, follows the change): a new one sees it set
            failure = FailureAsync(system)
            result = await _inject_result(failure, FailureUnit.SENSOR_OPTICAL_FLOW, rec)
            assert result == FailureResult.UNSUPPORTED, rec.summary()  # no optical flow here
            await _take_off(telemetry, action, ALTITUDE, rec, within=0.5)
            await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
            await _until(lambda: any("Failure injected: gps off" in t for t in rec.texts),
                         10.0, "the injection said", rec)
            await _until(lambda: FlightMode.LAND in rec.modes, 40.0,
                         "the estimator failsafe's landing", rec)
            assert any("Estimator failsafe" in t for t in rec.texts), rec.summary()
            await failure.inject(FailureUnit.SENSOR_GPS, FailureType.OK, 0)
            await param.set_param_int("SYS_FAILURE_EN", 0)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


async def _inject_result(failure: FailureAsync, unit: FailureUnit, rec: Record) -> object:
    """The vehicle's answer to turning ``unit`` off, once MAVSDK has heard SYS_FAILURE_EN
    change (its failure plugin refuses by itself, DISABLED, until then)."""
    for _ in range(50):
        try:
            await failure.inject(unit, FailureType.OFF, 0)
            return FailureResult.SUCCESS
        except FailureError as exc:
            if exc.result != FailureResult.DISABLED:
                return exc.result
        await asyncio.sleep(0.1)
    raise AssertionError(f"MAVSDK still says failure injection is disabled: {rec.summary()}")


def test_mavsdk_failure_injection_gps_off(tmp_path: Path) -> None:
    fly_with_mavsdk(tmp_path, _gps_failure, BUDGET, speed=1.0)
