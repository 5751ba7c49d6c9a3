"""MAVSDK (the native ``mavsdk`` 4.x binding) against the running pair, paced lockstep at 1x
(issue 20): HIGHRES_IMU at the 200 Hz MAVSDK's ``highres_imu`` example asks for, a gyro
calibration reported as PX4 reports it, and QGroundControl's and MAVSDK's own plan files
imported by MAVSDK and uploaded as a ground station would."""

from __future__ import annotations

import asyncio
import math
import statistics
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.calibration import CalibrationAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402

from tests.flight.live_pair import LivePair, live_pair  # noqa: E402
from tests.flight.test_mavsdk import _connect  # noqa: E402
from tests.paths import MAVSDK_PLAN, QGC_PX4_PLAN  # noqa: E402

BUDGET = 90.0  # wall seconds for one test's client
SAMPLES = 1000  # HIGHRES_IMU samples averaged (5 s at 200 Hz)
# the typical profile's gyro white noise (1.87e-4 rad/s/sqrt(Hz) at 1 kHz: 5.9e-3 rad/s a
# sample) averages to 1.9e-4 rad/s over SAMPLES and 1.3e-4 over the calibration's 2 s; this
# is 6 of those together, the bias random walk's drift over the test included
NOISE = 1.5e-3  # rad/s


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LivePair]:
    typical = ["--sensors", "typical"]  # a gyro with PX4 SITL's noise and turn-on bias
    with live_pair(tmp_path_factory.mktemp("mavsdk_files"), speed=1.0, extra_plant=typical,
                   extra_autopilot=typical) as p:
        yield p


async def _with_system(api_port: int, body: Any) -> Any:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        return await body(system)


def _run(pair: LivePair, body: Any) -> Any:
    return asyncio.run(asyncio.wait_for(_with_system(pair.api_port, body), BUDGET))


async def _imu_samples(telemetry: TelemetryAsync, count: int) -> list[Any]:
    samples: list[Any] = []
    async for imu in telemetry.subscribe_imu():
        samples.append(imu)
        if len(samples) >= count:
            break
    return samples


def test_highres_imu_at_200_hz_with_px4s_fields(pair: LivePair) -> None:
    """set_rate_imu(200) is accepted (it was DENIED) and HIGHRES_IMU comes at 200 Hz of the
    samples' own time (the simulation's clock, so a loaded machine slows it, not the rate),
    in FRD: at rest the specific force is -g along down."""
    async def body(system: Any) -> list[Any]:
        telemetry = TelemetryAsync(system)
        await telemetry.set_rate_imu(200.0)
        return await _imu_samples(telemetry, 401)

    samples = _run(pair, body)
    stamps = [s.timestamp_us for s in samples]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False)), "a sample twice"
    rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-6)
    assert 195.0 < rate < 205.0, rate
    down = statistics.fmean(s.acceleration_frd.down_m_s2 for s in samples)
    assert abs(down + 9.81) < 0.3, down
    assert all(math.isfinite(s.temperature_degc) for s in samples)


def test_gyro_calibration_reports_as_px4_and_stores_the_mean_rate(pair: LivePair) -> None:
    """MAVSDK's calibrate_gyro: progress, then success (it parses PX4's "[cal] ..."
    STATUSTEXTs); CAL_GYRO0_*OFF then hold the gyro's mean at rest (the simulated turn-on
    bias), and the gyro the vehicle reports reads about zero after it."""
    async def body(system: Any) -> tuple[Any, ...]:
        telemetry, calibration, param = (TelemetryAsync(system), CalibrationAsync(system),
                                         ParamAsync(system))
        await telemetry.set_rate_imu(200.0)
        before = await _imu_samples(telemetry, SAMPLES)
        progress = [data async for _, data in calibration.calibrate_gyro()]
        offsets = [await param.get_param_float(f"CAL_GYRO0_{axis}OFF") for axis in "XYZ"]
        await asyncio.sleep(0.5)  # samples taken after the new offsets
        after = await _imu_samples(telemetry, SAMPLES)
        return before, progress, offsets, after

    before, progress, offsets, after = _run(pair, body)
    assert progress and progress[-1].has_progress is False or progress[-1].progress >= 0.0
    axes = ("forward_rad_s", "right_rad_s", "down_rad_s")
    mean_before = [statistics.fmean(getattr(s.angular_velocity_frd, a) for s in before)
                   for a in axes]
    mean_after = [statistics.fmean(getattr(s.angular_velocity_frd, a) for s in after)
                  for a in axes]
    for offset, was, now in zip(offsets, mean_before, mean_after, strict=True):
        assert abs(offset - was) < NOISE, (offsets, mean_before)
        assert abs(now) < NOISE, (mean_after, mean_before)
    assert max(abs(m) for m in mean_before) > 3 * NOISE, ("no bias to calibrate", mean_before)


@pytest.mark.parametrize("plan", [MAVSDK_PLAN, QGC_PX4_PLAN], ids=["mavsdk", "qgc"])
def test_mavsdk_uploads_the_ground_stations_own_plan_files(pair: LivePair, plan: Path) -> None:
    """mission_raw.import_qgroundcontrol_mission, then upload and download: MAVSDK's
    example-mission.plan (plannedHomePosition altitude null) and QGC's own PX4 SITL plan
    (legs 2-4 km from home: GF_MAX_HOR_DIST is 0, off, as in PX4)."""
    async def body(system: Any) -> tuple[int, int]:
        mission = MissionRawAsync(system)
        imported = await mission.import_qgroundcontrol_mission(str(plan))
        items = imported.mission_items
        await mission.upload_mission(items)
        back = await mission.download_mission()
        return len(items), len(back)

    sent, received = _run(pair, body)
    assert sent > 0 and received == sent


def test_level_calibration_reports_as_px4_and_finds_the_same_level_from_any_offsets(
        pair: LivePair) -> None:
    """MAVSDK's calibrate_level_horizon (MAV_CMD_PREFLIGHT_CALIBRATION param5 = 2): PX4's
    "[cal] ..." progress to success, and SENS_BOARD_X_OFF / _Y_OFF then hold the IMU's level;
    started from a wrong 4 deg roll offset, a second calibration finds the same level again."""
    async def body(system: Any) -> tuple[Any, ...]:
        calibration, param = CalibrationAsync(system), ParamAsync(system)
        offsets = []
        for wrong in (None, 4.0):
            if wrong is not None:
                await param.set_param_float("SENS_BOARD_X_OFF", wrong)
                await asyncio.sleep(0.5)
            progress = [data async for _, data in calibration.calibrate_level_horizon()]
            assert progress, "no progress reported"
            offsets.append([await param.get_param_float(f"SENS_BOARD_{axis}_OFF")
                            for axis in "XY"])
        return tuple(offsets)

    first, second = _run(pair, body)
    assert all(abs(v) < 5.0 for v in first), first  # the sensors' level: their turn-on biases
    assert all(abs(a - b) < 0.1 for a, b in zip(first, second, strict=True)), (first, second)
