"""``python -m autopilot``: fly a scenario's trajectory with the HSMO controller over MAVLink."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from autopilot.app import Autopilot, AutopilotConfig
from autopilot.controller import HsmoController
from autopilot.estimator import TruthEstimator
from autopilot.gains import load_gains
from autopilot.trajectory import SampledTrajectory
from mavlink_link.scenario import load_scenario
from mavlink_link.vehicle import ConfigError, load_vehicle


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m autopilot",
        description="HSMO composite trajectory-tracking autopilot (Zhao et al. 2020) speaking "
        "PX4's simulator MAVLink API to a plant over UDP.",
    )
    p.add_argument("scenario", type=Path, help="scenario TOML file (see missions/)")
    p.add_argument("--plant", default="127.0.0.1:4560", help="plant address host:port")
    p.add_argument("--bind", default="127.0.0.1:0",
                   help="local address host:port for the simulator link (port 0: any free)")
    p.add_argument("--controller", choices=("composite", "traditional"),
                   help="composite HSMO controller or the paper's traditional baseline "
                   "(default: the scenario's)")
    p.add_argument("--gains", type=Path, help="gain file (default: the scenario's)")
    p.add_argument("--trajectory", type=Path, help="trajectory CSV (default: the scenario's)")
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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        cfg = scenario.autopilot
        model_path = args.model or scenario.resolve(cfg.get("model", scenario.vehicle_path))
        model = load_vehicle(model_path)
        gains = load_gains(args.gains or scenario.resolve(cfg["gains"]))
        trajectory = SampledTrajectory.from_csv(
            args.trajectory or scenario.resolve(cfg["trajectory"])
        )
        controller_kind = args.controller or cfg.get("controller", "composite")
        if controller_kind not in ("composite", "traditional"):
            raise ConfigError(f"controller must be composite or traditional, not {controller_kind}")
        bind_host, bind_port = _address(args.bind)
        config = AutopilotConfig(
            plant=_address(args.plant), bind_host=bind_host, bind_port=bind_port,
            armed=bool(cfg.get("autostart", True)), log_dir=args.log_dir,
            idle_exit=args.idle_exit,
        )
    except KeyError as exc:
        print(f"autopilot: error: scenario [autopilot] needs {exc}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"autopilot: error: {exc}", file=sys.stderr)
        return 2
    controller = HsmoController(model, gains, composite=controller_kind == "composite")
    autopilot = Autopilot(controller, trajectory, TruthEstimator(), config)
    signal.signal(signal.SIGTERM, lambda *_: autopilot.stop())
    signal.signal(signal.SIGINT, lambda *_: autopilot.stop())
    print(f"autopilot: {controller_kind} controller, gains '{gains.name}', model "
          f"'{model.name}'", file=sys.stderr, flush=True)
    autopilot.run()
    print(f"autopilot: stopped after {autopilot.steps} steps "
          f"({autopilot.cache.repeats} repeated steps answered from cache)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
