"""MAVSDK (the native ``mavsdk`` 4.x binding, asyncio API) as an API client would use it against
the running pair (two OS processes, lockstep): connect on the API port, read telemetry and wait
for a global position and home as a real script does, upload a small mission at 10 m near home,
arm, start it, see it finish, return to launch, land and disarm.

Lockstep is enough: MAVSDK's timeouts and the vehicle's telemetry both run on the wall clock,
and the simulation only runs faster than real time in between.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any, TypeVar

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra: "
                             "pip install -e '.[test]'")

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, System  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError  # noqa: E402
from mavsdk.asyncio.plugins.mission import (  # noqa: E402
    MissionAsync,
    MissionItem,
    MissionPlan,
)
from mavsdk.asyncio.plugins.telemetry import (  # noqa: E402
    FlightMode,
    LandedState,
    TelemetryAsync,
)

from tests.flight.live_pair import live_pair  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)  # PX4's default SITL home, as in ground_station.toml
ALTITUDE = 10.0  # m above home
SIDE = 12.0  # m, the square flown
TEST_BUDGET = 150.0  # wall seconds for connecting, flying and landing

T = TypeVar("T")


def _offset(north: float, east: float) -> tuple[float, float]:
    lat, lon, _ = HOME
    return (lat + math.degrees(north / 6_378_137.0),
            lon + math.degrees(east / (6_378_137.0 * math.cos(math.radians(lat)))))


def _distance(lat: float, lon: float, to: tuple[float, float]) -> float:
    north = math.radians(lat - to[0]) * 6_378_137.0
    east = math.radians(lon - to[1]) * 6_378_137.0 * math.cos(math.radians(to[0]))
    return math.hypot(north, east)


class Record:
    """Telemetry the background subscriptions saw, with MAVSDK's warnings and the STATUSTEXTs."""

    def __init__(self) -> None:
        self.modes: list[FlightMode] = []
        self.landed: list[LandedState] = []
        self.armed: list[bool] = []
        self.progress: list[tuple[int, int]] = []
        self.texts: list[str] = []
        self.log: list[str] = []
        self.max_relative_alt = -math.inf
        self.position: Any = None
        self._lock = threading.Lock()

    def on_log(self, level: Any, message: str, file: str | None, line: int) -> bool:
        if level.name in ("WARN", "ERROR"):
            with self._lock:
                self.log.append(f"{level.name}: {message}")
        return False  # MAVSDK prints it as usual (pytest captures it)

    def summary(self) -> str:
        with self._lock:
            log = self.log[-8:]
        return (f"flight modes {_changes(self.modes)}, landed states {_changes(self.landed)}, "
                f"armed {_changes(self.armed)}, progress {self.progress[-4:]}, max relative "
                f"altitude {self.max_relative_alt:.1f} m, status texts {self.texts[-12:]}, "
                f"MAVSDK warnings {log}")


def _changes(values: list[T]) -> list[T]:
    return [v for i, v in enumerate(values) if i == 0 or values[i - 1] != v]


async def _follow(stream: AsyncIterator[T], sink: Callable[[T], None]) -> None:
    async for value in stream:
        sink(value)


async def _until(condition: Callable[[], bool], timeout: float, what: str, rec: Record) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout:.0f} s: {rec.summary()}")
        await asyncio.sleep(0.05)


async def _first(stream: AsyncIterator[T], condition: Callable[[T], bool], timeout: float,
                 what: str, rec: Record) -> T:
    async def scan() -> T:
        async with contextlib.aclosing(stream) as values:  # type: ignore[type-var]
            async for value in values:
                if condition(value):
                    return value
        raise AssertionError(f"{what}: the subscription ended")

    try:
        return await asyncio.wait_for(scan(), timeout)
    except TimeoutError:
        raise AssertionError(f"{what} not within {timeout:.0f} s: {rec.summary()}") from None


async def _action(name: str, call: Any, rec: Record) -> None:
    try:
        await call
    except ActionError as exc:
        await asyncio.sleep(0.3)  # the vehicle's STATUSTEXT saying why follows the ACK
        raise AssertionError(f"action.{name}() failed: {exc}; {rec.summary()}") from exc


async def _connect(sdk: Mavsdk, api_port: int) -> System:
    """The autopilot on the pair's API port, as a script finds it (20 s at most)."""
    await sdk.add_any_connection(f"udpin://127.0.0.1:{api_port}")
    system = await sdk.first_autopilot(timeout_s=20.0)
    assert system is not None, "MAVSDK found no autopilot on the API port in 20 s"
    return system


async def _ready(telemetry: TelemetryAsync, rec: Record) -> None:
    """Wait, as a real script does, for a global position and home."""
    await _first(telemetry.subscribe_health(), lambda h: h.is_global_position_ok
                 and h.is_home_position_ok, 20.0, "global position ok", rec)


async def _take_off(telemetry: TelemetryAsync, action: ActionAsync, altitude: float,
                    rec: Record, within: float = 0.3) -> None:
    """Arm and take off to ``altitude`` m above home; back once within ``within`` m of it."""
    await action.set_takeoff_altitude(altitude)
    await _action("arm", action.arm(), rec)
    await _action("takeoff", action.takeoff(), rec)
    await _first(telemetry.subscribe_position(),
                 lambda p: p.relative_altitude_m > altitude - within, 30.0, "takeoff", rec)


