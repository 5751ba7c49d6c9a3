"""The simulator link as a whole: lockstep determinism, loss and duplication, bad datagrams,
the .tlog, and clean shutdown on Ctrl-C."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sitl.cli import fly, free_udp_port
from tests.paths import PAPER_GAINS, ROOT, SCENARIO

SHORT = 2.0  # simulated seconds: enough to leave the ground, cheap to fly


def _files(d: Path) -> dict[str, bytes]:
    return {name: (d / name).read_bytes() for name in ("plant.csv", "autopilot.csv",
                                                       "simlink.tlog")}


def test_two_lockstep_runs_write_identical_logs(tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert fly(SCENARIO, tmp_path / name, "composite", PAPER_GAINS, duration=SHORT,
                   quiet=True) == 0
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert len(a["plant.csv"].splitlines()) == int(SHORT * 1000) + 2  # header + steps 0..N
    for name in a:
        assert a[name] == b[name], f"{name} differs between two lockstep runs"


class LossyRelay(threading.Thread):
    """Sits between autopilot and plant; drops and duplicates datagrams in a fixed pattern."""

    def __init__(self, plant_port: int, drop_every: int, duplicate_every: int) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.plant = ("127.0.0.1", plant_port)
        self.drop_every, self.duplicate_every = drop_every, duplicate_every
        self.autopilot: tuple[str, int] | None = None
        self.count = self.dropped = self.duplicated = 0
        self.running = True

    def run(self) -> None:
        while self.running:
            try:
                data, addr = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            if addr != self.plant:
                self.autopilot = addr
                dest = self.plant
            elif self.autopilot is None:
                continue
            else:
                dest = self.autopilot
            self.count += 1
            if self.count % self.drop_every == 0:
                self.dropped += 1
                continue
            self.sock.sendto(data, dest)
            if self.count % self.duplicate_every == 0:
                self.duplicated += 1
                self.sock.sendto(data, dest)

    def stop(self) -> None:
        self.running = False
        self.join(2.0)
        self.sock.close()


def test_lockstep_survives_loss_and_duplication_bit_for_bit(tmp_path: Path) -> None:
    assert fly(SCENARIO, tmp_path / "clean", "composite", PAPER_GAINS, duration=SHORT,
               quiet=True) == 0
    plant_port = free_udp_port()
    relay = LossyRelay(plant_port, drop_every=97, duplicate_every=41)
    relay.start()
    try:
        code = fly(SCENARIO, tmp_path / "lossy", "composite", PAPER_GAINS, duration=SHORT,
                   quiet=True, port=plant_port, autopilot_target=relay.port,
                   extra_plant=["--resend-timeout", "0.01"])
    finally:
        relay.stop()
    assert code == 0
    assert relay.dropped > 20 and relay.duplicated > 50
    for name in ("plant.csv", "autopilot.csv"):
        assert (tmp_path / "lossy" / name).read_bytes() == (tmp_path / "clean" / name).read_bytes()


def test_malformed_datagrams_are_counted_and_the_flight_goes_on(tmp_path: Path) -> None:
    port = free_udp_port()
    out = tmp_path / "run"
    result: dict[str, int] = {}

    def flight() -> None:
        result["code"] = fly(SCENARIO, out, "composite", PAPER_GAINS, duration=SHORT,
                             quiet=True, port=port)

    t = threading.Thread(target=flight)
    t.start()
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    time.sleep(1.0)
    for payload in (b"\x00garbage", b"\xfd\x09\x00\x00", b"\xfe" * 40, os.urandom(300)):
        junk.sendto(payload, ("127.0.0.1", port))
    junk.close()
    t.join(60)
    assert result["code"] == 0
    rows = (out / "plant.csv").read_text().splitlines()
    assert len(rows) == int(SHORT * 1000) + 2
    last = rows[-1].split(",")
    assert float(last[3]) > 0.5  # still climbing towards the reference: the flight went on


def test_tlog_reads_with_mavlogdump(tmp_path: Path) -> None:
    assert fly(SCENARIO, tmp_path, "composite", PAPER_GAINS, duration=0.5, quiet=True) == 0
    mavlogdump = Path(sys.executable).parent / "mavlogdump.py"
    out = subprocess.run(
        [sys.executable, str(mavlogdump), "--types", "HIL_SENSOR,HIL_ACTUATOR_CONTROLS,HIL_GPS",
         str(tmp_path / "simlink.tlog")], capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    assert out.count("HIL_SENSOR {") == 501
    assert out.count("HIL_ACTUATOR_CONTROLS {") == 501
    assert out.count("HIL_GPS {") == 6  # 10 Hz over 0.5 s, t = 0 included


def _children_of_run(marker: str) -> list[str]:
    ps = subprocess.run(["ps", "-ww", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [ln for ln in ps.splitlines() if marker in ln and "ps -eo" not in ln]


@pytest.mark.skipif(sys.platform != "linux", reason="uses ps and POSIX signals")
def test_ctrl_c_stops_both_processes(tmp_path: Path) -> None:
    out = tmp_path / "interrupted"
    launcher = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "run", str(SCENARIO), "--out", str(out),
         "--controllers", "composite"], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True,
    )
    tlog = out / "composite" / "simlink.tlog"
    deadline = time.monotonic() + 60
    # wait until the flight is under way (the tlog has flushed its first megabyte)
    while time.monotonic() < deadline and not (tlog.exists() and tlog.stat().st_size > 1 << 20):
        time.sleep(0.1)
    assert len(_children_of_run(str(out))) >= 3  # launcher, plant, autopilot
    launcher.send_signal(signal.SIGINT)
    _, err = launcher.communicate(timeout=30)
    assert launcher.returncode == 130, err
    time.sleep(0.5)
    assert _children_of_run(str(out)) == []
    assert "interrupted" in err
    # The interrupted flight still left its logs behind.
    assert (out / "composite" / "plant.csv").exists()
    assert (out / "composite" / "autopilot.csv").exists()


def test_bad_scenario_is_a_clear_cli_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nname = 'x'\nduration_s = -1\nvehicle = 'nope.toml'\n")
    for module in ("plant", "autopilot"):
        r = subprocess.run([sys.executable, "-m", module, str(bad)], capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == 2
        assert "error" in r.stderr and str(bad) in r.stderr
