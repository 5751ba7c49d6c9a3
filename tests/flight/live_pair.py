"""Start the plant and the autopilot as two OS processes with their ground-station links on
free ports, for tests that drive the vehicle with real ground-station tools."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20.common import MAV_SYS_STATUS_PREARM_CHECK as PREARM_CHECK

from mavlink_link.transport import free_port
from sitl.cli import _start, _stop, free_udp_port
from tests.load import HANG_S

ROOT = Path(__file__).resolve().parents[2]
GROUND_STATION = ROOT / "missions" / "scenarios" / "ground_station.toml"


@dataclass(frozen=True)
class LivePair:
    plant_port: int
    gcs_port: int  # where the autopilot sends ground-station telemetry (listen here)
    api_port: int  # where it sends API-client telemetry (MAVSDK listens here)
    log_dir: Path


@contextmanager
def live_pair(log_dir: Path, scenario: Path = GROUND_STATION, free_run: bool = False,
              speed: float | None = None, extra_autopilot: list[str] | None = None,
              duration: float = 600.0,
              extra_plant: list[str] | None = None) -> Iterator[LivePair]:
    """Plant + autopilot running until the ``with`` block ends (then both are stopped).
    ``speed``: the plant's ``--speed``; None: lockstep unpaced (0), free-run at 1x."""
    pair = LivePair(free_port(), free_udp_port(), free_udp_port(), log_dir)
    plant_cmd = [sys.executable, "-m", "plant", str(scenario), "--port", str(pair.plant_port),
                 "--duration", str(duration), "--log-dir", str(log_dir)]
    if speed is None:
        speed = 1.0 if free_run else 0.0
    plant_cmd += ["--speed", str(speed)] + (["--free-run"] if free_run else [])
    plant_cmd += extra_plant or []
    autopilot_cmd = [sys.executable, "-m", "autopilot", str(scenario),
                     "--plant", f"127.0.0.1:{pair.plant_port}",
                     "--gcs", f"127.0.0.1:{pair.gcs_port}", "--api", f"127.0.0.1:{pair.api_port}",
                     "--log-dir", str(log_dir), *(extra_autopilot or [])]
    log_dir.mkdir(parents=True, exist_ok=True)
    plant_err = open(log_dir / "plant.stderr", "w")  # noqa: SIM115 - closed below
    autopilot_err = open(log_dir / "autopilot.stderr", "w")  # noqa: SIM115
    plant = _start(plant_cmd, plant_err.fileno())
    time.sleep(0.3)
    autopilot = _start(autopilot_cmd, autopilot_err.fileno())
    try:
        yield pair
    finally:
        _stop(plant, autopilot)
        plant_err.close()
        autopilot_err.close()


def wait_ready_to_arm(conn: Any, timeout: float) -> None:
    """Wait, as a ground station does before it offers "Arm", until the vehicle's SYS_STATUS
    says its pre-arm checks pass (MAV_SYS_STATUS_PREARM_CHECK healthy: an estimate, a fix, the
    free-run health share): on a loaded machine the first steps come well after the first
    HEARTBEAT. ``conn`` is a pymavlink connection."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcSystem() == 1 and \
                msg.onboard_control_sensors_health & PREARM_CHECK:
            return
    raise AssertionError(f"the vehicle's pre-arm checks did not pass within {timeout:.0f} s")


@contextmanager
def ground_station(pair: LivePair) -> Iterator[mavutil.mavfile]:
    """A pymavlink ground station (system 255, component 190) on the pair's ground-station port,
    its first HEARTBEAT from the vehicle heard, closed when the block ends."""
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{pair.gcs_port}", source_system=255,
                                      source_component=190)
    try:
        assert conn.wait_heartbeat(timeout=HANG_S), "no HEARTBEAT from the vehicle"
        yield conn
    finally:
        conn.close()


@contextmanager
def sent_at(hz: float, send: Callable[[], None]) -> Iterator[None]:
    """``send()`` from a thread every 1 / ``hz`` s of wall clock, as a ground station or an API
    client streams a message, until the block ends."""
    stop = threading.Event()

    def loop() -> None:
        while not stop.wait(1.0 / hz):
            send()

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
