"""``sitl``: the console script that launches the pair and turns finished flights into a report.

``sitl run SCENARIO`` starts the plant and the autopilot as two OS processes on free ports for
each controller to compare (any registered in :mod:`autopilot.control.registry`, or a class of
your own, ``pkg.module:Class`` or ``file.py:Class``; default: the scenario's ``compare`` list,
else the paper's pair), waits for each flight to finish, stops
both cleanly (also on Ctrl-C, leaving no process behind) and writes a run folder: per flight
``plant.csv``, ``autopilot.csv``, ``flight.ulg`` (a PX4 ULog), ``timeseries.csv`` and
``simlink.tlog``; for the run ``metrics.json``, ``summary.txt`` and the PNG figures.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import NoReturn

from autopilot.build import AutopilotSetup, load_setup, scenario_gain_files, select_gains
from autopilot.control.gains import family_of, load_gains
from autopilot.control.registry import (
    DEFAULT_COMPARISON,
    DEFAULT_KIND,
    ControllerKind,
    Kind,
    parse_controller,
)
from autopilot.estimation.registry import DEFAULT_ESTIMATOR, ESTIMATORS, check_estimator
from autopilot.mission.files import load_mission
from mavlink_link.lockstep import speed_error
from mavlink_link.transport import free_port
from plant.build import build_plant, check_seed, plant_seed
from sitl import __version__
from sitl.simulate import fly_in_process
from sitl_common.aot import build_if_missing
from sitl_common.config import (
    SMALL_FILE_BYTES,
    ConfigError,
    check_port,
    cli_number,
    cli_port,
    output_folder,
    read_text,
    shown,
)
from sitl_common.errors import guarded
from sitl_common.jit import announce_compiling
from sitl_common.logs import LIVE_LOG_RATE_HZ
from sitl_common.missions import SHIPPED, argument
from sitl_common.outcome import clear_outcomes, crash_summary, read_outcomes
from sitl_common.scenario import MAX_DURATION_S, Scenario, load_scenario
from sitl_common.sensor_profile import scenario_profile
from sitl_common.stopping import exit_now

GROUND_STATION = SHIPPED / "scenarios" / "ground_station.toml"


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
        port: int = s.getsockname()[1]
        return port


STOP_WAIT_S = 1.5  # after SIGTERM, before SIGKILL: the children close their logs well within
AUTOPILOT_GRACE_S = 2.0  # the autopilot ends first when the plant says "finished"
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with(parent: int) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets SIGTERM when the launcher dies, even by SIGKILL
    (Linux's PR_SET_PDEATHSIG), so it closes its logs and never outlives the launcher."""

    def preexec() -> None:
        if sys.platform.startswith("linux"):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        if os.getppid() != parent:  # the launcher died before prctl took effect
            os._exit(1)

    return preexec


def _start(cmd: list[str], stderr: int | None, pass_fds: tuple[int, ...] = ()
           ) -> subprocess.Popen[bytes]:
    """A child in its own session (Ctrl-C reaches only the launcher, which stops the children
    in order) that dies with the launcher."""
    return subprocess.Popen(cmd, stderr=stderr, start_new_session=True, pass_fds=pass_fds,
                            preexec_fn=_die_with(os.getpid()))


PLANT_READY_WAIT_S = 600.0  # its kernels' first compile on a loaded machine, well within


def _wait_for_bind(plant: subprocess.Popen[bytes], ready: int) -> int | None:
    """Wait until the plant writes its line on the ``ready`` pipe (``--ready-fd``: it serves
    its port): None. If it ends first (a taken port: its one-line error, exit 2), 2: the
    autopilot is never started, so it never reaches another program on that port."""
    with os.fdopen(ready, "rb") as pipe:
        deadline = time.monotonic() + PLANT_READY_WAIT_S
        while time.monotonic() < deadline:
            if select.select([pipe], [], [], 0.2)[0]:
                if pipe.readline():
                    return None
                break  # the pipe closed unwritten: the plant is exiting
    try:
        code = _shell_code(plant.wait(STOP_WAIT_S))
    except subprocess.TimeoutExpired:
        print(f"sitl: the plant did not serve its port within {PLANT_READY_WAIT_S:g} s",
              file=sys.stderr)
        return 2
    if code != 2:  # 2: a ConfigError, which the plant has said in one line
        print(f"sitl: the plant exited with code {code} before serving its port",
              file=sys.stderr)
    return 2


def _stop(*processes: subprocess.Popen[bytes] | None, timeout: float = STOP_WAIT_S) -> None:
    """SIGTERM to every child still running (each closes its logs and exits), SIGKILL to any
    still there after ``timeout``: a child never outlives the launcher."""
    running = [p for p in processes if p is not None and p.poll() is None]
    for p in running:
        p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for p in running:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"sitl: pid {p.pid} did not stop within {timeout:g} s; killed",
                  file=sys.stderr)
            p.kill()
            p.wait()


