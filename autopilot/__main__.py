"""``python -m autopilot``: fly a scenario's trajectory with a registered controller (the HSMO
controller of Zhao et al. 2020 by default) over MAVLink.

A thin runner: parse the command line, check every input (:func:`check_inputs`), build the
autopilot (:func:`autopilot.wiring.build_autopilot`), run it and report how it went."""

from __future__ import annotations

# ruff: noqa: E402 - the collector is paused before the imports (sitl_common/heap.py)
from sitl_common.heap import pause_collection

if __name__ == "__main__":  # run as the program (python -m), not imported (the tests import it)
    pause_collection()  # start-up without the collector, until freeze_start_up (warmed up)

import argparse
import os
import socket
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from autopilot.build import load_setup
from autopilot.control.gains import warn_theorem_conditions
from autopilot.control.registry import ControllerKind
from autopilot.estimation.registry import DESCRIPTIONS, reads_truth
from autopilot.gcs.link import LinkSettings
from autopilot.gcs.params.files import check_parameter_file
from autopilot.gcs.server import GcsServer
from autopilot.gcs.signing import Signing, SigningKeyError
from autopilot.mission.files import load_mission
from autopilot.plugins import is_spec
from autopilot.runner import AutopilotConfig
from autopilot.wiring import AutopilotInputs, build_autopilot, loopback
from mavlink_link.transport import DEFAULT_PORT, PlantAddress, parse_plant_address
from sitl import __version__
from sitl_common.config import ConfigError, check_port, cli_number
from sitl_common.errors import guarded
from sitl_common.heap import freeze_start_up
from sitl_common.jit import announce_compiling, compiled_any, compiled_by
from sitl_common.missions import argument
from sitl_common.outcome import AUTOPILOT_OUTCOME, write_outcome
from sitl_common.scenario import load_scenario
from sitl_common.stopping import StopRequest, exit_now


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m autopilot",
        description="Trajectory-tracking quadrotor autopilot (the HSMO composite controller of "
        "Zhao et al. 2020, its baseline, or PX4's cascaded PID) speaking PX4's simulator MAVLink "
        "API to a plant over UDP or TCP.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument("scenario", type=argument("scenarios"),
                   help="scenario TOML file (see missions/)")
    p.add_argument("--plant", help="the simulator: tcp://host:port (PX4's way), "
                   "udp://host:port or host:port (UDP) (default 127.0.0.1:4560 + instance, UDP)")
    p.add_argument("-i", "--instance", type=cli_number(0, 254, integer=True), default=0,
                   help="instance number N as PX4 SITL: simulator port 4560 + N, API port "
                   "14540 + N, MAVLink system id N + 1 (default 0)")
    p.add_argument("--bind", default="127.0.0.1:0",
                   help="local address host:port for the simulator link (port 0: any free)")
    kinds = "; ".join(f"{k.value}: {k.description}" for k in ControllerKind)
    p.add_argument("--controller", metavar="NAME|MODULE:CLASS",
                   help=f"{kinds}; or your own, pkg.module:Class or file.py:Class (README, "
                   "\"Your own controller\") (default: the scenario's)")
    p.add_argument("--estimator", metavar="NAME|MODULE:CLASS",
                   help="; ".join(f"{k}: {v}" for k, v in DESCRIPTIONS.items())
                   + "; or pkg.module:Class or file.py:Class (default: the scenario's "
                   "[autopilot] estimator, else ekf)")
    p.add_argument("--sensors", metavar="PROFILE",
                   help="the sensor profile the estimator is set up for (its GPS and mocap "
                   "delays; default: the scenario's)")
    p.add_argument("--gains", type=argument("gains"),
                   help="gain file, of the controller's family "
                   "(default: the scenario's file of that family, else the family's defaults)")
    p.add_argument("--trajectory", type=_trajectory_argument,
                   help="trajectory CSV, or a setpoint source class pkg.module:Class or "
                   "file.py:Class, flown from t = 0 (default: the scenario's, if any)")
    p.add_argument("--mission", type=argument("plans"),
                   help="QGC .plan or WPL 110 mission to load, as if uploaded")
    p.add_argument("--params", type=Path,
                   help="parameter file: loaded at start if it exists; MAV_CMD_PREFLIGHT_STORAGE "
                   "saves to it (1) or reloads it (0)")
    p.add_argument("--gcs", default="127.0.0.1:14550",
                   help="ground-station address telemetry goes to (QGroundControl, MAVProxy)")
    p.add_argument("--api", help="API-client address telemetry goes to (MAVSDK; default "
                   "127.0.0.1:14540 + instance)")
    p.add_argument("--no-gcs", action="store_true", help="no ground-station link at all")
    p.add_argument("--gcs-bind", default="127.0.0.1", metavar="HOST",
                   help="local address of the ground-station and API sockets (default "
                   "127.0.0.1: this machine only; 0.0.0.0 opens them to the network, on "
                   "purpose: anyone who can reach them can fly the vehicle unless signing is on)")
    p.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing on the ground-station link: FILE holds the key (64 hex "
                   "digits, or a passphrase as for MAVProxy's 'signing setup'); unsigned "
                   "messages are then dropped. FILE must be mode 0600. An empty FILE (or a "
                   "missing one with --signing-create): signing off until a SETUP_SIGNING "
                   "provides a key, which is written to FILE (as PX4)")
    p.add_argument("--signing-create", action="store_true",
                   help="a missing --signing-key FILE is created by the first SETUP_SIGNING "
                   "(default: a missing FILE is an error, as a mistyped path would leave "
                   "signing off)")
    p.add_argument("--peer-timeout", type=float, default=LinkSettings.peer_timeout,
                   metavar="S", help="seconds of silence after which a ground station stops "
                   "getting telemetry (default %(default)s)")
    p.add_argument("--max-peers", type=int, default=LinkSettings.max_peers, metavar="N",
                   help="ground stations per socket that get telemetry (default %(default)s)")
    p.add_argument("--model", type=Path,
                   help="vehicle file the controller assumes (default: the scenario's vehicle)")
    p.add_argument("--log-dir", type=Path, help="write autopilot.csv here")
    p.add_argument("--log-rate", type=cli_number(0.0, 1e5),
                   help="steps per simulated second kept in autopilot.csv (default 0: every "
                   "answered step; `sitl fly` passes the plant's free-run rate)")
    p.add_argument("--idle-exit", type=cli_number(0.0, 3600.0), default=5.0,
                   help="once flying, exit with code 1 after this many seconds without sensor "
                   "data from the plant (0: never; default 5)")
    p.add_argument("--debug-step-delay", type=cli_number(0.0, 1.0), default=0.0,
                   help=argparse.SUPPRESS)  # tests: a slow autopilot (extra seconds per step)
    return p


