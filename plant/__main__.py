"""``python -m plant``: run the simulated vehicle for a scenario and serve it over MAVLink."""

from __future__ import annotations

# ruff: noqa: E402 - the collector is paused before the imports (sitl_common/heap.py)
from sitl_common.heap import pause_collection

if __name__ == "__main__":  # run as the program (python -m), not imported (the tests import it)
    pause_collection()  # start-up without the collector, until freeze_start_up (first step)

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mavlink_link.lockstep import (
    RATE_WINDOW_S,
    AutopilotRestarted,
    LinkTimeout,
    RemoteAutopilot,
    TruthStreams,
    has_heartbeat,
    speed_error,
)
from mavlink_link.tlog import TlogWriter
from mavlink_link.transport import (
    DEFAULT_PORT,
    Doorman,
    Link,
    LinkClosed,
    SimulatorServer,
    TcpLink,
    UdpLink,
)
from mavlink_link.wire import Received
from plant.build import build_plant, sensor_every
from plant.loop import SimulationStats, simulate, stall_option
from plant.model import QuadrotorPlant
from sitl import __version__
from sitl_common.config import ConfigError, cli_number, cli_port
from sitl_common.errors import guarded
from sitl_common.heap import freeze_start_up
from sitl_common.jit import announce_compiling, compiled_by
from sitl_common.logs import LIVE_LOG_RATE_HZ, CsvLog
from sitl_common.missions import argument
from sitl_common.outcome import PLANT_OUTCOME, write_outcome
from sitl_common.scenario import MAX_DURATION_S, PHYSICS_RATE_HZ, Scenario, load_scenario
from sitl_common.stopping import Stopped, StopRequest, exit_now

WAIT_FOR_AUTOPILOT_S = 60.0
DESCENT_LIFT = 0.8  # failsafe "descend": the rotors carry this share of the weight


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m plant",
        description="Simulated quadrotor (Zhao et al. 2020 model) serving PX4's simulator "
        "MAVLink API (a TCP server and UDP on one port, as PX4's simulators): HIL_SENSOR, "
        "HIL_GPS, HIL_STATE_QUATERNION and ODOMETRY out, HIL_ACTUATOR_CONTROLS in.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("scenario", type=argument("scenarios"),
                   help="scenario TOML file (see missions/scenarios/)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=cli_port, help=f"TCP and UDP port to serve (default "
                   f"{DEFAULT_PORT} + instance)")
    p.add_argument("-i", "--instance", type=cli_number(0, 255, integer=True), default=0,
                   help="instance number N as PX4 SITL: port 4560 + N (default 0)")
    p.add_argument("--transport", choices=("both", "tcp", "udp"), default="both",
                   help="which transports to offer on the port (default both)")
    p.add_argument("--epoch-clock", action="store_true",
                   help="stamp the link's time_usec in Unix-epoch microseconds at millisecond "
                   "resolution, as simulators such as jMAVSim do (default: simulated time "
                   "from 0); the logs keep simulated time")
    p.add_argument("--sensor-rate", type=cli_number(0.0, PHYSICS_RATE_HZ[1], low_open=True),
                   help="sensor steps per simulated second, a divisor of the physics rate "
                   "(default: the scenario's [plant] sensor_rate_hz, else the physics rate)")
    p.add_argument("--first-answer-wait", type=cli_number(0.0, 600.0), default=5.0,
                   help="lockstep: re-send the first step this long before running free until "
                   "the autopilot answers (default 5 s)")
    p.add_argument("--free-run", action="store_true",
                   help="run free on the wall clock instead of lockstep: a late answer is not "
                   "waited for, the newest one is flown")
    p.add_argument("--speed", type=cli_number(0.0, 1000.0), default=1.0,
                   help="simulated seconds per wall-clock second, at most (lockstep: slower when "
                   "the pair cannot keep up, as PX4_SIM_SPEED_FACTOR) (default 1); 0: lockstep "
                   "as fast as the pair can (experiments; not with --free-run)")
    p.add_argument("--rate", type=cli_number(*PHYSICS_RATE_HZ),
                   help="physics rate [Hz] (default: the scenario's)")
    p.add_argument("--duration", type=cli_number(0.0, MAX_DURATION_S, low_open=True),
                   help="simulated seconds (default: the scenario's)")
    p.add_argument("--vehicle", type=argument("vehicles"),
                   help="vehicle file (default: the scenario's)")
    p.add_argument("--sensors", metavar="PROFILE",
                   help="sensor profile: a name in missions/sensors/ (ideal, typical, mocap, "
                   "noisy, jmavsim) or a file (default: the scenario's [plant] sensors, else "
                   "ideal)")
    p.add_argument("--seed", type=int, help="seed of every random draw (sensor noise, "
                   "turbulence; default: the scenario's [plant] seed, else 0)")
    p.add_argument("--wind", type=argument("wind"),
                   help="wind file, e.g. missions/wind/dryden_light.toml "
                   "(default: the scenario's [plant] wind, else none)")
    p.add_argument("--no-truth", action="store_true",
                   help="send no ground truth (ODOMETRY, HIL_STATE_QUATERNION): sensors only")
    p.add_argument("--ready-fd", type=int, metavar="FD", help="write a line to this inherited "
                   "file descriptor once the port is served (the launcher starts its autopilot "
                   "only then, so a taken port never gives it another program's plant)")
    p.add_argument("--log-dir", type=Path, help="write plant.csv and simlink.tlog here")
    p.add_argument("--log-rate", type=cli_number(0.0, PHYSICS_RATE_HZ[1]),
                   help="steps per simulated second kept in the logs (0: every step; default: "
                   f"every step in lockstep, {LIVE_LOG_RATE_HZ:g} in free-run)")
    p.add_argument("--resend-timeout", type=cli_number(0.0, 10.0, low_open=True), default=0.05,
                   help="lockstep: re-send a step after this many seconds without answer")
    p.add_argument("--give-up-after", type=cli_number(0.0, 3600.0, low_open=True),
                   default=10.0, help="stop if the autopilot is silent this long [s]")
    p.add_argument("--failsafe", choices=("cut", "descend"), default="cut",
                   help="free-run: what the rotors do while the autopilot is silent: cut (stop, "
                   f"as an ESC without signal) or descend (level, {DESCENT_LIFT:g} of the "
                   "weight) (default cut)")
    p.add_argument("--failsafe-after", type=cli_number(0.0, 60.0, low_open=True), default=0.5,
                   help="free-run: seconds of silence before the failsafe (default 0.5)")
    p.add_argument("--no-reconnect", action="store_true",
                   help="end with exit code 1 when the autopilot goes away mid-flight (default: "
                   "fly a fresh flight with the next autopilot that connects, as jMAVSim "
                   "re-initialises; its logs in LOG_DIR/flightN)")
    p.add_argument("--inject-stall", type=stall_option, action="append", default=[],
                   metavar="T:D", help="a test of gaps: from T for D simulated seconds send no "
                   "frames and fly the last answer on, as when the autopilot is starved of CPU "
                   "(repeatable; DESIGN.md, 'The flight stack')")
    return p