def _shell_code(code: int) -> int:
    """A child's exit code as a shell reports it: killed by signal N is 128 + N."""
    return 128 - code if code < 0 else code


def _supervise(plant: subprocess.Popen[bytes], autopilot: subprocess.Popen[bytes]) -> int:
    """Wait until either child ends; 0 if the flight finished, else non-zero (a child killed by
    a signal: 128 + its number), saying why. The caller stops whichever is left."""
    while True:
        code = plant.poll()
        if code is not None:
            if code != 0:
                print(f"sitl: the plant exited with code {code}; stopping the autopilot",
                      file=sys.stderr)
            return _shell_code(code)
        code = autopilot.poll()
        if code is not None:
            if code == 0:  # the plant said the flight is over: it is closing its logs
                try:
                    if plant.wait(AUTOPILOT_GRACE_S) == 0:
                        return 0
                except subprocess.TimeoutExpired:
                    pass
            print(f"sitl: the autopilot exited with code {code} before the plant finished; "
                  "stopping the plant", file=sys.stderr)
            return _shell_code(code) or 1
        time.sleep(0.05)


def check_flight(scenario: Path, controller: str, gains: Path | None = None,
                 mission: Path | None = None,
                 flight: FlightOptions | None = None) -> AutopilotSetup:
    """Read every file a flight will use, as both processes will, before either starts: a
    bad one is a ConfigError naming it (exit code 2), not a child's traceback."""
    sc = load_scenario(scenario)
    o = flight or FlightOptions()
    build_plant(sc, vehicle=o.vehicle, sensors=o.sensors, seed=o.seed, wind=o.wind,
                send_truth=False if o.no_truth else None)
    setup = load_setup(sc, controller=controller, gains=gains, quiet=True,
                       estimator=o.estimator, sensors=o.sensors)
    if mission is not None:
        load_mission(mission)
    return setup


# An unpaced lockstep flight (an experiment: `sitl run`, the tests' flights): how long the plant
# re-sends the first step for the autopilot's first answer before it would run free. The
# autopilot warms its stack up after its first HEARTBEAT (a cold compile on a loaded machine is
# well within), so an experiment never flies a step it did not answer. A paced flight (`sitl
# fly`, live) keeps the plant's 5 s, as PX4's simulators run free until PX4's first answer.
WARM_UP_WAIT_S = 300.0


