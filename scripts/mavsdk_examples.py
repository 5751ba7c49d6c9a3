"""Fly MAVSDK-Python's examples against ``sitl fly`` one at a time and write the table of
docs/mavsdk-examples.md (issue 20's check: count them against what PX4 SITL passes).

Usage (a manual check, not a test: it flies every example, about half an hour):

    nice -n 10 .venv/bin/python scripts/mavsdk_examples.py --examples DIR --python PY

DIR is MAVSDK-Python's ``examples`` folder, PY a Python with MAVSDK-Python 3.x (the gRPC
binding the examples are written for; ``pip install 'mavsdk<4'``). Each example is copied to a
scratch folder and run unmodified but for the addresses (``edited``: the vehicle's and its
mavsdk_server's on free ports, so nothing else flying on the machine talks to it; a serial
device or a separate ``mavsdk_server`` becomes the SITL's). An example passes
when it exits 0 within its time (and says it caught no refusal), or, for the ones that run for
ever, when it is still running without a traceback when its time is up. Why the others fail
is in ``EXPECTED`` (checked by hand against PX4 SITL's behaviour, issue 20); a failure not in
it is shown with the example's last line of output, and an expected failure that passed is
marked so. Every example's outcome is also kept in docs/mavsdk-examples.json, so ``--only NAME
...`` reruns a few and rewrites the table with the others as they were.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run as a script from the checkout

from mavlink_link.transport import free_port  # noqa: E402
from sitl.cli import free_udp_port  # noqa: E402

OUT = ROOT / "docs" / "mavsdk-examples.md"
TIMEOUT = 120.0  # s for an example that ends by itself
STREAM_TIME = 20.0  # s an endless example streams before it counts as passed

# Category of an example that does not pass (the table's column), and why.
LACKS = "lacks"  # this vehicle lacks what PX4 SITL has
DEVICE = "device"  # needs a camera, gimbal, winch, gripper, ... PX4's default model lacks too
CLIENT = "client-side"  # the example needs what only its user can give (hardware, arguments)
CATEGORIES = {
    LACKS: "fails because this vehicle lacks it (PX4 SITL has it)",
    DEVICE: "needs a device PX4's default SITL model lacks too",
    CLIENT: "client-side: needs hardware, a keyboard, arguments or a Python package the "
            "example does not have",
}
EXPECTED: dict[str, tuple[str, str]] = {
    "camera.py": (DEVICE, "no camera component (PX4's default gz_x500 has none either)"),
    "camera_params.py": (DEVICE, "no camera component; also reads the keyboard"),
    "gimbal.py": (DEVICE, "no gimbal component"),
    "gripper.py": (DEVICE, "no gripper"),
    "winch.py": (DEVICE, "no winch"),
    "rtk_base_ublox.py": (CLIENT, "needs a u-blox RTK base station on a serial port"),
    "px4_ev_automation_keyboard.py": (CLIENT, "waits for keys on the keyboard"),
    "shell.py": (LACKS, "no MAVLink shell (SERIAL_CONTROL; PX4 SITL has its nsh); it also "
                 "needs a terminal on stdin"),
    "upload_params.py": (CLIENT, "needs a connection and a .params file as arguments"),
    "calibration.py": (LACKS, "the accelerometer calibration is UNSUPPORTED (only the gyro's "
                       "is simulated; PX4 SITL starts it and waits for the six orientations)"),
    "ftp_download_file.py": (CLIENT, "asks for /etc/extras/px4_io-v2_default.bin, a NuttX "
                             "board's file: FILE_DOES_NOT_EXIST on PX4 SITL too"),
    "offboard_from_csv.py": (CLIENT, "needs anyio, not a dependency of MAVSDK"),
}
# Examples that run until stopped (they stream, or stay connected): they pass by still running
# without a traceback after STREAM_TIME, or the time given here.
ENDLESS = {"telemetry.py", "telemetry_flight_mode.py", "telemetry_is_armed_is_in_air.py",
           "telemetry_status_text.py", "mavlink_direct_receive.py", "highres_imu.py",
           "shell.py", "transponder.py", "gripper.py", "winch.py", "gimbal.py", "camera.py",
           "camera_params.py", "goto.py", "px4_ev_automation.py",
           "manual_control.py"}  # manual_control: random sticks for ever once in the air
# s an example gets instead of TIMEOUT or STREAM_TIME: enough for what it does first
TIMES = {"goto.py": 45.0, "manual_control.py": 90.0, "px4_ev_automation.py": 45.0,
         "px4_ev_automation_keyboard.py": 20.0}
# What an example prints when it catches a refusal and goes on to exit 0 (the offboard ones)
CAUGHT = re.compile(r"failed with error")
ADDRESS = "udpin://0.0.0.0:14540"  # where the examples listen for the vehicle (MAVSDK's default)


@dataclass
class Outcome:
    example: str
    passed: bool
    how: str  # exit code, "streamed", "timeout"
    last_line: str
    wall: float  # s
    max_tilt: float  # deg, of the plant's log


def examples(folder: Path) -> list[Path]:
    """Every example script: the folder's ``*.py`` and those of its sub-folders."""
    return sorted([*folder.glob("*.py"), *folder.glob("*/*.py")])