def _trajectory_argument(value: str) -> Path | str:
    """``--trajectory``: a class spec as given, else a trajectory file (a shipped one by name)."""
    return value if is_spec(value) else argument("trajectories")(value)


def _address(text: str, option: str, allow_zero: bool = False) -> tuple[str, int]:
    """``host:port`` with the host resolved to an IPv4 address (replies are matched on it)."""
    host, _, port = text.rpartition(":")
    try:
        number = check_port(float(port), f"{option} port", allow_zero)
    except ValueError as exc:
        raise ConfigError(f"{option}: bad address {text!r}, expected host:port") from exc
    try:
        return socket.gethostbyname(host or "127.0.0.1"), number
    except (OSError, UnicodeError) as exc:
        raise ConfigError(f"{option}: unknown host {host!r}") from exc


def _plant_address(text: str | None, instance: int) -> PlantAddress:
    """``--plant`` (its host resolved), or instance N's default 127.0.0.1:4560 + N over UDP."""
    if text is None:
        return PlantAddress("udp", "127.0.0.1", DEFAULT_PORT + instance)
    try:
        plant = parse_plant_address(text)
    except ValueError as exc:
        raise ConfigError(f"--plant: bad address {text!r}: {exc}") from exc
    host, port = _address(f"{plant.host}:{plant.port}", "--plant")
    return PlantAddress(plant.scheme, host, port)


def truth_messages(estimator: str) -> tuple[int, ...]:
    """The ground-truth messages an estimator reads, asked of the plant in the greeting:
    ODOMETRY for the truth estimator (float32 local NED: HIL_STATE_QUATERNION is too coarse
    for millimetre errors), none for the others (they fly on the sensors)."""
    return (mavlink.MAVLINK_MSG_ID_ODOMETRY,) if reads_truth(estimator) else ()


