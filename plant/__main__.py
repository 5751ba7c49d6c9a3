"""``python -m plant``: run the simulated vehicle for a scenario and serve it over MAVLink."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mavlink_link.lockstep import LinkTimeout, RemoteAutopilot, wait_for_heartbeat
from mavlink_link.tlog import TlogWriter
from mavlink_link.udp import UdpEndpoint
from plant.build import build_plant
from plant.loop import simulate
from sitl.common.config import ConfigError
from sitl.common.logs import CsvLog
from sitl.common.scenario import load_scenario

WAIT_FOR_AUTOPILOT_S = 60.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m plant",
        description="Simulated quadrotor (Zhao et al. 2020 model) serving PX4's simulator "
        "MAVLink API over UDP: HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION and ODOMETRY out, "
        "HIL_ACTUATOR_CONTROLS in.",
    )
    p.add_argument("scenario", type=Path, help="scenario TOML file (see missions/scenarios/)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=4560, help="UDP port to bind (default 4560)")
    p.add_argument("--free-run", action="store_true",
                   help="pace to the wall clock instead of lockstep (for watching live)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="free-run: simulated seconds per wall-clock second (default 1)")
    p.add_argument("--rate", type=float, help="physics rate [Hz] (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--vehicle", type=Path, help="vehicle file (default: the scenario's)")
    p.add_argument("--sensors", metavar="PROFILE",
                   help="sensor profile: a name in missions/sensors/ (ideal, typical, mocap) or "
                   "a file (default: the scenario's [plant] sensors, else ideal)")
    p.add_argument("--seed", type=int, help="seed of every random draw (sensor noise, "
                   "turbulence; default: the scenario's [plant] seed, else 0)")
    p.add_argument("--wind", type=Path, help="wind file, e.g. missions/wind/dryden_light.toml "
                   "(default: the scenario's [plant] wind, else none)")
    p.add_argument("--no-truth", action="store_true",
                   help="send no ground truth (ODOMETRY, HIL_STATE_QUATERNION): sensors only")
    p.add_argument("--log-dir", type=Path, help="write plant.csv and simlink.tlog here")
    p.add_argument("--resend-timeout", type=float, default=0.05,
                   help="lockstep: re-send a step after this many seconds without answer")
    p.add_argument("--give-up-after", type=float, default=10.0,
                   help="lockstep: stop if a step is unanswered this long [s]")
    return p


def _positive(value: float | None, name: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a positive number, got {value}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        for value, name in ((args.speed, "--speed"), (args.rate, "--rate"),
                            (args.duration, "--duration")):
            _positive(value, name)
        scenario = load_scenario(args.scenario)
        plant = build_plant(scenario, vehicle=args.vehicle, rate_hz=args.rate,
                            sensors=args.sensors, seed=args.seed, wind=args.wind,
                            send_truth=False if args.no_truth else None)
    except ConfigError as exc:
        print(f"plant: error: {exc}", file=sys.stderr)
        return 2
    duration = args.duration or scenario.duration
    endpoint = UdpEndpoint(args.host, args.port, system_id=1, component_id=1)
    tlog = TlogWriter(args.log_dir / "simlink.tlog") if args.log_dir else None
    log = CsvLog(args.log_dir / "plant.csv", plant.log_columns) if args.log_dir else None
    try:
        peer, first_heartbeat = wait_for_heartbeat(endpoint, WAIT_FOR_AUTOPILOT_S)
        if tlog:
            tlog.write(0, first_heartbeat)
        autopilot = RemoteAutopilot(
            endpoint, peer, scenario.home, plant.dt_usec, lockstep=not args.free_run,
            speed=args.speed, resend_timeout=args.resend_timeout,
            give_up_after=args.give_up_after, tlog=tlog)
        stats = simulate(plant, autopilot, duration, log=log, progress="plant")
    except KeyboardInterrupt:
        print("plant: interrupted", file=sys.stderr)
        return 130
    except (TimeoutError, LinkTimeout) as exc:
        print(f"plant: error: {exc}", file=sys.stderr)
        return 1
    finally:
        endpoint.close()
        if tlog:
            tlog.close()
        if log:
            log.close()
    link = autopilot.stats
    print(f"plant: done, {stats.steps} steps in {stats.wall_time:.2f} s wall "
          f"({stats.real_time_factor(plant.dt_usec):.1f}x real time), "
          f"{link.resends} re-sends, {link.stale_replies} stale, {link.late_replies} late, "
          f"{endpoint.stats.bad_datagrams} bad datagrams, "
          f"{plant.rejected_commands} rejected commands", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