@dataclass
class PlantRun:
    """What the plant process flies, checked before any socket or log is opened."""

    scenario: Scenario
    plant: QuadrotorPlant
    duration: float
    log_period_s: float  # 0: every step
    sensor_every: int  # physics steps per sensor step


def check_inputs(args: argparse.Namespace) -> PlantRun:
    """Load and check the scenario, the vehicle and the options. Raises ConfigError."""
    bad_speed = speed_error(args.speed, args.free_run)
    if bad_speed:
        raise ConfigError(bad_speed)
    scenario = load_scenario(args.scenario)
    plant = build_plant(scenario, vehicle=args.vehicle, rate_hz=args.rate,
                        sensors=args.sensors, seed=args.seed, wind=args.wind,
                        send_truth=False if args.no_truth else None)
    rate = args.log_rate if args.log_rate is not None else (
        LIVE_LOG_RATE_HZ if args.free_run else 0.0)
    return PlantRun(scenario, plant, args.duration or scenario.duration,
                    1.0 / rate if rate else 0.0,
                    sensor_every(scenario, plant, args.sensor_rate))


def _bind(args: argparse.Namespace) -> SimulatorServer:
    """The simulator-link sockets; a taken port or a bad host is a ConfigError."""
    port = DEFAULT_PORT + int(args.instance) if args.port is None else args.port
    transports = ("tcp", "udp") if args.transport == "both" else (args.transport,)
    try:
        return SimulatorServer(args.host, port, transports)
    except (OSError, OverflowError) as exc:
        raise ConfigError(f"cannot serve {args.transport} {args.host}:{port}: {exc}") from exc