def fly(
    scenario: Path, out_dir: Path, controller: str, gains: Path | None = None,
    free_run: bool = False, speed: float | None = None, duration: float | None = None,
    extra_plant: list[str] | None = None, quiet: bool = False, port: int | None = None,
    autopilot_target: int | None = None, extra_autopilot: list[str] | None = None,
    gcs: tuple[str, str] | None = None, mission: Path | None = None,
    log_rate: float | None = None, flight: FlightOptions | None = None,
    transport: str = "udp", instance: int = 0, first_answer_wait: float | None = None,
) -> int:
    """One flight through both processes: 0 when it finished, else the failing process's
    exit code (1 if it exited with 0 too early; 2 if the plant could not serve its port, when
    the autopilot is never started). Whichever child ends first, the other is
    stopped within :data:`STOP_WAIT_S`; the files are checked first (ConfigError).

    ``speed`` is the plant's ``--speed``: lockstep paced at that many times the wall clock
    (0: as fast as the pair can), or free-run's speed; None (the default): 0 in lockstep (an
    experiment, unpaced), 1 in free-run.

    ``port`` is the plant's UDP port (default: a free one); ``autopilot_target`` the port the
    autopilot sends to (default: the plant's; tests put a lossy relay in between). ``gcs`` is
    (ground-station address, API address) for telemetry; None (the default) opens no
    ground-station link at all, so nothing outside can see or steer the flight. ``log_rate``
    is the steps per simulated second the logs keep (default: every step in lockstep,
    :data:`LIVE_LOG_RATE_HZ` in free-run). ``transport`` is how the autopilot reaches the plant
    (``udp`` or ``tcp``; the plant offers both); ``instance`` is PX4 SITL's ``-i N`` (system id
    N + 1). ``first_answer_wait`` is the plant's ``--first-answer-wait`` (None:
    :data:`WARM_UP_WAIT_S` for an unpaced lockstep flight, else the plant's 5 s). ``flight``
    carries the estimator, sensor profile,
    wind, seed and vehicle options to the process they belong to (the profile to both: the
    plant measures with it, the autopilot's estimator is set up for it).
    """
    options = flight or FlightOptions()
    check_flight(scenario, controller, gains, mission, options)
    out_dir.mkdir(parents=True, exist_ok=True)
    clear_outcomes(out_dir)
    port = port or free_port()
    if log_rate is None:
        log_rate = LIVE_LOG_RATE_HZ if free_run else 0.0
    python = sys.executable
    plant_cmd = [python, "-m", "plant", str(scenario), "--port", str(port),
                 "--log-dir", str(out_dir), "--log-rate", str(log_rate), "--no-reconnect"]
    if speed is None:
        speed = 1.0 if free_run else 0.0
    if first_answer_wait is None and not free_run and speed == 0:
        first_answer_wait = WARM_UP_WAIT_S
    plant_cmd += ["--speed", str(speed)] + (["--free-run"] if free_run else [])
    if duration:
        plant_cmd += ["--duration", str(duration)]
    if first_answer_wait is not None:
        plant_cmd += ["--first-answer-wait", str(first_answer_wait)]
    plant_cmd += options.plant_args() + (extra_plant or [])
    target = autopilot_target or port
    autopilot_cmd = [python, "-m", "autopilot", str(scenario), "--plant",
                     f"{transport}://127.0.0.1:{target}", "-i", str(instance),
                     "--controller", controller, "--log-dir", str(out_dir),
                     "--log-rate", str(log_rate)]
    if gains:
        autopilot_cmd += ["--gains", str(gains)]
    if mission:
        autopilot_cmd += ["--mission", str(mission)]
    autopilot_cmd += ["--no-gcs"] if gcs is None else ["--gcs", gcs[0], "--api", gcs[1]]
    autopilot_cmd += options.autopilot_args() + (extra_autopilot or [])
    stderr = subprocess.DEVNULL if quiet else None
    ready, said = os.pipe()
    plant = _start(plant_cmd + ["--ready-fd", str(said)], stderr, pass_fds=(said,))
    os.close(said)
    autopilot = None
    try:
        failed = _wait_for_bind(plant, ready)
        if failed is not None:
            return failed
        autopilot = _start(autopilot_cmd, stderr)
        return _supervise(plant, autopilot)
    finally:
        _stop(plant, autopilot)


def _controllers(scenario: Scenario, names: str | None) -> list[Kind]:
    """The kinds to fly: the comma-separated ``names``, else the scenario's ``compare`` list,
    else the paper's pair; a name may be a class of your own (``module:Class``,
    ``file.py:Class``: from the working folder on the command line, from the scenario's folder
    in it). Raises ConfigError listing the registered names; two with one label (their run
    folders' name) are one too many."""
    where = f"{scenario.path}: [autopilot] compare"
    base: Path | None = scenario.path.parent
    if names:
        chosen: object = [name.strip() for name in names.split(",")]
        where, base = "--controllers", None
    else:
        chosen = scenario.autopilot.get("compare", [k.value for k in DEFAULT_COMPARISON])
    if not isinstance(chosen, list) or not chosen:
        raise ConfigError(f"{where} must be a list of controller names")
    kinds = [parse_controller(name, where, base) for name in chosen]
    labels = [k.label for k in kinds]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"{where}: two controllers called the same ({', '.join(labels)})")
    return kinds


def _fits(kind: Kind, gains_file: Path) -> bool:
    """Whether ``gains_file`` holds the gains ``kind`` takes (its gain dataclass)."""
    return type(load_gains(gains_file)) is kind.gains_type


def _gains_for(scenario: Scenario, kind: Kind,
               override: Path | None) -> tuple[Path | None, str]:
    """The ``--gains`` file to pass to ``kind``'s flight (``override`` if it is of ``kind``'s
    family, else None) and the name of the gains that flight flies, for the metrics."""
    passed = override if override and _fits(kind, override) else None
    path, gains = select_gains(kind, scenario_gain_files(scenario), passed)
    return passed, gains.name if path is not None else f"{gains.name} (defaults)"