def edited(text: str, api_port: int, grpc_port: int) -> str:
    """An example's text with its addresses on ports of its own: the vehicle's (a serial device
    or MAVSDK's default 14540 become ``api_port`` on loopback) and its own mavsdk_server's
    (``grpc_port``, instead of a separate server or the default 50051), so that nothing else
    flying on this machine (another ``sitl fly`` sends to 14540 too) talks to it."""
    address = f"udpin://127.0.0.1:{api_port}"
    text = re.sub(r'System\(mavsdk_server_address="localhost", port=50051\)', "System()", text)
    text = text.replace('"serial:///dev/ttyACM0:57600"', f'"{address}"')
    text = text.replace(ADDRESS, address)
    text = re.sub(r"\.connect\(\)", f'.connect(system_address="{address}")', text)
    text = re.sub(r"\bSystem\(\)", f"System(port={grpc_port})", text)
    return re.sub(r"\bSystem\((?=\w+=)(?!port=)", f"System(port={grpc_port}, ", text)


def prepared(example: Path, scratch: Path, api_port: int, grpc_port: int) -> Path:
    """A copy of the example's folder in ``scratch``, its addresses ``edited``."""
    folder = scratch / example.parent.name
    if not folder.exists():
        shutil.copytree(example.parent, folder, ignore=shutil.ignore_patterns("__pycache__"))
    copy = folder / example.name
    copy.write_text(edited(example.read_text(), api_port, grpc_port))
    return copy