def check_inputs(args: argparse.Namespace) -> AutopilotInputs:
    """Load and check the files and options. Raises ConfigError naming the file or option."""
    scenario = load_scenario(args.scenario)
    setup = load_setup(scenario, controller=args.controller, gains=args.gains,
                       trajectory=args.trajectory, model=args.model,
                       estimator=args.estimator, sensors=args.sensors)
    bind_host, bind_port = _address(args.bind, "--bind", allow_zero=True)
    instance = int(args.instance)
    config = AutopilotConfig(
        plant=_plant_address(args.plant, instance), bind_host=bind_host, bind_port=bind_port,
        system_id=instance + 1, truth_messages=truth_messages(setup.estimator),
        log_dir=args.log_dir, idle_exit=args.idle_exit, step_delay=args.debug_step_delay,
    )
    mission = load_mission(args.mission) if args.mission else None
    for note in mission.notes if mission else ():
        print(f"autopilot: {args.mission}: {note}", file=sys.stderr)  # read as QGC means it
    if args.params is not None and os.path.lexists(args.params) and not args.no_gcs:
        check_parameter_file(args.params)  # a file that is not one is refused, never written
    api_text = args.api or f"127.0.0.1:{14540 + instance}"
    gcs, api = _address(args.gcs, "--gcs"), _address(api_text, "--api")
    try:
        signing = Signing(args.signing_key, create=args.signing_create) if (
            args.signing_key and not args.no_gcs) else None
    except SigningKeyError as exc:
        raise ConfigError(str(exc)) from exc
    warn_theorem_conditions(setup.gains_file, setup.gains)  # every input checked: fly, warned
    return AutopilotInputs(scenario, setup, config, mission, gcs, api,
                           _link_settings(args, (gcs, api)), signing,
                           mission_file=args.mission, params=args.params, no_gcs=args.no_gcs,
                           log_period=1.0 / args.log_rate if args.log_rate else 0.0)


@guarded("autopilot")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    stop = StopRequest()
    try:
        autopilot = build_autopilot(check_inputs(args), stop)
    except ConfigError as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    autopilot.after_warm_up = _freeze_start_up  # no full collection of start-up mid-flight
    code = autopilot.run()
    if stop.signum is not None:
        code = 128 + stop.signum
    backlog = autopilot.backlog
    print(f"autopilot: stopped after {autopilot.steps} steps "
          f"({autopilot.cache.repeats} repeated steps answered from cache, {backlog.dropped} "
          f"older steps dropped unanswered, largest backlog {backlog.largest_usec / 1000:.0f} "
          f"ms, {autopilot.foreign} foreign datagrams ignored); kernels: {compiled_by()}",
          file=sys.stderr)
    if autopilot.gcs is not None:
        _say_stats(autopilot.gcs)
    failure = autopilot.stack.commander.attitude_failure
    if failure is not None:
        print(f"autopilot: attitude failure ({failure.axes}) at t = {failure.t:.3f} s: "
              f"{failure.response}", file=sys.stderr)
    if args.log_dir:
        write_outcome(args.log_dir, AUTOPILOT_OUTCOME, autopilot.stack.commander.outcome())
    return code


def _freeze_start_up() -> None:
    """Once the warm-up is done (numba and the kernels loaded): the collector on, with what
    start-up made frozen, collected first only after a compile (:func:`freeze_start_up`)."""
    freeze_start_up(collect=compiled_any())


def _link_settings(args: argparse.Namespace,
                   destinations: tuple[tuple[str, int], ...]) -> LinkSettings:
    """The ground-station link's settings; a socket bound to loopback cannot send off the
    machine, so a destination elsewhere needs ``--gcs-bind`` (an error here, not silence)."""
    try:
        settings = LinkSettings(args.gcs_bind, args.peer_timeout, args.max_peers)
    except ValueError as exc:
        raise ConfigError(str(exc)) from exc
    if loopback(args.gcs_bind):
        for host, port in destinations:
            if not loopback(host):
                raise ConfigError(f"{host}:{port} cannot be reached from --gcs-bind "
                                  f"{args.gcs_bind}; open the link with --gcs-bind 0.0.0.0")
    return settings


def _say_stats(gcs: GcsServer) -> None:
    """What the link dropped at the door, if anything."""
    link, stats = gcs.link, gcs.link.stats
    dropped = {
        "malformed datagrams": stats.bad_datagrams, "datagrams from port 0": stats.port_zero,
        "messages from peers over the limit": stats.peers_refused,
        "signed messages that cannot be verified": stats.signed_unverifiable,
        "send errors": stats.send_errors, "unsendable messages": stats.unsendable,
        "handler errors": gcs.errors,
    }
    if link.signing is not None:
        s = link.signing.stats
        dropped |= {"unsigned messages": s.unsigned, "badly signed messages": s.bad_signature,
                    "replayed messages": s.replayed}
    said = ", ".join(f"{n} {what}" for what, n in dropped.items() if n)
    if said:
        print(f"autopilot: ground-station link dropped {said}", file=sys.stderr)


if __name__ == "__main__":
    announce_compiling("autopilot")  # a first run's compile is said, not waited out in silence
    exit_now(main())  # logs closed: no teardown to wait for (stopping.py)
