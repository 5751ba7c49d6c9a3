"""The compiled floor of a flight: its kernels called back to back in one compiled loop.

What the in-process loop (:func:`sitl.simulate.simulate`) costs beyond its kernels is glue: the
commander and its detectors, the sensor models, the wire's rounding, the named tuples built at
each kernel call. :func:`fly_floor` flies the same scenario with none of it: a compiled driver
(:func:`floor_loop`, a kernel of :mod:`sitl_common.jit`) calls, per physics step, the very
kernels the loop calls, in the loop's order, with no Python between them:

* the setpoint, :func:`autopilot.navigation.trajectory.sample_kernel` (the scenario's
  trajectory file, started at the first step);
* the truth estimate's Euler angles, :data:`sitl_common.quaternions.euler_kernel`;
* the controller's tick, :func:`autopilot.control.hsmo_controller.hsmo_step`;
* the wire's controls to rotor speeds, :func:`sitl_common.airframe.commanded_speeds`;
* the physics step, :func:`plant.model.flight_step`.

It is a yardstick, not a flight: the ground is only a floor (the state is held at z >= 0 with
the plant's touch-down rule, no lift-off test, no land detector), nothing is rounded to the
wire's float32, and no commander decides anything; for the paper experiment, which leaves the
ground at the first step and never comes back, it flies the loop's trajectory to within the
wire's rounding. ``scripts/benchmark.py`` prints the in-process loop's rate as a share of it.
"""

from __future__ import annotations

import time
from typing import Any

from autopilot.build import build_stack, load_setup
from autopilot.control.hsmo_controller import HsmoController, hsmo_step
from autopilot.navigation.trajectory import SampledTrajectory, sample_kernel
from plant.build import build_plant
from plant.model import QuadrotorPlant, flight_step
from sitl_common.airframe import commanded_speeds
from sitl_common.jit import kernel, square
from sitl_common.quaternions import euler_kernel
from sitl_common.scenario import Scenario


@kernel
def floor_loop(steps: int, dt_usec: int, s: Any, physics: Any, terms: Any, summed: bool,
               winds: Any, omega_max: float, thrust: bool,
               memory: Any, constants: Any, tilt_max: float, composite: bool,
               trajectory: Any) -> Any:
    """``steps`` physics steps of the flight's kernels back to back (the module docstring) from
    the state ``s`` -> the state after them. ``memory`` (the controller's, written in place)
    and ``constants`` are :class:`HsmoController`'s records, ``physics`` the plant's
    (:data:`plant.model.CONSTANTS`), ``trajectory`` the setpoints' :meth:`SampledTrajectory.
    compiled_form`."""
    t_first, t_last, breaks, coeffs, order, first, last = trajectory
    dt = dt_usec * 1e-6
    now = (0.0, 0.0, 0.0, 0.0)
    for k in range(steps):
        t_usec = k * dt_usec
        t = t_usec * 1e-6
        sp_p, sp_v, sp_a, sp_yaw, _ = sample_kernel(t, t_first, t_last, breaks, coeffs, order,
                                                    first, last)
        position = (s[0], s[1], s[2])
        velocity = (s[3], s[4], s[5])
        euler = euler_kernel((s[6], s[7], s[8], s[9]))
        rates = (s[10], s[11], s[12])
        omega, _signals = hsmo_step(memory, t, position, velocity, euler, rates, sp_p, sp_v,
                                    sp_a, sp_yaw, constants, tilt_max, composite,
                                    dt if k > 0 else 0.0, False, (0.0, 0.0, 0.0), 0.0)
        f1, f2, f3, f4 = (omega[0] / omega_max, omega[1] / omega_max, omega[2] / omega_max,
                          omega[3] / omega_max)
        if thrust:
            f1, f2, f3, f4 = square(f1), square(f2), square(f3), square(f4)
        command = commanded_speeds((f1, f2, f3, f4), omega_max, thrust)
        s1, _acceleration, o1, _force, _field = flight_step(
            s, t_usec, dt, physics, command, now, terms, summed, winds)
        if s1[2] < 0.0:  # the ground: touched down and at rest (RigidBody.settle)
            s1 = (s1[0], s1[1], 0.0, 0.0, 0.0, 0.0, s1[6], s1[7], s1[8], s1[9], 0.0, 0.0, 0.0)
        s = s1
        now = o1
    return s


def floor_arguments(plant: QuadrotorPlant, controller: HsmoController,
                    trajectory: SampledTrajectory) -> tuple[Any, ...]:
    """:func:`floor_loop`'s arguments after ``steps`` and ``dt_usec`` for this plant, controller
    and trajectory (their compiled forms)."""
    physics, _, terms, summed, omega_max, thrust, _ = plant.compiled_form()
    return (plant.body.s, physics, terms, summed, ((0.0, 0.0, 0.0),) * 3, omega_max, thrust,
            controller.memory, controller.constants, float(controller.tilt_max),
            bool(controller.composite), trajectory.compiled_form())


def fly_floor(scenario: Scenario, duration: float,
              warm: bool = True) -> tuple[int, float, tuple[float, ...]]:
    """The floor of ``scenario`` over ``duration`` simulated seconds (the truth estimator, the
    scenario's controller, which must be the HSMO controller, and its trajectory file, without
    wind): (steps, CPU seconds of the compiled loop alone (this process's: a loaded machine's
    preemptions not counted), the final state). The driver is
    compiled (or loaded) by a first short call, not timed (``warm``: False when it is known to
    be, by an earlier call)."""
    plant = build_plant(scenario)
    if plant.wind is not None:
        raise ValueError("the floor flies without wind")
    stack = build_stack(load_setup(scenario, estimator="truth"))
    controller, trajectory = stack.controller, stack.trajectory
    if not isinstance(controller, HsmoController) or not isinstance(trajectory,
                                                                   SampledTrajectory):
        raise ValueError("the floor flies the HSMO controller on a trajectory file")
    steps = int(round(duration * 1e6 / plant.dt_usec)) + 1
    arguments = floor_arguments(plant, controller, trajectory)
    if warm:
        floor_loop(1, plant.dt_usec, *arguments)  # compiled or loaded here
        controller.reset()
    started = time.process_time()
    final = floor_loop(steps, plant.dt_usec, *arguments)
    return steps, time.process_time() - started, tuple(final)
