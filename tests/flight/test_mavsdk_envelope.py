"""MAVSDK pauses a mission, resumes it and sends a goto, each at cruise speed, through both
processes (lockstep), and the vehicle stays within its tilt limit all the way to landing.

Before the flight envelope, a pause (Hold) at 3 m/s or more flipped the vehicle (174-179 deg
of tilt) every time. The tilt is read afterwards from the plant's own log (every physics step),
not from telemetry, so no peak between two telemetry messages escapes.
"""

from __future__ import annotations

import asyncio
import csv
import math
import time
from pathlib import Path
from typing import Any

import pytest

mavsdk = pytest.importorskip("mavsdk", reason="mavsdk is in the test extra: "
                             "pip install -e '.[test]'")

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

from tests.flight.live_pair import live_pair  # noqa: E402
from tests.flight.test_mavsdk import (  # noqa: E402
    HOME,
    Record,
    _action,
    _connect,
    _distance,
    _first,
    _follow,
    _offset,
    _until,
)

ALTITUDE = 10.0  # m above home
LEG = 200.0  # m north: long enough to be cruising when the command arrives, whatever the load
CRUISE = 5.0  # m/s
TILT_LIMIT = 45.0  # deg, MPC_TILTMAX_AIR's default
TEST_BUDGET = 240.0  # wall seconds


class Speeds:
    """The latest horizontal ground speed MAVSDK reported."""

    def __init__(self) -> None:
        self.value = 0.0

    def update(self, v: Any) -> None:
        self.value = math.hypot(v.north_m_s, v.east_m_s)


async def _fly(api_port: int, rec: Record, at_commands: list[float]) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        system = await _connect(sdk, api_port)
        telemetry, action, mission = (TelemetryAsync(system), ActionAsync(system),
                                      MissionAsync(system))
        speed = Speeds()

        def position(p: Any) -> None:
            rec.position = p

        tasks = [asyncio.create_task(_follow(stream, sink)) for stream, sink in (
            (telemetry.subscribe_flight_mode(), rec.modes.append),
            (telemetry.subscribe_landed_state(), rec.landed.append),
            (telemetry.subscribe_armed(), rec.armed.append),
            (telemetry.subscribe_position(), position),
            (telemetry.subscribe_velocity_ned(), speed.update),
            (telemetry.subscribe_status_text(), lambda s: rec.texts.append(s.text)),
        )]
        try:
            await _first(telemetry.subscribe_health(),
                         lambda h: h.is_global_position_ok and h.is_home_position_ok, 20.0,
                         "health: global position and home position ok", rec)
            lat, lon = _offset(LEG, 0.0)
            plan = MissionPlan([
                MissionItem(latitude_deg=la, longitude_deg=lo, relative_altitude_m=ALTITUDE,
                            speed_m_s=CRUISE, is_fly_through=False, acceptance_radius_m=1.0)
                for la, lo in ((HOME[0], HOME[1]), (lat, lon))])
            await mission.set_return_to_launch_after_mission(False)
            await mission.upload_mission(plan)
            await _action("arm", action.arm(), rec)
            await mission.start_mission()

            # --- pause at cruise speed: MAVSDK's pause_mission is PX4's Hold --------------------
            await _until(lambda: speed.value > CRUISE - 0.3, 60.0, "cruising north", rec)
            at_commands.append(speed.value)
            await mission.pause_mission()
            await _until(lambda: FlightMode.HOLD in rec.modes[-1:], 10.0, "flight mode HOLD", rec)
            await _until(lambda: speed.value < 0.1, 30.0, "stopped in Hold", rec)

            # --- resume, then a goto at cruise speed (DO_REPOSITION) --------------------------
            await mission.start_mission()
            await _until(lambda: speed.value > CRUISE - 0.3, 60.0, "cruising again", rec)
            at_commands.append(speed.value)
            goto = _offset(20.0, 40.0)  # behind and to the east
            await _action("goto_location", action.goto_location(
                goto[0], goto[1], HOME[2] + ALTITUDE, float("nan")), rec)
            await _until(lambda: rec.position is not None and _distance(
                rec.position.latitude_deg, rec.position.longitude_deg, goto) < 0.5
                and speed.value < 0.1, 90.0, "at the goto point", rec)

            # --- home ---------------------------------------------------------------------------
            await _action("return_to_launch", action.return_to_launch(), rec)
            await _until(lambda: rec.landed[-1:] == [LandedState.ON_GROUND]
                         and rec.armed[-1:] == [False], 120.0, "landed and disarmed", rec)
        finally:
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)


def _max_tilt_deg(plant_csv: Path) -> float:
    """The largest tilt of the true attitude over the flight (acos(cos roll cos pitch))."""
    with open(plant_csv) as f:
        rows = csv.DictReader(f)
        return max(math.degrees(math.acos(math.cos(float(r["phi"])) * math.cos(float(r["theta"]))))
                   for r in rows)


def test_mavsdk_pause_resume_and_goto_at_cruise_speed(tmp_path: Path) -> None:
    rec = Record()
    at_commands: list[float] = []
    start = time.monotonic()
    try:
        with live_pair(tmp_path) as pair:
            asyncio.run(asyncio.wait_for(_fly(pair.api_port, rec, at_commands), TEST_BUDGET))
    except TimeoutError:
        pytest.fail(f"the flight took over {TEST_BUDGET:.0f} s: {rec.summary()}")
    assert len(at_commands) == 2 and min(at_commands) > CRUISE - 0.3, at_commands
    tilt = _max_tilt_deg(tmp_path / "plant.csv")
    # braking at MPC_ACC_HOR (3 m/s^2) needs atan(3 / 9.81) = 17 deg
    assert tilt < 25.0 < TILT_LIMIT, f"max tilt {tilt:.1f} deg; {rec.summary()}"
    assert not any("Landed off the plan" in t for t in rec.texts), rec.summary()
    assert time.monotonic() - start < TEST_BUDGET + 30.0
