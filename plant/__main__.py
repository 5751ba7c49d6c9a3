"""``python -m plant``: run the simulated vehicle for a scenario and serve it over MAVLink."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from sitl.common.scenario import load_scenario
from sitl.common.airframe import ConfigError, load_vehicle, read_vector3
from plant.disturbances import disturbance_from_config
from plant.rigid_body import RigidBodyState
from plant.simulator import PlantConfig, Simulator


def initial_state_from_config(table: dict) -> RigidBodyState:
    """Paper frame: position [m], velocity [m/s], euler_deg = [roll, pitch, yaw], rates [rad/s]."""
    where = "[plant.initial_state]"
    roll, pitch, yaw = (math.radians(a) for a in read_vector3(table, "euler_deg", where))
    return RigidBodyState.from_euler(
        read_vector3(table, "position", where), read_vector3(table, "velocity", where),
        (roll, pitch, yaw), read_vector3(table, "angular_rate", where),
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m plant",
        description="Simulated quadrotor (Zhao et al. 2020 model) serving PX4's simulator "
        "MAVLink API over UDP: HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION and ODOMETRY out, "
        "HIL_ACTUATOR_CONTROLS in.",
    )
    p.add_argument("scenario", type=Path, help="scenario TOML file (see missions/)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=4560, help="UDP port to bind (default 4560)")
    p.add_argument("--free-run", action="store_true",
                   help="pace to the wall clock instead of lockstep (for watching live)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="free-run: simulated seconds per wall-clock second (default 1)")
    p.add_argument("--rate", type=float, help="physics rate [Hz] (default: the scenario's)")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    p.add_argument("--vehicle", type=Path, help="vehicle file (default: the scenario's)")
    p.add_argument("--log-dir", type=Path, help="write plant.csv and simlink.tlog here")
    p.add_argument("--resend-timeout", type=float, default=0.05,
                   help="lockstep: re-send a step after this many seconds without answer")
    p.add_argument("--give-up-after", type=float, default=10.0,
                   help="lockstep: stop if a step is unanswered this long [s]")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        vehicle = load_vehicle(args.vehicle or scenario.vehicle_path)
        plant_cfg = scenario.plant
        initial = initial_state_from_config(plant_cfg.get("initial_state", {}))
        disturbance = disturbance_from_config(plant_cfg.get("disturbance", {}), vehicle)
        if args.speed <= 0 or (args.rate is not None and args.rate <= 0):
            raise ConfigError("--speed and --rate must be positive")
        config = PlantConfig(
            duration=args.duration or scenario.duration,
            physics_rate_hz=args.rate or scenario.physics_rate_hz,
            host=args.host, port=args.port, lockstep=not args.free_run, speed=args.speed,
            resend_timeout=args.resend_timeout, give_up_after=args.give_up_after,
            gps_rate_hz=float(plant_cfg.get("gps_rate_hz", 10.0)), log_dir=args.log_dir,
        )
    except ConfigError as exc:
        print(f"plant: error: {exc}", file=sys.stderr)
        return 2
    sim = Simulator(vehicle, initial, disturbance, scenario.home, config)
    try:
        stats = sim.run()
    except KeyboardInterrupt:
        print("plant: interrupted", file=sys.stderr)
        return 130
    except (TimeoutError, RuntimeError) as exc:
        print(f"plant: error: {exc}", file=sys.stderr)
        return 1
    print(f"plant: done, {stats.steps} steps in {stats.wall_time:.2f} s wall "
          f"({stats.steps / config.physics_rate_hz / max(stats.wall_time, 1e-9):.1f}x real time), "
          f"{stats.resends} re-sends, {stats.stale_replies} stale, {stats.late_replies} late, "
          f"{stats.bad_datagrams} bad datagrams, {stats.rejected_commands} rejected commands",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