async def _fly(api_port: int, rec: Record) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        assert await system.autopilot_type() == Autopilot.PX4
        telemetry, action, mission = (TelemetryAsync(system), ActionAsync(system),
                                      MissionAsync(system))

        def position(p: Any) -> None:
            rec.position = p
            if math.isfinite(p.relative_altitude_m):
                rec.max_relative_alt = max(rec.max_relative_alt, p.relative_altitude_m)

        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_landed_state(), rec.landed.append),
            (telemetry.subscribe_armed(), rec.armed.append),
            (telemetry.subscribe_position(), position),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
            (mission.subscribe_mission_progress(),
             lambda p: rec.progress.append((p.current, p.total))),
        )]
        try:
            # --- telemetry, as a script checks it before flying ------------------------------
            await _first(telemetry.subscribe_health(),
                         lambda h: h.is_global_position_ok and h.is_home_position_ok, 20.0,
                         "health: global position and home position ok", rec)
            home = await telemetry.home()
            assert _distance(home.latitude_deg, home.longitude_deg, HOME[:2]) < 0.05
            assert home.absolute_altitude_m == pytest.approx(HOME[2], abs=0.05)
            here = await telemetry.position()
            assert _distance(here.latitude_deg, here.longitude_deg, HOME[:2]) < 0.5
            assert abs(here.relative_altitude_m) < 0.2
            assert await telemetry.armed() is False
            assert await telemetry.in_air() is False
            assert await telemetry.landed_state() == LandedState.ON_GROUND
            assert await telemetry.flight_mode() == FlightMode.HOLD
            battery = await _first(telemetry.subscribe_battery(),
                                   lambda b: math.isfinite(b.voltage_v), 10.0, "battery", rec)
            assert 12.0 < battery.voltage_v < 17.0 and battery.remaining_percent > 90.0

            # --- mission: a square at 10 m, ending back over home ----------------------------
            corners = [(SIDE, 0.0), (SIDE, SIDE), (0.0, SIDE), (0.0, 0.0)]
            items = [MissionItem(latitude_deg=lat, longitude_deg=lon,
                                 relative_altitude_m=ALTITUDE, speed_m_s=5.0,
                                 is_fly_through=False, acceptance_radius_m=1.0)
                     for lat, lon in (_offset(n, e) for n, e in corners)]
            await mission.set_return_to_launch_after_mission(False)
            await mission.upload_mission(MissionPlan(items))
            back = await mission.download_mission()
            assert len(back.mission_items) == len(items)
            for sent, got in zip(items, back.mission_items, strict=True):
                assert _distance(got.latitude_deg, got.longitude_deg,
                                 (sent.latitude_deg, sent.longitude_deg)) < 0.02
                assert got.relative_altitude_m == pytest.approx(ALTITUDE, abs=0.01)

            # --- arm, start, finish ----------------------------------------------------------
            await _action("arm", action.arm(), rec)
            await mission.start_mission()
            await _until(lambda: FlightMode.MISSION in rec.modes, 10.0, "flight mode MISSION",
                         rec)
            total = len(items)
            deadline = time.monotonic() + 90.0
            while not await mission.is_mission_finished():
                if time.monotonic() > deadline:
                    raise AssertionError(f"mission not finished in 90 s: {rec.summary()}")
                await asyncio.sleep(0.2)
            await _until(lambda: (total, total) in rec.progress, 5.0,
                         f"mission progress {total}/{total}", rec)
            currents = [c for c, _ in rec.progress]
            assert currents == sorted(currents), f"progress went backwards: {rec.progress}"
            assert rec.max_relative_alt > ALTITUDE - 1.0, rec.summary()

            # --- return, land, disarm --------------------------------------------------------
            await _action("return_to_launch", action.return_to_launch(), rec)
            await _until(lambda: FlightMode.RETURN_TO_LAUNCH in rec.modes, 10.0,
                         "flight mode RETURN_TO_LAUNCH", rec)
            await _until(lambda: rec.landed[-1:] == [LandedState.ON_GROUND]
                         and rec.armed[-1:] == [False], 60.0, "landed and disarmed", rec)
            assert True in rec.armed and LandedState.IN_AIR in rec.landed, rec.summary()
            p = rec.position
            assert _distance(p.latitude_deg, p.longitude_deg, HOME[:2]) < 1.0, rec.summary()
            assert abs(p.relative_altitude_m) < 0.2, rec.summary()
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def fly_with_mavsdk(tmp_path: Path, fly: Callable[[int, Record], Awaitable[None]],
                    budget: float, **pair_options: Any) -> Record:
    """A live pair (``pair_options`` for :func:`live_pair`) and MAVSDK's log in a
    :class:`Record`, ``fly(api_port, rec)`` run within ``budget`` wall seconds (a failure
    saying what was recorded when it is over)."""
    rec = Record()
    mavsdk.log_subscribe(rec.on_log)
    try:
        with live_pair(tmp_path, **pair_options) as pair:
            asyncio.run(asyncio.wait_for(fly(pair.api_port, rec), budget))
    except TimeoutError:
        pytest.fail(f"the whole flight took over {budget:.0f} s: {rec.summary()}")
    finally:
        mavsdk.log_unsubscribe()
    return rec


def test_mavsdk_mission_return_and_land(tmp_path: Path) -> None:
    fly_with_mavsdk(tmp_path, _fly, TEST_BUDGET)