def cmd_run(args: argparse.Namespace) -> int:
    from sitl.report.metrics import compute_metrics
    from sitl.report.observers import flown_with
    from sitl.report.summary import format_metrics_table, write_report
    from sitl.report.timeseries import merge_logs

    scenario = load_scenario(args.scenario)
    controllers = _controllers(scenario, args.controllers)
    if args.gains and not any(_fits(k, args.gains) for k in controllers):
        raise ConfigError(f"{args.gains}: '{family_of(load_gains(args.gains))}' gains, used by "
                          f"none of the controllers {', '.join(k.label for k in controllers)}")
    options = _flight_options(args)
    described = options.describe(scenario)  # checks the profile, estimator and seed up front
    chosen = {kind: _gains_for(scenario, kind, args.gains) for kind in controllers}
    setups = {kind: check_flight(args.scenario, kind.value, gains, flight=options)
              for kind, (gains, _) in chosen.items()}  # before the first flies
    build_if_missing("sitl")  # the kernels ahead of time, once: the pair starts without numba
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = output_folder(args.out or Path("runs") / f"{scenario.name}-{stamp}", "--out")
    runs, metrics = {}, {}
    gcs = None if args.gcs is None else (args.gcs, args.api)
    for kind, (gains, gains_name) in chosen.items():
        c = kind.label
        flight_dir = run_dir / c
        how = "in one process" if args.in_process else "through both processes"
        print(f"sitl: flying {scenario.name} with the {c} controller (gains {gains_name}, "
              f"{described['estimator']} estimator, {described['sensors']} sensors, wind "
              f"{described['wind']}, seed {described['seed']}) {how} -> {flight_dir}",
              file=sys.stderr, flush=True)
        if args.in_process:
            flight_dir.mkdir(parents=True, exist_ok=True)
            fly_in_process(args.scenario, flight_dir, kind.value, gains, args.duration,
                           progress="sitl", estimator=options.estimator,
                           sensors=options.sensors, wind=options.wind, seed=options.seed,
                           vehicle=options.vehicle,
                           send_truth=False if options.no_truth else None)
            code = 0
        else:
            code = fly(args.scenario, flight_dir, kind.value, gains, args.free_run,
                       args.speed if args.free_run else 0.0, args.duration, gcs=gcs,
                       flight=options)
        if code != 0:
            print(f"sitl: the {c} flight failed (exit code {code})", file=sys.stderr)
            return code
        trajectory = setups[kind].trajectory
        t_end = _metrics_window(flight_dir, trajectory.duration if trajectory else None,
                                args.duration or scenario.duration)
        ts = merge_logs(flight_dir / "plant.csv", flight_dir / "autopilot.csv",
                        flight_dir / "timeseries.csv", t_end)
        runs[c] = ts
        outcome = _said_outcome(flight_dir, f"the {c} flight")
        metrics[c] = compute_metrics(ts) | {"controller": c, "gains": gains_name,
                                            "t_end_s": t_end, **described,
                                            **flown_with(setups[kind]),
                                            **outcome}
    if not args.no_plots:
        print("sitl: writing plots", file=sys.stderr, flush=True)
    write_report(run_dir, runs if not args.no_plots else {}, metrics)
    print(format_metrics_table(metrics))
    print(f"\nrun folder: {run_dir}")
    return 1 if any(m["crash"] for m in metrics.values()) else 0


def _said_outcome(flight_dir: Path, what: str) -> dict[str, object]:
    """How the flight ended as both processes saw it (``sitl_common.outcome``), with its
    ``crash`` summary ("crashed at t = ..."; None: neither saw anything), said on stderr."""
    outcome = read_outcomes(flight_dir)
    crash = crash_summary(outcome)
    if crash:
        print(f"sitl: {what} {crash}", file=sys.stderr, flush=True)
    return {**outcome, "crash": crash}


def _flight_options(args: argparse.Namespace) -> FlightOptions:
    """The estimator, sensor, wind, seed and vehicle options of `sitl run`, checked (an
    estimator class's file made absolute)."""
    estimator = args.estimator
    if estimator is not None:
        estimator = check_estimator(estimator, "--estimator")
    if args.seed is not None:
        check_seed(args.seed, "--seed")
    for path, flag in ((args.wind, "--wind"), (args.vehicle, "--vehicle")):
        if path is not None and not path.is_file():
            raise ConfigError(f"{flag} {path}: no such file")
    return FlightOptions(estimator, args.sensors, args.wind, args.seed, args.vehicle,
                         args.no_truth)


WINDOW_FILE = "flight.json"  # in a flight folder: the span its metrics cover


def _metrics_window(flight_dir: Path, trajectory_end: float | None,
                    flown: float) -> float | None:
    """The end of the metrics' window: the trajectory's end if the flight outlasts it (said on
    stderr: past it the vehicle only holds the last point), else None (the whole log). Kept in
    the flight folder for ``sitl report``."""
    t_end = trajectory_end if trajectory_end is not None and trajectory_end < flown else None
    if t_end is not None:
        print(f"sitl: warning: the flight lasts {flown:g} s but its trajectory ends at "
              f"{t_end:g} s: the metrics cover t <= {t_end:g} s", file=sys.stderr)
    (flight_dir / WINDOW_FILE).write_text(json.dumps({"metrics_t_end_s": t_end}) + "\n")
    return t_end


