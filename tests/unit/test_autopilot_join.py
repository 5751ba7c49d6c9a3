"""The autopilot process's first step (``autopilot.runner``): its clock starts at its own
plant's first step, never at a step the plant re-sent to an earlier process of ours.

A plant that restarts a flight for a restarted autopilot (``--reconnect``) keeps re-sending
the last step of the old flight to the address the killed process had; a restarted process
bound to that address hears it before the plant hears the new BOOT heartbeat. The CI run that
found this (a loaded machine) fixed t = 0 at the old flight's t = 2.099 s, dropped every step of
the fresh flight as older than that, and both sides then waited for the other.
"""

from __future__ import annotations

import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from autopilot.build import build_stack, load_setup
from autopilot.runner import Autopilot, AutopilotConfig
from mavlink_link import codec, wire
from mavlink_link.lockstep import ACCEPTED, statustext
from mavlink_link.transport import PlantAddress
from sitl_common.samples import ImuSample
from sitl_common.scenario import load_scenario
from tests.paths import SCENARIO

pytestmark = pytest.mark.io  # a real autopilot runner on loopback UDP

HOST = "127.0.0.1"


def step(framer: wire.Framer, time_usec: int) -> bytes:
    imu = ImuSample(time_usec, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0), (0.2, 0.0, 0.4), 1013.25,
                    0.0, 15.0)
    return framer.frame(codec.HIL_SENSOR, codec.encode_imu(imu))


def received(data: bytes) -> list[wire.Received]:
    messages, malformed = wire.parse_datagram(data)
    assert not malformed
    return messages


def answers(plant: socket.socket) -> list[int]:
    """The time_usec of every HIL_ACTUATOR_CONTROLS the autopilot sent to ``plant``."""
    plant.setblocking(False)
    out = []
    while True:
        try:
            data = plant.recv(65535)
        except BlockingIOError:
            return out
        out += [codec.decode_actuators(m.payload).time_usec for m in received(data)
                if m.msg_id == codec.HIL_ACTUATOR_CONTROLS.id]


def test_a_step_of_an_earlier_flight_is_forgotten_when_our_plant_greets_us() -> None:
    scenario = load_scenario(SCENARIO)
    stack = build_stack(load_setup(scenario, estimator="truth", quiet=True))
    plant = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plant.bind((HOST, 0))
    config = AutopilotConfig(plant=PlantAddress("udp", HOST, plant.getsockname()[1]),
                             idle_exit=0.0)
    autopilot = Autopilot(stack, config)
    framer = wire.Framer(1, 51)
    try:
        autopilot._serve(received(step(framer, 2_099_000)))  # the old flight's, re-sent
        assert autopilot.steps == 0  # held: a first step past t = 0 waits for a greeting
        greeting = framer.pack(statustext(f"{ACCEPTED}: flight starts at t=0.000 s",
                                          mavlink.MAV_SEVERITY_INFO))
        autopilot._serve(received(greeting + step(framer, 0)))
        autopilot._serve(received(step(framer, 1000)))
        assert autopilot._joining is None and autopilot._offset == 0
        assert answers(plant) == [0, 1000]  # our flight's steps, on our flight's clock
    finally:
        plant.close()
        assert autopilot.link is not None
        autopilot.link.close()


def test_the_process_hook_runs_once_after_the_warm_up() -> None:
    """``after_warm_up`` (the process's ``freeze_start_up``) comes once, after the stack's
    warm-up: what it freezes includes numba and the kernels the warm-up loaded."""
    scenario = load_scenario(SCENARIO)
    stack = build_stack(load_setup(scenario, estimator="truth", quiet=True), warm_up=False)
    plant = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plant.bind((HOST, 0))
    autopilot = Autopilot(stack, AutopilotConfig(
        plant=PlantAddress("udp", HOST, plant.getsockname()[1]), idle_exit=0.0))
    seen: list[bool] = []
    warm_up = stack.warm_up
    stack.warm_up = lambda: (seen.append(False), warm_up())[-1]  # type: ignore[method-assign]
    autopilot.after_warm_up = lambda: seen.append(True)
    try:
        autopilot._warm_up()
        assert seen == [False, True]
    finally:
        plant.close()
        assert autopilot.link is not None
        autopilot.link.close()
