"""``sitl``: the console script that launches the pair and turns finished flights into a report.

``sitl run SCENARIO`` starts the plant and the autopilot as two OS processes on free ports for
each controller to compare (any registered in :mod:`autopilot.control.registry`; default: the
scenario's ``compare`` list, else the paper's pair), waits for each flight to finish, stops
both cleanly (also on Ctrl-C, leaving no process behind) and writes a run folder: per flight
``plant.csv``, ``autopilot.csv``, ``timeseries.csv`` and ``simlink.tlog``; for the run
``metrics.json``, ``summary.txt`` and the PNG figures.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from autopilot.build import scenario_gain_files, select_gains
from autopilot.control.gains import gain_file_family
from autopilot.control.registry import DEFAULT_COMPARISON, DEFAULT_KIND, ControllerKind
from autopilot.estimation.registry import DEFAULT_ESTIMATOR, ESTIMATORS, check_estimator
from plant.build import check_seed, plant_seed
from sitl import report
from sitl.common.config import ConfigError
from sitl.common.scenario import Scenario, load_scenario
from sitl.common.sensor_profile import scenario_profile
from sitl.simulate import fly_in_process

MISSIONS = Path(__file__).resolve().parents[1] / "missions"
GROUND_STATION = MISSIONS / "scenarios" / "ground_station.toml"


@dataclass(frozen=True)
class FlightOptions:
    """What `sitl run` can change about a flight besides the controller and gains (None: the
    scenario's)."""

    estimator: str | None = None
    sensors: str | None = None
    wind: Path | None = None
    seed: int | None = None
    vehicle: Path | None = None
    no_truth: bool = False

    def plant_args(self) -> list[str]:
        args: list[str] = []
        for flag, value in (("--sensors", self.sensors), ("--wind", self.wind),
                            ("--seed", self.seed), ("--vehicle", self.vehicle)):
            if value is not None:
                args += [flag, str(value)]
        return args + (["--no-truth"] if self.no_truth else [])

    def autopilot_args(self) -> list[str]:
        args: list[str] = []
        for flag, value in (("--estimator", self.estimator), ("--sensors", self.sensors)):
            if value is not None:
                args += [flag, str(value)]
        return args

    def describe(self, scenario: Scenario) -> dict[str, object]:
        """The run's estimator, sensor profile, wind and seed, for metrics and the summary
        (each as the flight uses it: the option, else the scenario's)."""
        plant = scenario.plant
        wind = self.wind or plant.get("wind")
        estimator = self.estimator or scenario.autopilot.get("estimator", DEFAULT_ESTIMATOR)
        return {
            "estimator": estimator,
            "sensors": scenario_profile(scenario, self.sensors).name,
            "wind": "none" if wind is None else (str(wind) if not isinstance(wind, dict)
                                                 else "[plant.wind] table"),
            "seed": plant_seed(scenario) if self.seed is None else self.seed,
            "vehicle": str(self.vehicle or scenario.vehicle_path),
            "truth_sent": not self.no_truth and plant.get("send_truth", True) is not False,
        }


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that is free right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _stop(process: subprocess.Popen, timeout: float = 5.0) -> None:
    """SIGINT, then SIGTERM, then SIGKILL: a child never outlives the launcher."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if process.poll() is not None:
            return
        process.send_signal(sig)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            continue


def fly(
    scenario: Path, out_dir: Path, controller: str, gains: Path | None = None,
    free_run: bool = False, speed: float = 1.0, duration: float | None = None,
    extra_plant: list[str] | None = None, quiet: bool = False, port: int | None = None,
    autopilot_target: int | None = None, extra_autopilot: list[str] | None = None,
    gcs: tuple[str, str] | None = None, flight: FlightOptions | None = None,
) -> int:
    """One flight through both processes. Returns the plant's exit code (0 on success).

    ``flight`` carries the estimator, sensor profile, wind, seed and vehicle options to the
    process they belong to (the profile to both: the plant measures with it, the autopilot's
    estimator is set up for it).

    ``port`` is the plant's UDP port (default: a free one); ``autopilot_target`` the port the
    autopilot sends to (default: the plant's; tests put a lossy relay in between). ``gcs`` is
    (ground-station address, API address) for telemetry; None (the default) opens no
    ground-station link at all, so nothing outside can see or steer the flight.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    port = port or free_udp_port()
    python = sys.executable
    plant_cmd = [python, "-m", "plant", str(scenario), "--port", str(port),
                 "--log-dir", str(out_dir)]
    if free_run:
        plant_cmd += ["--free-run", "--speed", str(speed)]
    if duration:
        plant_cmd += ["--duration", str(duration)]
    options = flight or FlightOptions()
    plant_cmd += options.plant_args() + (extra_plant or [])
    target = autopilot_target or port
    autopilot_cmd = [python, "-m", "autopilot", str(scenario), "--plant", f"127.0.0.1:{target}",
                     "--controller", controller, "--log-dir", str(out_dir)]
    if gains:
        autopilot_cmd += ["--gains", str(gains)]
    autopilot_cmd += ["--no-gcs"] if gcs is None else ["--gcs", gcs[0], "--api", gcs[1]]
    autopilot_cmd += options.autopilot_args() + (extra_autopilot or [])
    stderr = subprocess.DEVNULL if quiet else None
    # Children get their own process group, so the launcher alone handles Ctrl-C and stops them
    # in order (the autopilot must still write its log after the plant is gone).
    plant = subprocess.Popen(plant_cmd, stderr=stderr, start_new_session=True)
    autopilot = None
    try:
        time.sleep(0.2)  # let the plant bind before the first HEARTBEAT (re-sent at 1 Hz anyway)
        autopilot = subprocess.Popen(autopilot_cmd, stderr=stderr, start_new_session=True)
        while plant.poll() is None:
            if autopilot.poll() is not None:
                print(f"sitl: the autopilot exited early (code {autopilot.returncode})",
                      file=sys.stderr)
                break
            time.sleep(0.05)
        return plant.wait() if plant.poll() is None else plant.returncode
    finally:
        _stop(plant)
        if autopilot is not None:
            _stop(autopilot)


def _controllers(scenario: Scenario, names: str | None) -> list[ControllerKind]:
    """The kinds to fly: the comma-separated ``names``, else the scenario's ``compare`` list,
    else the paper's pair. Raises ConfigError listing the registered names."""
    where = f"{scenario.path}: [autopilot] compare"
    if names:
        chosen: object = [name.strip() for name in names.split(",")]
        where = "--controllers"
    else:
        chosen = scenario.autopilot.get("compare", [k.value for k in DEFAULT_COMPARISON])
    if not isinstance(chosen, list) or not chosen:
        raise ConfigError(f"{where} must be a list of controller names")
    return [ControllerKind.parse(name, where) for name in chosen]


def _gains_for(scenario: Scenario, kind: ControllerKind,
               override: Path | None) -> tuple[Path | None, str]:
    """The ``--gains`` file to pass to ``kind``'s flight (``override`` if it is of ``kind``'s
    family, else None) and the name of the gains that flight flies, for the metrics."""
    passed = override if override and gain_file_family(override) == kind.family else None
    path, gains = select_gains(kind, scenario_gain_files(scenario), passed)
    return passed, gains.name if path is not None else f"{gains.name} (defaults)"


def cmd_run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    controllers = _controllers(scenario, args.controllers)
    if args.gains and all(gain_file_family(args.gains) != k.family for k in controllers):
        raise ConfigError(f"{args.gains}: '{gain_file_family(args.gains)}' gains, used by none "
                          f"of the controllers {', '.join(k.value for k in controllers)}")
    options = _flight_options(args)
    described = options.describe(scenario)  # checks the profile, estimator and seed up front
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = args.out or Path("runs") / f"{scenario.name}-{stamp}"
    runs, metrics = {}, {}
    gcs = None if args.gcs is None else (args.gcs, args.api)
    for kind in controllers:
        c = kind.value
        gains, gains_name = _gains_for(scenario, kind, args.gains)
        flight_dir = run_dir / c
        how = "in one process" if args.in_process else "through both processes"
        print(f"sitl: flying {scenario.name} with the {c} controller (gains {gains_name}, "
              f"{described['estimator']} estimator, {described['sensors']} sensors, wind "
              f"{described['wind']}, seed {described['seed']}) {how} -> {flight_dir}",
              file=sys.stderr, flush=True)
        if args.in_process:
            flight_dir.mkdir(parents=True, exist_ok=True)
            fly_in_process(args.scenario, flight_dir, c, gains, args.duration,
                           progress="sitl", estimator=options.estimator,
                           sensors=options.sensors, wind=options.wind, seed=options.seed,
                           vehicle=options.vehicle,
                           send_truth=False if options.no_truth else None)
            code = 0
        else:
            code = fly(args.scenario, flight_dir, c, gains, args.free_run, args.speed,
                       args.duration, gcs=gcs, flight=options)
        if code != 0:
            print(f"sitl: the {c} flight failed (plant exit code {code})", file=sys.stderr)
            return code
        ts = report.merge_logs(flight_dir / "plant.csv", flight_dir / "autopilot.csv",
                               flight_dir / "timeseries.csv")
        runs[c] = ts
        metrics[c] = report.compute_metrics(ts) | {"controller": c, "gains": gains_name,
                                                    **described}
    if not args.no_plots:
        print("sitl: writing plots", file=sys.stderr, flush=True)
    report.write_report(run_dir, runs if not args.no_plots else {}, metrics)
    print(report.format_metrics_table(metrics))
    print(f"\nrun folder: {run_dir}")
    return 0


def _flight_options(args: argparse.Namespace) -> FlightOptions:
    """The estimator, sensor, wind, seed and vehicle options of `sitl run`, checked."""
    if args.estimator is not None:
        check_estimator(args.estimator, "--estimator")
    if args.seed is not None:
        check_seed(args.seed, "--seed")
    for path, flag in ((args.wind, "--wind"), (args.vehicle, "--vehicle")):
        if path is not None and not path.is_file():
            raise ConfigError(f"{flag} {path}: no such file")
    return FlightOptions(args.estimator, args.sensors, args.wind, args.seed, args.vehicle,
                         args.no_truth)


def cmd_fly(args: argparse.Namespace) -> int:
    """One live flight for ground stations: free-run at 1x by default, until Ctrl-C."""
    scenario = load_scenario(args.scenario)
    out = args.out or Path("runs") / f"{scenario.name}-{datetime.now():%Y%m%d-%H%M%S}"
    extra: list[str] = []
    if args.mission:
        extra += ["--mission", str(args.mission)]
    controller = args.controller or scenario.autopilot.get("controller", DEFAULT_KIND.value)
    print(f"sitl: vehicle up; ground stations: udp {args.gcs} (QGroundControl, MAVProxy), "
          f"{args.api} (MAVSDK); logs in {out}. Ctrl-C stops.", file=sys.stderr, flush=True)
    return fly(args.scenario, out, controller, args.gains, free_run=not args.lockstep,
               speed=args.speed, duration=args.duration, extra_autopilot=extra,
               gcs=(args.gcs, args.api))


def cmd_report(args: argparse.Namespace) -> int:
    """Rebuild metrics and plots from an existing run folder."""
    runs, metrics = {}, {}
    flown = _flown_as(args.run_dir / "metrics.json")
    for flight in sorted(p for p in args.run_dir.iterdir() if (p / "plant.csv").exists()):
        ts = report.merge_logs(flight / "plant.csv", flight / "autopilot.csv",
                               flight / "timeseries.csv")
        runs[flight.name] = ts
        metrics[flight.name] = report.compute_metrics(ts) | flown.get(flight.name, {})
    if not runs:
        raise ConfigError(f"{args.run_dir}: no flight folders with plant.csv")
    report.write_report(args.run_dir, runs, metrics)
    print(report.format_metrics_table(metrics))
    return 0


RUN_KEYS = ("controller", "gains", "estimator", "sensors", "wind", "seed", "vehicle",
            "truth_sent")


def _flown_as(metrics_json: Path) -> dict[str, dict[str, object]]:
    """What each flight of an earlier report flew with (controller, gains, estimator, sensors,
    wind, seed, ...), so a re-plot keeps saying it; nothing if there is no readable report."""
    try:
        old = json.loads(metrics_json.read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(old, dict):
        return {}
    return {label: {k: m[k] for k in RUN_KEYS if k in m}
            for label, m in old.items() if isinstance(m, dict)}


def cmd_paper_table(args: argparse.Namespace) -> int:
    """Fly the README's paper-table columns and print the table (or write it into a file)."""
    from sitl import paper_table

    table = paper_table.render(paper_table.fly_columns())
    if args.write:
        paper_table.write_into(args.write, table)
        print(f"sitl: table written into {args.write}", file=sys.stderr)
    else:
        print(table)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly a scenario through both processes and report")
    run.add_argument("scenario", type=Path,
                     help="scenario TOML file, e.g. missions/scenarios/zhao2020_sec4.toml")
    names = ControllerKind.names()
    run.add_argument("--controllers", help=f"comma-separated, of: {','.join(names)} (default: "
                     "the scenario's 'compare' list, else "
                     f"{','.join(k.value for k in DEFAULT_COMPARISON)})")
    run.add_argument("--gains", type=Path, help="gain file for the flights of its family "
                     "(default: the scenario's file of each controller's family)")
    run.add_argument("--estimator", choices=ESTIMATORS,
                     help=f"state estimator (default: the scenario's, else {DEFAULT_ESTIMATOR}; "
                     "'truth' is the paper's idealised loop)")
    run.add_argument("--sensors", metavar="PROFILE", help="sensor profile: ideal, typical, "
                     "mocap (missions/sensors/) or a file (default: the scenario's, else ideal)")
    run.add_argument("--wind", type=Path, help="wind file, e.g. missions/wind/dryden_light.toml")
    run.add_argument("--seed", type=int, help="seed of sensor noise and turbulence (default: "
                     "the scenario's [plant] seed, else 0)")
    run.add_argument("--vehicle", type=Path, help="the plant's vehicle file, e.g. one with motor "
                     "lag (the controller keeps the scenario's model)")
    run.add_argument("--no-truth", action="store_true",
                     help="the plant sends no ground truth: the autopilot flies on its sensors")
    run.add_argument("--out", type=Path, help="run folder (default: runs/<scenario>-<time>)")
    run.add_argument("--duration", type=float, help="simulated seconds (default: scenario's)")
    run.add_argument("--free-run", action="store_true", help="wall-clock paced, not lockstep")
    run.add_argument("--speed", type=float, default=1.0, help="free-run speed factor")
    run.add_argument("--no-plots", action="store_true", help="metrics only, no PNG figures")
    run.add_argument("--in-process", action="store_true",
                     help="plant and flight stack in this process (same logs as the pair)")
    run.add_argument("--gcs", metavar="HOST:PORT",
                     help="also serve ground stations, sending telemetry to HOST:PORT (default: "
                     "none, so nobody outside can steer the experiment)")
    run.add_argument("--api", default="127.0.0.1:14540", metavar="HOST:PORT",
                     help="with --gcs: where API-client telemetry goes (MAVSDK)")
    run.set_defaults(func=cmd_run)
    live = sub.add_parser("fly", help="run the pair for ground stations (free-run, live)")
    live.add_argument("scenario", type=Path, nargs="?",
                      default=GROUND_STATION, help="scenario (default: ground_station.toml)")
    live.add_argument("--mission", type=Path, help="mission file (.plan / WPL) to preload")
    live.add_argument("--controller", choices=names)
    live.add_argument("--gains", type=Path)
    live.add_argument("--gcs", default="127.0.0.1:14550", help="ground-station address")
    live.add_argument("--api", default="127.0.0.1:14540", help="API-client address")
    live.add_argument("--lockstep", action="store_true", help="lockstep instead of free-run")
    live.add_argument("--speed", type=float, default=1.0, help="free-run speed factor")
    live.add_argument("--duration", type=float, help="simulated seconds (default: scenario's)")
    live.add_argument("--out", type=Path, help="log folder")
    live.set_defaults(func=cmd_fly)
    table = sub.add_parser("paper-table", help="fly the paper's experiment for each README "
                           "column (in one process) and print the claims table")
    table.add_argument("--write", type=Path, metavar="README",
                       help="replace the table between the markers in this file")
    table.set_defaults(func=cmd_paper_table)
    rep = sub.add_parser("report", help="recompute metrics and plots of a run folder")
    rep.add_argument("run_dir", type=Path)
    rep.set_defaults(func=cmd_report)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # A SIGTERM to the launcher stops the flight like Ctrl-C does (children are stopped in fly).
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sitl: interrupted, both processes stopped", file=sys.stderr)
        return 130


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    sys.exit(main())