def _recorded_window(flight_dir: Path) -> float | None:
    """The window :func:`_metrics_window` kept for a flight (None: the whole log, or unknown,
    which is said on stderr)."""
    path = flight_dir / WINDOW_FILE
    try:
        t_end = json.loads(read_text(path, WINDOW_FILE, SMALL_FILE_BYTES))["metrics_t_end_s"]
    except (OSError, ValueError, KeyError, TypeError):  # ConfigError is a ValueError
        print(f"sitl: warning: {flight_dir.name}: no {WINDOW_FILE}, so the trajectory's span "
              "is unknown: the metrics cover the whole log", file=sys.stderr)
        return None
    if t_end is not None and not (isinstance(t_end, int | float) and t_end > 0):
        raise ConfigError(f"{path}: metrics_t_end_s must be a positive number or null")
    return t_end


def cmd_fly(args: argparse.Namespace) -> int:
    """Live flights for ground stations: lockstep paced at ``--speed`` (1x) by default, as PX4
    SITL; ``--free-run`` runs free on the wall clock; until Ctrl-C. With
    ``--vehicles N`` N pairs as PX4 SITL's instances 0..N-1: plant port ``--port`` + i, system
    id i + 1, API telemetry to ``--api``'s port + i; every vehicle's ground-station telemetry
    goes to ``--gcs`` (PX4 sends every instance's to QGroundControl's 14550), so one ground
    station sees them all."""
    scenario = load_scenario(args.scenario)
    out = args.out or Path("runs") / f"{scenario.name}-{datetime.now():%Y%m%d-%H%M%S}"
    where = f"{scenario.path}: [autopilot] controller"
    controller = args.controller or parse_controller(
        scenario.autopilot.get("controller", DEFAULT_KIND.value), where,
        scenario.path.parent).value
    check_flight(args.scenario, controller, args.gains, args.mission)
    if args.lockstep:
        raise ConfigError("--lockstep: lockstep is the default now, paced at --speed (default "
                          "1); --speed 0 runs it as fast as the pair can")
    output_folder(out, "--out")  # after the files: a refused flight leaves no folder
    free_run = args.free_run
    bad_speed = speed_error(args.speed, free_run)
    if bad_speed:
        raise ConfigError(bad_speed)
    build_if_missing("sitl")
    rate = args.log_rate if args.log_rate is not None else LIVE_LOG_RATE_HZ  # a live flight
    kept = f"{rate:g} steps per simulated second" if rate else "every step"
    count = int(args.vehicles)
    api_host, _, api_port = args.api.rpartition(":")
    try:
        api_base = check_port(float(api_port), "--api port", allow_zero=False)
    except ValueError as exc:
        raise ConfigError(f"--api: bad address {args.api!r}, expected host:port") from exc
    if api_base + count - 1 > 65535 or args.port + count - 1 > 65535:
        raise ConfigError(f"--vehicles {count}: the ports of the last instance pass 65535")
    apis = [f"{api_host}:{api_base + i}" for i in range(count)]
    print(f"sitl: {count} vehicle(s) up (system ids 1..{count}); ground stations: udp "
          f"{args.gcs} (QGroundControl, MAVProxy), {', '.join(apis)} (MAVSDK); logs in {out} "
          f"keep {kept} (--log-rate). Ctrl-C stops.", file=sys.stderr, flush=True)

    def one(i: int) -> int:
        folder = out / f"vehicle{i}" if count > 1 else out
        code = fly(args.scenario, folder, controller,
                   args.gains, free_run=free_run, speed=args.speed, duration=args.duration,
                   gcs=(args.gcs, apis[i]), mission=args.mission, log_rate=rate,
                   port=args.port + i, instance=i, transport=args.transport)
        crashed = _said_outcome(folder, f"vehicle {i}")["crash"]
        return code or (1 if crashed else 0)

    if count == 1:
        return one(0)
    codes = [0] * count
    threads = [threading.Thread(target=lambda i=i: codes.__setitem__(i, one(i)), daemon=True)
               for i in range(count)]
    for t in threads:
        t.start()
    for t in threads:
        while t.is_alive():
            t.join(0.2)
    return max(codes, key=lambda c: c != 0)


def cmd_report(args: argparse.Namespace) -> int:
    """Rebuild metrics and plots from an existing run folder."""
    from sitl.report.metrics import compute_metrics
    from sitl.report.summary import format_metrics_table, write_report
    from sitl.report.timeseries import merge_logs

    if not args.run_dir.is_dir():
        raise ConfigError(f"{shown(args.run_dir)}: no such run folder")
    runs, metrics = {}, {}
    flown = _flown_as(args.run_dir / "metrics.json")
    for flight in sorted(p for p in args.run_dir.iterdir() if (p / "plant.csv").is_file()):
        t_end = _recorded_window(flight)
        ts = merge_logs(flight / "plant.csv", flight / "autopilot.csv",
                        flight / "timeseries.csv", t_end)
        runs[flight.name] = ts
        metrics[flight.name] = (compute_metrics(ts) | flown.get(flight.name, {})
                                | {"t_end_s": t_end} | _said_outcome(flight, flight.name))
    if not runs:
        raise ConfigError(f"{args.run_dir}: no flight folders with plant.csv")
    write_report(args.run_dir, runs, metrics)
    print(format_metrics_table(metrics))
    return 0