def _say_ready(fd: int) -> None:
    """One line on the launcher's pipe (``--ready-fd``): the port is this plant's now."""
    try:
        os.write(fd, b"ready\n")
        os.close(fd)
    except OSError as exc:
        raise ConfigError(f"--ready-fd {fd}: {exc.strerror}") from exc


def epoch_offset_usec() -> int:
    """Now in Unix-epoch microseconds, at millisecond resolution (the first step's stamp)."""
    return int(time.time() * 1000) * 1000


def _descent(plant: QuadrotorPlant) -> tuple[float, float, float, float]:
    """Equal rotor fractions that carry DESCENT_LIFT of the weight."""
    v = plant.vehicle
    fraction = v.hover_rotor_speed * math.sqrt(DESCENT_LIFT) / v.max_rotor_speed
    return (fraction,) * 4


@dataclass
class Logs:
    """One flight's logs (``plant.csv``, ``simlink.tlog``), or none without ``--log-dir``."""

    log: CsvLog | None = None
    tlog: TlogWriter | None = None

    def close(self) -> None:
        for opened in (self.tlog, self.log):
            if opened:
                opened.close()


def _open_logs(args: argparse.Namespace, run: PlantRun, flight: int) -> Logs:
    """The logs of flight ``flight``: in ``--log-dir`` for the first, in ``--log-dir``/flightN
    for a fresh flight after a reconnect (N = 2, 3, ...)."""
    if not args.log_dir:
        return Logs()
    folder = args.log_dir if flight == 1 else args.log_dir / f"flight{flight}"
    tlog = TlogWriter(folder / "simlink.tlog", keep_period_s=run.log_period_s)
    try:
        log = CsvLog(folder / "plant.csv", run.plant.log_columns, keep_period_s=run.log_period_s)
    except ConfigError:
        tlog.close()
        raise
    return Logs(log, tlog)


class FlightEnded(Exception):
    """The autopilot went away mid-flight (its TCP connection closed, it fell silent, or it
    restarted): with reconnect, the plant flies a fresh flight with the next one."""

    def __init__(self, why: Exception, t_usec: int,
                 rejoin: tuple[Link, list[Received]] | None = None) -> None:
        super().__init__(f"{why} (t = {t_usec * 1e-6:.3f} s)")
        self.rejoin = rejoin  # a restarted autopilot on the same link: it flies the next one


@guarded("plant")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop = StopRequest()
    logs = Logs()
    server: SimulatorServer | None = None
    try:
        run = check_inputs(args)
        server = _bind(args)
        logs = _open_logs(args, run, 1)
        if args.ready_fd is not None:
            _say_ready(args.ready_fd)
    except ConfigError as exc:
        print(f"plant: error: {exc}", file=sys.stderr)
        logs.close()
        if server:
            server.close()
        return 2
    if logs.log and run.log_period_s:
        print(f"plant: logs keep one step per {run.log_period_s * 1000:g} ms of simulated time "
              "(--log-rate 0 keeps every step)", file=sys.stderr, flush=True)
    assert server is not None
    print(f"plant: serving {server.description}", file=sys.stderr, flush=True)
    # the kernels loaded (sitl_common/jit.py) once the port is served, before the autopilot is
    # heard: while the autopilot starts (it is spawned when the plant serves), on the other CPU
    run.plant.warm_up()
    flight, rejoin = 1, None
    try:
        while True:
            try:
                return _fly(args, run, server, logs, stop, rejoin)
            except FlightEnded as ended:
                if args.no_reconnect:
                    print(f"plant: error: {ended}", file=sys.stderr)
                    return 1
                logs.close()
                flight, rejoin = flight + 1, ended.rejoin
                print(f"plant: {ended}: that flight is over; flight {flight} starts afresh "
                      "(the vehicle at its initial state, the clock from 0) with the next "
                      "autopilot (--no-reconnect ends here instead)", file=sys.stderr, flush=True)
                run = check_inputs(args)
                run.plant.warm_up()
                logs = _open_logs(args, run, flight)
    except Stopped as exc:
        print(f"plant: {exc} before the flight started", file=sys.stderr)
        return exc.exit_code
    except TimeoutError as exc:
        print(f"plant: error: {exc}", file=sys.stderr)
        return 1
    except ConfigError as exc:  # a reconnect's logs
        print(f"plant: error: {exc}", file=sys.stderr)
        return 2
    finally:
        server.close()
        logs.close()


