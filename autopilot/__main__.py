"""``python -m autopilot``: fly a scenario's trajectory with a registered controller (the HSMO
controller of Zhao et al. 2020 by default) over MAVLink."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from autopilot.build import AutopilotSetup, build_stack, load_setup
from autopilot.control.registry import HSMO_KINDS, ControllerKind
from autopilot.estimation.registry import DESCRIPTIONS, ESTIMATORS
from autopilot.flight_stack import FlightStack
from autopilot.gcs.link import Channel, GcsLink
from autopilot.gcs.missions import MissionServer
from autopilot.gcs.params.encoding import PARAM_ENCODING_CAPABILITY
from autopilot.gcs.params.files import load_params, save_params
from autopilot.gcs.params.protocol import ParameterServer
from autopilot.gcs.params.table import ParameterTable
from autopilot.gcs.server import GcsServer
from autopilot.gcs.telemetry import VehicleView
from autopilot.mission.files import MissionFileError, load_mission
from autopilot.runner import Autopilot, AutopilotConfig
from autopilot.settings import FlightSettings
from sitl.common.config import ConfigError
from sitl.common.scenario import load_scenario


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m autopilot",
        description="Trajectory-tracking quadrotor autopilot (the HSMO composite controller of "
        "Zhao et al. 2020, its baseline, or PX4's cascaded PID) speaking PX4's simulator MAVLink "
        "API to a plant over UDP.",
    )
    p.add_argument("scenario", type=Path, help="scenario TOML file (see missions/)")
    p.add_argument("--plant", default="127.0.0.1:4560", help="plant address host:port")
    p.add_argument("--bind", default="127.0.0.1:0",
                   help="local address host:port for the simulator link (port 0: any free)")
    kinds = "; ".join(f"{k.value}: {k.description}" for k in ControllerKind)
    p.add_argument("--controller", choices=ControllerKind.names(),
                   help=f"{kinds} (default: the scenario's)")
    p.add_argument("--estimator", choices=ESTIMATORS,
                   help="; ".join(f"{k}: {v}" for k, v in DESCRIPTIONS.items())
                   + " (default: the scenario's [autopilot] estimator, else ekf)")
    p.add_argument("--sensors", metavar="PROFILE",
                   help="the sensor profile the estimator is set up for (its GPS and mocap "
                   "delays; default: the scenario's)")
    p.add_argument("--gains", type=Path, help="gain file, of the controller's family "
                   "(default: the scenario's file of that family, else the family's defaults)")
    p.add_argument("--trajectory", type=Path,
                   help="trajectory CSV flown from t = 0 (default: the scenario's, if any)")
    p.add_argument("--mission", type=Path,
                   help="QGC .plan or WPL 110 mission to load, as if uploaded")
    p.add_argument("--params", type=Path,
                   help="parameter file: loaded at start if it exists; MAV_CMD_PREFLIGHT_STORAGE "
                   "saves to it (1) or reloads it (0)")
    p.add_argument("--gcs", default="127.0.0.1:14550",
                   help="ground-station address telemetry goes to (QGroundControl, MAVProxy)")
    p.add_argument("--api", default="127.0.0.1:14540",
                   help="API-client address telemetry goes to (MAVSDK)")
    p.add_argument("--no-gcs", action="store_true", help="no ground-station link at all")
    p.add_argument("--model", type=Path,
                   help="vehicle file the controller assumes (default: the scenario's vehicle)")
    p.add_argument("--log-dir", type=Path, help="write autopilot.csv here")
    p.add_argument("--idle-exit", type=float, default=0.0,
                   help="exit after this many seconds without HIL_SENSOR once flying (0: never)")
    return p


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    try:
        return host or "127.0.0.1", int(port)
    except ValueError as exc:
        raise ConfigError(f"bad address {text!r}, expected host:port") from exc


CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | PARAM_ENCODING_CAPABILITY
)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        setup = load_setup(scenario, controller=args.controller, gains=args.gains,
                           trajectory=args.trajectory, model=args.model,
                           estimator=args.estimator, sensors=args.sensors)
        bind_host, bind_port = _address(args.bind)
        config = AutopilotConfig(
            plant=_address(args.plant), bind_host=bind_host, bind_port=bind_port,
            log_dir=args.log_dir, idle_exit=args.idle_exit,
        )
        mission = load_mission(args.mission) if args.mission else None
        gcs_address, api_address = _address(args.gcs), _address(args.api)
    except (ConfigError, MissionFileError) as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    stack = build_stack(setup)
    commander = stack.commander
    if mission is not None:
        commander.mission.replace(mission.items)  # as if uploaded (the loader validated it)
    view = VehicleView(scenario.home, stack)
    gcs = None
    if not args.no_gcs:
        link = GcsLink([Channel("gcs", ("0.0.0.0", 0), gcs_address),
                        Channel("api", ("0.0.0.0", 0), api_address)])
        table = _parameter_table(setup, stack)
        if args.params and args.params.exists():
            for problem in load_params(table, args.params):
                print(f"autopilot: {args.params}: {problem}", file=sys.stderr)
        missions = MissionServer(commander.mission, link)
        param_server = ParameterServer(table, link)
        gcs = GcsServer(link, commander, view, param_server, missions, CAPABILITIES,
                        _storage(table, param_server, args.params))
    autopilot = Autopilot(stack, config, view, gcs)
    signal.signal(signal.SIGTERM, lambda *_: autopilot.stop())
    signal.signal(signal.SIGINT, lambda *_: autopilot.stop())
    print(f"autopilot: {setup.kind.value} controller, gains '{setup.gains.name}', model "
          f"'{setup.model.name}', {setup.estimator} estimator", file=sys.stderr, flush=True)
    autopilot.run()
    print(f"autopilot: stopped after {autopilot.steps} steps "
          f"({autopilot.cache.repeats} repeated steps answered from cache)", file=sys.stderr)
    return 0


def _parameter_table(setup: AutopilotSetup, stack: FlightStack) -> ParameterTable:
    """The ground station's parameter table: the running controller's gains (any family) and
    the flight settings. CTRL_COMPOSITE switches between the two HSMO kinds; a controller of
    another family keeps its kind."""
    table = ParameterTable(setup.gains, stack.commander.settings,
                           setup.kind is ControllerKind.COMPOSITE)

    def apply(gains: object, settings: FlightSettings, composite: bool) -> None:
        kind = setup.kind
        if kind in HSMO_KINDS:
            kind = ControllerKind.COMPOSITE if composite else ControllerKind.TRADITIONAL
        stack.configure(gains, settings, kind)

    table.on_change.append(apply)
    return table


def _storage(table: ParameterTable, server: ParameterServer, path: Path | None):
    """MAV_CMD_PREFLIGHT_STORAGE: save the parameters to ``path`` or load them from it."""
    if path is None:
        return None

    def storage(save: bool) -> str | None:
        try:
            if save:
                save_params(table, path)
                return None
            problems = load_params(table, path)
        except OSError as exc:
            return f"{path.name}: {exc.strerror}"
        for name in table.names():
            server.announce(name)
        return f"{len(problems)} bad lines in {path.name}" if problems else None

    return storage


if __name__ == "__main__":
    sys.exit(main())