def fly(checkout: Path, example: Path, python: str, out: Path, scratch: Path) -> Outcome:
    """Start ``sitl fly``, run the example, stop the vehicle; what happened."""
    out.mkdir(parents=True, exist_ok=True)
    api, gcs, simulator, grpc = free_udp_port(), free_udp_port(), free_udp_port(), free_port()
    with open(out / "fly.out", "w") as fly_out, open(out / "fly.err", "w") as fly_err:
        vehicle = subprocess.Popen(
            [str(checkout / ".venv" / "bin" / "sitl"), "fly", "--out", str(out / "flight"),
             "--port", str(simulator), "--api", f"127.0.0.1:{api}",
             "--gcs", f"127.0.0.1:{gcs}"], cwd=checkout, stdout=fly_out, stderr=fly_err,
            start_new_session=True)
        time.sleep(2.0)
        script = prepared(example, scratch, api, grpc)
        endless = example.name in ENDLESS
        t0 = time.monotonic()
        with open(out / "example.out", "w") as log:
            run = subprocess.Popen([python, script.name], cwd=script.parent, stdout=log,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
            try:
                code: int | None = run.wait(TIMES.get(example.name, STREAM_TIME
                                                      if endless else TIMEOUT))
            except subprocess.TimeoutExpired:
                code = None
                os.killpg(run.pid, signal.SIGKILL)
                run.wait()
        wall = time.monotonic() - t0
        os.killpg(vehicle.pid, signal.SIGINT)
        try:
            vehicle.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(vehicle.pid, signal.SIGKILL)
            vehicle.wait()
    text = (out / "example.out").read_text(errors="replace")
    lines = [line for line in text.splitlines() if line.strip()
             and "FutureWarning" not in line and not line.startswith(("  To ", "  from "))]
    traceback = "Traceback" in text or CAUGHT.search(text) is not None
    if code is None:
        passed, how = endless and not traceback and len(lines) > 1, "streamed" if endless \
            else "timeout"
    else:
        passed, how = code == 0 and not traceback, f"exit {code}"
    return Outcome(example.name, passed, how, lines[-1][:120] if lines else "", wall,
                   _max_tilt(out / "flight" / "plant.csv"))


def _max_tilt(plant_csv: Path) -> float:
    """The largest tilt in the plant's log (deg; 0 without a log)."""
    if not plant_csv.exists():
        return 0.0
    tilt = 0.0
    with open(plant_csv) as f:
        for row in csv.DictReader(f):
            c = math.cos(float(row["phi"])) * math.cos(float(row["theta"]))
            tilt = max(tilt, math.degrees(math.acos(max(-1.0, min(1.0, c)))))
    return tilt


def table(outcomes: list[Outcome], mavsdk_version: str) -> str:
    """docs/mavsdk-examples.md: the counts, then one row per example."""
    rows, counts = [], {"pass": 0, **{k: 0 for k in CATEGORIES}, "unexplained": 0}
    for o in outcomes:
        category, reason = EXPECTED.get(o.example, ("", ""))
        if o.passed:
            key, shown = "pass", "pass" + (" (expected to fail)" if category else "")
            reason = "" if not category else reason
        elif category:
            key, shown = category, category
        else:
            key, shown, reason = "unexplained", "FAIL", f"unexplained: {o.last_line}"
        counts[key] += 1
        rows.append(f"| {o.example} | {shown} | {reason} | {o.how} | {o.wall:.0f} | "
                    f"{o.max_tilt:.1f} |")
    summary = "\n".join(f"- {counts[k]} {CATEGORIES[k]}" for k in CATEGORIES)
    return f"""# MAVSDK-Python's examples against `sitl fly`

Written by `scripts/mavsdk_examples.py` (rerun it to refresh; do not edit by hand). Each of
MAVSDK-Python's examples ({len(outcomes)}) was run unmodified but for the address, on MAVSDK-Python
{mavsdk_version}, against a fresh `sitl fly` of this checkout, one at a time.

**{counts["pass"]} of {len(outcomes)} pass.** Of the rest:
{summary}
- {counts["unexplained"]} unexplained

| example | result | why | how it ended | wall s | max tilt deg |
|---|---|---|---|---|---|
""" + "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--examples", type=Path, default=os.environ.get("MAVSDK_EXAMPLES"),
                   help="MAVSDK-Python's examples folder (env MAVSDK_EXAMPLES)")
    p.add_argument("--python", default=os.environ.get("MAVSDK3_PYTHON"),
                   help="a Python with MAVSDK-Python 3.x (env MAVSDK3_PYTHON)")
    p.add_argument("--only", nargs="*", default=None,
                   help="these examples only (file names); the others keep their last outcome "
                   "(the .json beside --out)")
    p.add_argument("--work", type=Path, default=None, help="keep the flights' logs here")
    p.add_argument("--out", type=Path, default=OUT)
    a = p.parse_args(argv)
    if a.examples is None or not a.examples.is_dir():
        print(f"mavsdk_examples: --examples: {a.examples} is not a folder", file=sys.stderr)
        return 2
    if a.python is None or shutil.which(a.python) is None:
        print(f"mavsdk_examples: --python: {a.python} is not a Python", file=sys.stderr)
        return 2
    version = subprocess.run([a.python, "-c", "import importlib.metadata as m; "
                              "print(m.version('mavsdk'))"], capture_output=True, text=True)
    if version.returncode != 0:
        print(f"mavsdk_examples: --python: {a.python} has no mavsdk", file=sys.stderr)
        return 2
    chosen = [e for e in examples(a.examples) if a.only is None or e.name in a.only]
    results = a.out.with_suffix(".json")  # every example's last outcome: --only updates it
    kept = {}
    if a.only is not None and results.exists():
        kept = {o["example"]: Outcome(**o) for o in json.loads(results.read_text())}
    work = a.work or Path(tempfile.mkdtemp(prefix="mavsdk_examples_"))
    scratch = Path(tempfile.mkdtemp(prefix="mavsdk_examples_src_"))
    outcomes = []
    for example in chosen:
        o = fly(ROOT, example, a.python, work / example.stem, scratch)
        print(f"{o.example}: {'pass' if o.passed else 'fail'} ({o.how}, {o.wall:.0f} s, "
              f"tilt {o.max_tilt:.1f} deg) {o.last_line}", flush=True)
        outcomes.append(o)
    everything = sorted({**kept, **{o.example: o for o in outcomes}}.values(),
                        key=lambda o: o.example)
    results.write_text(json.dumps([asdict(o) for o in everything], indent=1) + "\n")
    a.out.write_text(table(everything, version.stdout.strip()))
    print(f"wrote {a.out} (logs in {work})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