RUN_KEYS = ("controller", "gains", "estimator", "sensors", "wind", "seed", "vehicle",
            "truth_sent", "model", "observer_input")


def _flown_as(metrics_json: Path) -> dict[str, dict[str, object]]:
    """What each flight of an earlier report flew with (controller, gains, estimator, sensors,
    wind, seed, ...), so a re-plot keeps saying it; nothing if there is no readable report."""
    try:
        old = json.loads(read_text(metrics_json, "metrics"))
    except (OSError, ValueError):  # ConfigError is a ValueError
        return {}
    if not isinstance(old, dict):
        return {}
    return {label: {k: m[k] for k in RUN_KEYS if k in m}
            for label, m in old.items() if isinstance(m, dict)}


def cmd_kernels(args: argparse.Namespace) -> int:
    """Build the ahead-of-time kernel module (:mod:`sitl_common.aot`), or say whether it is
    built."""
    from sitl_common import aot, jit

    if args.check:
        done = aot.built()
        print(f"sitl: kernels {'built' if done else 'not built'} for these sources: "
              f"{aot.directory()}" + ("" if aot.ENABLED else " (SITL_AOT=0: not used)"))
        return 0 if done else 1
    if not jit.ENABLED:
        raise ConfigError("SITL_JIT=0: the kernels run in CPython; nothing to build")
    if args.force:
        aot.remove()
    elif aot.built():
        print(f"sitl: kernels already built for these sources: {aot.directory()}")
        return 0
    return 0 if aot.try_build("sitl") else 1


def cmd_paper_table(args: argparse.Namespace) -> int:
    """Fly the README's paper-table columns and print the table (or write it into a file)."""
    from sitl import paper_table

    build_if_missing("sitl")
    table = paper_table.render(paper_table.fly_columns(duration=args.duration))
    if args.write:
        paper_table.write_into(args.write, table)
        print(f"sitl: table written into {args.write}", file=sys.stderr)
    else:
        print(table)
    return 0


DURATION = cli_number(0.0, MAX_DURATION_S, low_open=True)
SPEED = cli_number(0.0, 1000.0, low_open=True)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Fly a sweep file's variants and report each figure as a distribution."""
    from sitl import sweep as sweeps

    plan = sweeps.load_sweep(args.sweep_file)
    if args.family is not None:
        plan = sweeps.with_family(plan, args.family)
    if args.runs is not None:
        if not 1 <= args.runs <= sweeps.MAX_RUNS:
            raise ConfigError(f"--runs must be in [1, {sweeps.MAX_RUNS}], got {args.runs}")
        plan = replace(plan, runs=args.runs)
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    batch = sweeps.BATCH_RUNS if args.batch is None else args.batch
    if not 1 <= batch <= sweeps.MAX_BATCH_RUNS:
        raise ConfigError(f"--batch must be in [1, {sweeps.MAX_BATCH_RUNS}], got {batch}")
    if args.cluster is not None:
        try:
            import distributed  # noqa: F401
        except ImportError as exc:
            raise ConfigError("--cluster needs Dask: pip install 'hsmo-sitl[cluster]'") from exc
    default = Path("runs") / "sweeps" / plan.name
    if plan.headline is not None:  # a family's flight: its own folder beside the headline's
        default = default / plan.family
    out = output_folder(args.out or plan.results or default, "--out")
    if not args.fresh:
        sweeps.start_from_committed(plan, out)  # an installed package's shipped sweep
    if args.fresh and (out / "results.jsonl").exists():
        kept = out / time.strftime("results-%Y%m%d-%H%M%S.jsonl")
        (out / "results.jsonl").rename(kept)
        print(f"sweep: earlier results kept as {kept}", file=sys.stderr)
    if args.cluster is None:  # a cluster's workers build their own, or fly on the JIT's cache
        build_if_missing("sitl")
    rows = sweeps.run_sweep(plan, out, args.workers, args.cluster, plots=not args.markdown,
                            keep_logs=args.keep_logs, batch=batch)
    table = sweeps.markdown(sweeps.summarize(plan, rows))
    failed = sum(1 for r in rows if r.get("error"))
    if args.markdown:
        print(table)
    else:
        print(table)
        print(f"\nsweep folder: {out} ({len(rows)} runs, {failed} failed)")
    return 1 if failed else 0


