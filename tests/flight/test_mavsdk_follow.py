"""MAVSDK's ``follow_me`` against the running pair (paced lockstep at 1x, as ``sitl fly`` flies
for a ground station): ``set_config`` writes the FLW_TGT_* parameters (it used to fail: they did
not exist), ``start`` enters PX4's AUTO / FOLLOW_TARGET mode, and the vehicle keeps the
configured distance, angle and height from a target MAVSDK walks east, and comes to rest
beside it when it stops; ``stop`` is Hold. (MAVSDK repeats the last target at 1 Hz, so it
cannot lose one: the lost target is tests/sim/test_follow.py's.)"""

from __future__ import annotations

import asyncio
import math
import time
from pathlib import Path

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.follow_me import (  # noqa: E402
    Config,
    FollowMeAsync,
    TargetLocation,
)
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

from tests.flight.test_mavsdk import (  # noqa: E402
    HOME,
    Record,
    _action,
    _connect,
    _follow,
    _offset,
    _ready,
    _take_off,
    _until,
    fly_with_mavsdk,
)

BUDGET = 150.0  # wall seconds for the whole test
HEIGHT = 8.0  # m above home (FLW_TGT_HT; PX4's minimum)
DISTANCE = 5.0  # m (FLW_TGT_DST)
ANGLE = 90.0  # deg (FLW_TGT_FA): on the target's right
SPEED = 1.5  # m/s, the target walking east
RATE = 4.0  # Hz of set_target_location
# A loaded machine runs the simulation slower than the wall clock the target walks by, so the
# target is a little faster in simulated time: bounds for that, not for an idle machine.
DISTANCE_TOLERANCE = 1.0  # m
ANGLE_TOLERANCE = 15.0  # deg
HEIGHT_TOLERANCE = 0.7  # m
KEPT = 6.0  # wall seconds the vehicle must keep its place


def _north_east(lat: float, lon: float) -> tuple[float, float]:
    """Metres north and east of home."""
    return (math.radians(lat - HOME[0]) * 6_378_137.0,
            math.radians(lon - HOME[1]) * 6_378_137.0 * math.cos(math.radians(HOME[0])))


def _off(bearing: float) -> float:
    """Degrees between ``bearing`` and where the vehicle belongs: the course (east, 90 deg)
    plus FLW_TGT_FA, clockwise."""
    return abs((bearing - (90.0 + ANGLE) + 180.0) % 360.0 - 180.0)


class Walker:
    """The target: walking east from 10 m north of home at SPEED, told to MAVSDK at RATE."""

    def __init__(self, follow_me: FollowMeAsync) -> None:
        self.follow_me = follow_me
        self.east = 0.0
        self.walking = True

    async def walk(self) -> None:
        while self.walking:
            lat, lon = _offset(10.0, self.east)
            await self.follow_me.set_target_location(
                TargetLocation(lat, lon, HOME[2], 0.0, SPEED, 0.0))
            await asyncio.sleep(1.0 / RATE)
            self.east += SPEED / RATE

    async def stand(self) -> None:
        """Stop where the walk ended: the target at rest."""
        lat, lon = _offset(10.0, self.east)
        await self.follow_me.set_target_location(TargetLocation(lat, lon, HOME[2], 0.0, 0.0,
                                                                0.0))

    def relative(self, p: object) -> tuple[float, float, float]:
        """The vehicle's distance, bearing (deg clockwise from north, from the target) and
        height."""
        north, east = _north_east(p.latitude_deg, p.longitude_deg)  # type: ignore[attr-defined]
        dn, de = north - 10.0, east - self.east
        return (math.hypot(dn, de), math.degrees(math.atan2(de, dn)),
                p.relative_altitude_m)  # type: ignore[attr-defined]


async def _follow_me(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action, follow_me = (TelemetryAsync(system), ActionAsync(system),
                                        FollowMeAsync(system))
        speeds: list[float] = []
        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_position(), lambda p: setattr(rec, "position", p)),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
            (telemetry.subscribe_velocity_ned(), lambda v: speeds.append(
                math.hypot(v.north_m_s, v.east_m_s))),
        )]
        walker = Walker(follow_me)
        try:
            await _ready(telemetry, rec)
            await follow_me.set_config(Config(HEIGHT, DISTANCE, 0.1,
                                              Config.FollowAltitudeMode.CONSTANT, 5.0, ANGLE))
            got = await follow_me.get_config()
            assert (got.follow_distance_m, got.follow_angle_deg) == (DISTANCE, ANGLE)
            await _take_off(telemetry, action, HEIGHT, rec)
            await follow_me.start()
            await _until(lambda: bool(rec.modes) and rec.modes[-1] == FlightMode.FOLLOW_ME,
                         10.0, "Follow Me mode", rec)
            walking = asyncio.create_task(walker.walk())

            def placed() -> bool:
                d, bearing, h = walker.relative(rec.position)
                return (abs(d - DISTANCE) < DISTANCE_TOLERANCE and abs(h - HEIGHT) <
                        HEIGHT_TOLERANCE and _off(bearing) < ANGLE_TOLERANCE)

            await _until(placed, 40.0, "beside the target", rec)
            seen, t0 = [], time.monotonic()
            while time.monotonic() - t0 < KEPT:
                seen.append(walker.relative(rec.position))
                await asyncio.sleep(0.25)
            assert all(abs(d - DISTANCE) < DISTANCE_TOLERANCE for d, _, _ in seen), seen
            assert all(_off(b) < ANGLE_TOLERANCE for _, b, _ in seen), seen
            assert all(abs(h - HEIGHT) < HEIGHT_TOLERANCE for _, _, h in seen), seen
            walker.walking = False  # the target stops (MAVSDK repeats it at 1 Hz)
            await walking
            await walker.stand()
            await _until(lambda: speeds[-1] < 0.2 and abs(
                walker.relative(rec.position)[0] - DISTANCE) < DISTANCE_TOLERANCE, 30.0,
                f"at rest beside the target (at {walker.relative(rec.position)})", rec)
            assert rec.modes[-1] == FlightMode.FOLLOW_ME
            await follow_me.stop()
            await _until(lambda: rec.modes[-1] == FlightMode.HOLD, 10.0, "Hold", rec)
            await _action("land", action.land(), rec)
        finally:
            walker.walking = False
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def test_mavsdk_follow_me(tmp_path: Path) -> None:
    fly_with_mavsdk(tmp_path, _follow_me, BUDGET, speed=1.0)