def _fly(args: argparse.Namespace, run: PlantRun, server: SimulatorServer, logs: Logs,
         stop: StopRequest, rejoin: tuple[Link, list[Received]] | None) -> int:
    """One flight with the next autopilot to greet (or ``rejoin``'s): its exit code, or
    FlightEnded when the autopilot goes away mid-flight."""
    plant, log, tlog = run.plant, logs.log, logs.tlog
    link, greeting = rejoin or server.wait_for_autopilot(WAIT_FOR_AUTOPILOT_S, has_heartbeat,
                                                         stop.check)
    print(f"plant: autopilot at {link.description}", file=sys.stderr, flush=True)
    autopilot = RemoteAutopilot(
        link, run.scenario.home, plant.dt_usec,
        period_usec=plant.dt_usec * run.sensor_every, lockstep=not args.free_run,
        speed=args.speed, resend_timeout=args.resend_timeout,
        give_up_after=args.give_up_after, first_answer_wait=args.first_answer_wait,
        tlog=tlog, failsafe=_descent(plant) if args.failsafe == "descend" else None,
        failsafe_after=args.failsafe_after, check_stop=stop.check,
        while_waiting=log.format_pending if log else None,
        truth=TruthStreams(allowed=plant.send_truth),
        offset_usec=epoch_offset_usec() if args.epoch_clock else 0,
        reconnect=not args.no_reconnect)
    doorman: Doorman | None = None
    try:
        autopilot.greet(greeting)
        if isinstance(link, UdpLink):  # refused on the flight's own socket, unparsed first
            link.on_foreign = lambda data, address: autopilot.refuse(
                data, address, lambda reply: link.send_to(reply, address))
        doorman = Doorman(server, link, autopilot.refuse)
        doorman.start()
        freeze_start_up()  # no full collection of the start-up's objects mid-flight
        stats = simulate(plant, autopilot, run.duration, log=log, progress="plant", stop=stop,
                         sensor_every=run.sensor_every, stalls=args.inject_stall)
        if stats.stopped_by is None:
            autopilot.finish(plant.time_usec)
    except AutopilotRestarted as exc:
        raise FlightEnded(exc, plant.time_usec, exc.rejoin) from exc
    except (LinkTimeout, LinkClosed) as exc:
        if isinstance(link, TcpLink):
            link.close()
        raise FlightEnded(exc, plant.time_usec) from exc
    finally:
        if doorman:
            doorman.stop()
    _summary(plant, autopilot, stats)
    if args.log_dir:
        write_outcome(args.log_dir, PLANT_OUTCOME, plant.outcome())
    if stats.stopped_by is not None:
        return 128 + stats.stopped_by
    return 0


def _summary(plant: QuadrotorPlant, autopilot: RemoteAutopilot, stats: SimulationStats) -> None:
    """One line on stderr: how the flight ended, its speed, and everything the link counted."""
    link = autopilot.stats
    how = "done" if stats.stopped_by is None else (
        f"stopped by signal {stats.stopped_by} at t = {plant.time_usec * 1e-6:.3f} s")
    line = (f"plant: {how}, {stats.steps} steps in {stats.wall_time:.3f} s wall "
            f"({stats.first_step_wall:.3f} s of it to the first answer; after it "
            f"{stats.real_time_factor(plant.dt_usec):.1f}x real time), "
            f"{link.resends} re-sends, {link.stale_replies} stale, "
            f"{autopilot.link.stats.bad_datagrams} bad datagrams, "
            f"{link.foreign_datagrams} foreign datagrams ignored, "
            f"{plant.rejected_commands} rejected commands")
    if autopilot.paced and link.slow_windows:
        line += (f"; paced at {autopilot.speed:g}x: {link.slow_windows} windows of "
                 f"{RATE_WINDOW_S:g} s slower (slowest {link.min_real_time_factor:.2f}x)")
    if not autopilot.lockstep:
        line += (f"; free-run: {link.late_replies} of {stats.steps} steps flew an older answer "
                 f"(largest lag {link.max_lag_usec / 1000:.0f} ms), {link.failsafe_steps} "
                 "steps on the failsafe")
    if plant.crash is not None:
        line += f"; crashed at t = {plant.crash[0]:.3f} s ({plant.crash[1]})"
    print(f"{line}; kernels: {compiled_by()}", file=sys.stderr)


if __name__ == "__main__":
    announce_compiling("plant")  # a first run's compile is said, not waited out in silence
    exit_now(main())  # logs closed: no teardown to wait for (stopping.py)