def _keep_logs_choices() -> tuple[str, ...]:
    """``sitl sweep --keep-logs``'s choices (sitl.sweep.KEEP_LOGS, imported when asked)."""
    from sitl.sweep import KEEP_LOGS

    return KEEP_LOGS


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sitl", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="fly a scenario through both processes and report")
    run.add_argument("scenario", type=argument("scenarios"),
                     help="scenario TOML file, e.g. missions/scenarios/zhao2020_sec4.toml")
    names = ControllerKind.names()
    run.add_argument("--controllers", help=f"comma-separated, of: {','.join(names)}, or your "
                     "own, pkg.module:Class or file.py:Class (default: the scenario's 'compare' "
                     f"list, else {','.join(k.value for k in DEFAULT_COMPARISON)})")
    run.add_argument("--gains", type=argument("gains"),
                     help="gain file for the flights of its family "
                     "(default: the scenario's file of each controller's family)")
    run.add_argument("--estimator", metavar="NAME|MODULE:CLASS",
                     help=f"state estimator: {', '.join(ESTIMATORS)}, or pkg.module:Class or "
                     f"file.py:Class (default: the scenario's, else {DEFAULT_ESTIMATOR}; "
                     "'truth' is the paper's idealised loop)")
    run.add_argument("--sensors", metavar="PROFILE", help="sensor profile: ideal, typical, "
                     "mocap, noisy, jmavsim (missions/sensors/) or a file (default: the "
                     "scenario's, else ideal)")
    run.add_argument("--wind", type=argument("wind"),
                     help="wind file, e.g. missions/wind/dryden_light.toml")
    run.add_argument("--seed", type=int, help="seed of sensor noise and turbulence (default: "
                     "the scenario's [plant] seed, else 0)")
    run.add_argument("--vehicle", type=argument("vehicles"),
                     help="the plant's vehicle file, e.g. one with motor "
                     "lag (the controller keeps the scenario's model)")
    run.add_argument("--no-truth", action="store_true",
                     help="the plant sends no ground truth: the autopilot flies on its sensors")
    run.add_argument("--out", type=Path, help="run folder (default: runs/<scenario>-<time>)")
    run.add_argument("--duration", type=DURATION, help="simulated seconds (default: scenario's)")
    run.add_argument("--free-run", action="store_true", help="wall-clock paced, not lockstep")
    run.add_argument("--speed", type=SPEED, default=1.0, help="free-run speed factor")
    run.add_argument("--no-plots", action="store_true", help="metrics only, no PNG figures")
    run.add_argument("--in-process", action="store_true",
                     help="plant and flight stack in this process (same logs as the pair)")
    run.add_argument("--gcs", metavar="HOST:PORT",
                     help="also serve ground stations, sending telemetry to HOST:PORT (default: "
                     "none, so nobody outside can steer the experiment)")
    run.add_argument("--api", default="127.0.0.1:14540", metavar="HOST:PORT",
                     help="with --gcs: where API-client telemetry goes (MAVSDK)")
    run.set_defaults(func=cmd_run)
    live = sub.add_parser("fly", help="run the pair for ground stations (paced lockstep, live)")
    live.add_argument("scenario", type=argument("scenarios"), nargs="?",
                      default=GROUND_STATION, help="scenario (default: ground_station.toml)")
    live.add_argument("--mission", type=argument("plans"),
                      help="mission file (.plan / WPL) to preload")
    live.add_argument("--controller", metavar="NAME|MODULE:CLASS", help="the one controller a "
                      f"live flight flies: {', '.join(names)}, or pkg.module:Class or "
                      "file.py:Class (default: the scenario's; sitl run's --controllers compares "
                      "several)")
    live.add_argument("--gains", type=argument("gains"))
    live.add_argument("--gcs", default="127.0.0.1:14550", help="ground-station address")
    live.add_argument("--api", default="127.0.0.1:14540", help="API-client address")
    live.add_argument("--vehicles", type=cli_number(1, 16, integer=True), default=1,
                      help="vehicles at once, as PX4 SITL instances 0..N-1 (default 1)")
    live.add_argument("--port", type=cli_port, default=4560,
                      help="simulator port of instance 0; instance i: + i (default 4560)")
    live.add_argument("--transport", choices=("udp", "tcp"), default="udp",
                      help="how each autopilot reaches its plant (default udp)")
    live.add_argument("--free-run", action="store_true", help="run free on the wall clock "
                      "(the newest answer flown) instead of paced lockstep")
    live.add_argument("--lockstep", action="store_true", help=argparse.SUPPRESS)  # the default
    live.add_argument("--speed", type=cli_number(0.0, 1000.0), default=1.0,
                      help="simulated seconds per wall-clock second, at most (PX4_SIM_SPEED_"
                      "FACTOR; lockstep slows down when the pair cannot keep up; default 1); 0: "
                      "lockstep as fast as the pair can")
    live.add_argument("--duration", type=DURATION, help="simulated seconds (default: scenario's)")
    live.add_argument("--out", type=Path, help="log folder")
    live.add_argument("--log-rate", type=cli_number(0.0, 1e5),
                      help="steps per simulated second kept in the logs (0: every step; "
                      f"default {LIVE_LOG_RATE_HZ:g}, a live flight)")
    live.set_defaults(func=cmd_fly)
    table = sub.add_parser("paper-table", help="fly the paper's experiment for each README "
                           "column (in one process) and print the claims table")
    table.add_argument("--write", type=Path, metavar="README",
                       help="replace the table between the markers in this file")
    table.add_argument("--duration", type=DURATION, help="simulated seconds per column "
                       "(default: the scenario's 30 s; shorter is a smoke test, not the table)")
    table.set_defaults(func=cmd_paper_table)
    sw = sub.add_parser("sweep", help="fly a sweep file's variants many times and report each "
                        "figure as a distribution (in-process flights, all local cores)")
    sw.add_argument("sweep_file", type=argument("sweeps"),
                    help="sweep TOML file, e.g. missions/sweeps/*.toml")
    sw.add_argument("--out", type=Path, help="sweep folder (default: runs/sweeps/<name>); an "
                    "existing one is resumed: finished runs are not flown again")
    sw.add_argument("--runs", type=int, help="draws per variant (default: the file's)")
    sw.add_argument("--workers", type=int, help="local processes (default: every core)")
    sw.add_argument("--cluster", metavar="ADDRESS", help="a Dask scheduler, e.g. "
                    "tcp://scheduler:8786: the runs go to its workers instead")
    sw.add_argument("--fresh", action="store_true", help="fly every run again: the folder's "
                    "results.jsonl is kept beside as results-<time>.jsonl, not deleted")
    sw.add_argument("--markdown", action="store_true", help="print only the claims table "
                    "(Markdown; docs/claims.md's table is this) and draw no plots")
    sw.add_argument("--family", help="fly the file's [families.NAME] perturbation family "
                    "instead of [perturb] (into <results>/NAME/)")
    sw.add_argument("--keep-logs", nargs="?", const="all", choices=_keep_logs_choices(),
                    help="write the runs' logs to <sweep folder>/logs/<variant>-<run>/ "
                    "(plant.npz, autopilot.npz: a numpy array per column): every run's "
                    "(all, the default), or only those with an error or a claim missed "
                    "(failed); without it a run's logs stay in memory")
    sw.add_argument("--batch", type=int, metavar="N", help="runs of a variant flown as one "
                    "batch, sharing the scenario's and the autopilot's set-up (default 10; 1: "
                    "each run on its own); a batch's rows are written when it is done")
    sw.set_defaults(func=cmd_sweep)
    kern = sub.add_parser("kernels", help="build the flight kernels ahead of time (once per "
                          "change of their sources), so processes start without numba")
    kern.add_argument("--check", action="store_true", help="only say whether they are built "
                      "(exit 0) or not (exit 1)")
    kern.add_argument("--force", action="store_true", help="build them again")
    kern.set_defaults(func=cmd_kernels)
    rep = sub.add_parser("report", help="recompute metrics and plots of a run folder")
    rep.add_argument("run_dir", type=Path)
    rep.set_defaults(func=cmd_report)
    return p


class Interrupted(KeyboardInterrupt):
    """A stop signal to the launcher (SIGINT, SIGTERM, SIGHUP): the flight in hand is stopped,
    its children close their logs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _interrupt(signum: int, frame: object) -> None:
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # the first one decides
        signal.signal(sig, signal.SIG_IGN)
    raise Interrupted(signum)


@guarded("sitl")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    try:
        code: int = args.func(args)
        return code
    except ConfigError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        print(f"sitl: interrupted by {signal.Signals(signum).name}; both processes stopped",
              file=sys.stderr)
        return 128 + signum


def entry() -> NoReturn:
    """The ``sitl`` command: :func:`main`, then an exit without the interpreter's teardown
    (matplotlib and numba loaded: 1.3-1.5 s on a busy machine after the children had ended;
    ``sitl_common.stopping.exit_now``)."""
    announce_compiling("sitl")  # a first run's compile is said, not waited out in silence
    exit_now(main())


if __name__ == "__main__":
    os.environ.setdefault("MPLBACKEND", "Agg")
    entry()
