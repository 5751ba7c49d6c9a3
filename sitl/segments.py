"""Compiled segments of the in-process loop: quiet steps flown in one compiled call.

Most steps of a flight decide nothing: the vehicle is in the air on its trajectory, the sensors
measure the truth of the step, the commander's detectors watch and stay quiet. For such steps
the in-process loop (:class:`plant.loop.Simulation`) is the flight's kernels and a little
arithmetic between them, and its Python glue costs ten times the kernels
(``scripts/benchmark.py``'s compiled floor). :func:`fly_segment` flies a run of them in one
compiled call, per step exactly what the loop does (DESIGN.md, "Compiled code"):

* the plant's truth at step k, rounded as the MAVLink link rounds it (float32, ODOMETRY) when
  the flight rounds, and the truth estimator's estimate of it (its Euler angles,
  :data:`sitl_common.quaternions.euler_kernel`); at a step a GPS fix is due, the truth it
  measures, kept for the receiver, which is asked afterwards at the steps flown
  (:meth:`QuadrotorPlant.replay_gps`: its queue, its errors and its random draws as the loop
  leaves them, and the stack given the last fix delivered);
* the commander's quiet conditions (:class:`autopilot.commander.commander.QuietTicks`), checked
  before anything of the step is done: the first that fails ends the segment there, and the
  loop flies that step in Python;
* the setpoint (:func:`autopilot.navigation.trajectory.sample_kernel`), the controller's tick
  (:func:`autopilot.control.hsmo_controller.hsmo_step`), the command as the wire carries it,
  the throttle and the battery's drain (:func:`autopilot.battery.drained`);
* the plant's rotors (:func:`sitl_common.airframe.commanded_speeds`, a non-finite command held
  as the plant holds it), the logged rows (:func:`plant.model.log_row_kernel`, the
  controller's signals) and the physics step (:func:`plant.model.flight_step`). A step that
  touches the ground or flips over ends the segment before its physics step is taken: the plant
  takes that one itself (:meth:`plant.model.QuadrotorPlant.advance`, its ground and crash rules).

Every function called is the one the Python loop calls (or compiles from the same source);
nothing here restates their arithmetic. Which flights can be flown so is checked once
(:meth:`Segments.of`: the HSMO controller on a trajectory file, the truth estimator, the
plant's own model, one sensor step per physics step, the JIT on), which steps at each call
(:meth:`QuadrotorPlant.quiet`, :meth:`FlightStack.quiet_ticks`); then the plant, the
stack and the loop take the flight up where the segment left it (their ``resume``), and the
flight goes on as if every step had been flown one by one: ``tests/flight/test_segments.py``
holds the logs and the final state of both processes' objects equal, bit for bit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from autopilot.battery import drained, rotor_power
from autopilot.commander.commander import QuietTicks
from autopilot.commander.failure_detector import over_limit
from autopilot.control.hsmo_controller import HsmoController, hsmo_step
from autopilot.estimation.interface import VehicleEstimate
from autopilot.estimation.truth import TruthEstimator
from autopilot.flight_stack import FlightStack
from autopilot.navigation.trajectory import SampledTrajectory, sample_kernel
from mavlink_link.codec import gps_as_received
from plant.loop import Simulation
from plant.model import STILL, QuadrotorPlant, flight_step, log_row_kernel
from sitl_common import jit
from sitl_common.airframe import commanded_speeds
from sitl_common.jit import CompiledStep, kernel, square
from sitl_common.logs import ColumnLog, CsvLog
from sitl_common.quaternions import euler_kernel
from sitl_common.samples import ActuatorCommand, GpsSample

MAX_STEPS = 1000  # steps a segment flies at most (a stop request is seen between segments)
FENCE_MARGIN = 1e-9  # quiet strictly inside GF_MAX_HOR_DIST by this share: never on its edge
_over_limit = kernel(over_limit)  # the failure detector's test, compiled from its source
_drained = kernel(drained)  # the battery's drain, compiled from its source
_rotor_power = kernel(rotor_power)


@kernel
def _f32(x: float) -> float:
    """``x`` as a MAVLink float32 field carries it (round to nearest, as ``struct`` packs)."""
    return float(np.float32(x))


@kernel
def _wire_overflows(x: float, rounded: float) -> bool:
    """A finite value too large for float32: ``struct`` raises on it, so the loop must."""
    return math.isinf(rounded) and not math.isinf(x)


@kernel
def fly_segment(k0: int, steps: int, dt_usec: int, wire: bool, s: Any, command: Any, now: Any,
                physics: Any, rotors: Any, terms: Any, summed: bool, omega_max: float,
                thrust: bool, instant: bool, memory: Any, constants: Any, tilt_max: float,
                composite: bool, period: float, trajectory: Any, task_start: float,
                quiet: Any, battery: Any, last_step_usec: int, plant_rows: Any,
                autopilot_rows: Any, logging: bool, due_steps: Any, due_count: int,
                due_truth: Any) -> Any:
    """Fly steps ``k0``, ``k0 + 1``, ... (at most ``steps``) of the in-process loop while they
    are quiet (the module docstring) -> (steps flown, whether the next step stopped before its
    physics step only, the plant's state, rotor command, rotor speeds, acceleration, IMU truth
    (specific force, field), non-finite commands held, the last tick's estimate parts, wire
    controls and signals, the throttle, the battery's charge consumed and its last step).

    ``s``, ``command``, ``now``: the plant's state, rotor command and speeds at step k0.
    ``trajectory``: the task's :meth:`SampledTrajectory.compiled_form`, started at
    ``task_start``. ``quiet``: the :class:`QuietTicks` fields. ``battery``: (consumed mAh,
    capacity mAh, cells, efficiency). Rows of the plant's and the autopilot's logs go to
    ``plant_rows`` and ``autopilot_rows`` when ``logging``. The true position and velocity at
    the steps a GPS fix is due (the first ``due_count`` of ``due_steps``, rising) go to
    ``due_truth``, for the receiver to be asked afterwards (:meth:`QuadrotorPlant.replay_gps`).
    ``memory`` is written in place."""
    dt = dt_usec * 1e-6
    t_first, t_last, breaks, coeffs, order, first, last = trajectory
    until_t, fail_roll, fail_pitch, min_height, min_climb, max_distance, max_height = quiet
    consumed, capacity, cells, efficiency = battery
    fence2 = square(max_distance * (1.0 - FENCE_MARGIN)) if max_distance > 0.0 else 0.0
    acceleration = (0.0, 0.0, 0.0)
    imu = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    estimate = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0))
    controls = (0.0, 0.0, 0.0, 0.0)
    signals = (0.0,) * 38
    fraction = 0.0
    rejected = 0
    done = 0
    due = 0
    pending = False
    while done < steps:
        k = k0 + done
        t_usec = k * dt_usec
        t = t_usec * 1e-6
        if due < due_count and due_steps[due] == k:  # a GPS fix due: the truth it measures
            for i in range(6):
                due_truth[due, i] = s[i]
            due += 1
        # the truth as the autopilot receives it (mavlink_link.codec._received_truth)
        p = (s[0], s[1], s[2])
        v = (s[3], s[4], s[5])
        q = (s[6], s[7], s[8], s[9])
        w = (s[10], s[11], s[12])
        if wire:
            rp = (_f32(p[0]), _f32(p[1]), _f32(p[2]))
            rv = (_f32(v[0]), _f32(v[1]), _f32(v[2]))
            rq = (_f32(q[0]), _f32(q[1]), _f32(q[2]), _f32(q[3]))
            rw = (_f32(w[0]), _f32(w[1]), _f32(w[2]))
            if (_wire_overflows(p[0], rp[0]) or _wire_overflows(p[1], rp[1])
                    or _wire_overflows(p[2], rp[2]) or _wire_overflows(v[0], rv[0])
                    or _wire_overflows(v[1], rv[1]) or _wire_overflows(v[2], rv[2])
                    or _wire_overflows(q[0], rq[0]) or _wire_overflows(q[1], rq[1])
                    or _wire_overflows(q[2], rq[2]) or _wire_overflows(q[3], rq[3])
                    or _wire_overflows(w[0], rw[0]) or _wire_overflows(w[1], rw[1])
                    or _wire_overflows(w[2], rw[2])):
                break
            p, v, q, w = rp, rv, rq, rw
        euler = euler_kernel(q)  # the truth estimator's estimate
        # the commander's quiet conditions (QuietTicks), before the tick does anything
        if not (t < until_t) or _over_limit(euler[0], fail_roll) \
                or _over_limit(euler[1], fail_pitch) or not (p[2] >= min_height):
            break
        if fence2 > 0.0 and not (p[0] * p[0] + p[1] * p[1] < fence2):
            break
        if max_height > 0.0 and p[2] > max_height:
            break
        sp_p, sp_v, sp_a, sp_yaw, _ = sample_kernel(t - task_start, t_first, t_last, breaks,
                                                    coeffs, order, first, last)
        if not (sp_v[2] > min_climb):
            break
        omega, signals = hsmo_step(memory, t, p, v, euler, w, sp_p, sp_v, sp_a, sp_yaw,
                                   constants, tilt_max, composite, period, False,
                                   (0.0, 0.0, 0.0), 0.0)
        # the flight stack's answer and settle (FlightStack.answer, settle)
        f1, f2, f3, f4 = (omega[0] / omega_max, omega[1] / omega_max, omega[2] / omega_max,
                          omega[3] / omega_max)
        fraction = (f1 + f2 + f3 + f4) / 4  # FlightStack.settle's throttle
        if last_step_usec >= 0:
            consumed = _drained(consumed, capacity, cells, efficiency,
                                _rotor_power(fraction, True), (t_usec - last_step_usec) * 1e-6)
        last_step_usec = t_usec
        c = (square(f1), square(f2), square(f3), square(f4)) if thrust else (f1, f2, f3, f4)
        if wire:
            c = (_f32(c[0]), _f32(c[1]), _f32(c[2]), _f32(c[3]))
        controls = c
        estimate = (p, v, q, euler, w)
        # the plant's apply (QuadrotorPlant._drive: a non-finite command is held)
        if (math.isfinite(c[0]) and math.isfinite(c[1]) and math.isfinite(c[2])
                and math.isfinite(c[3])):
            command = commanded_speeds(c, omega_max, thrust)
        else:
            rejected += 1
        if instant:
            now = command
        if logging:
            row = log_row_kernel(s, t, now, rotors, terms, summed)
            for i in range(len(row)):
                plant_rows[done, i] = row[i]
            autopilot_rows[done, 0] = t
            for i in range(len(signals)):
                autopilot_rows[done, i + 1] = signals[i]
        s1, a1, o1, specific_force, field = flight_step(s, t_usec, dt, physics, command, now,
                                                        terms, summed, STILL)
        if s1[2] < 0.0 or s1[7] * s1[7] + s1[8] * s1[8] > 0.5:
            pending = True  # the ground or a flip: QuadrotorPlant.advance takes this one
            break
        s, now, acceleration, imu = s1, o1, a1, (specific_force, field)
        done += 1
    return (done, pending, s, command, now, acceleration, imu, rejected, estimate, controls,
            signals, fraction, consumed, last_step_usec)


class Segments:
    """One flight's compiled segments: what :func:`fly_segment` takes that does not change
    during the flight, built once (:meth:`of`), and :meth:`fly`, which flies a segment from the
    loop's next step and hands the flight back to the plant, the stack and the loop."""

    def __init__(self, plant: QuadrotorPlant, stack: FlightStack, controller: HsmoController,
                 trajectory: SampledTrajectory, wire_rounding: bool, plant_log: CsvLog | None,
                 autopilot_log: CsvLog | None) -> None:
        self.plant, self.stack, self.controller = plant, stack, controller
        self.wire_rounding = wire_rounding
        # a fix as the stack keeps it: as the link delivers it, or as measured
        self._gps_received = gps_as_received if wire_rounding else _as_measured
        self._due_steps = np.zeros(MAX_STEPS, dtype=np.int64)  # GPS fixes due in a segment
        self._due_truth = np.zeros((MAX_STEPS, 6))  # and the truth there (x y z vx vy vz)
        self.plant_log, self.autopilot_log = plant_log, autopilot_log
        self._trajectory_task = trajectory
        self._trajectory = trajectory.compiled_form()
        self._plant_form = plant.compiled_form()
        self._logging = plant_log is not None or autopilot_log is not None
        # where the kernel writes the logs' rows: a column log's own block, else an array
        # whose rows are appended to the log after the segment (or none: no log)
        self._plant_rows = _RowsFor(plant_log, len(plant.log_columns), self._logging)
        self._autopilot_rows = _RowsFor(autopilot_log, len(stack.log_columns), self._logging)
        self.flown = 0  # steps flown in segments
        self.segments = 0
        self._fly_segment = CompiledStep(fly_segment)  # dispatched once, at the first segment

    @staticmethod
    def of(plant: object, stack: FlightStack, wire_rounding: bool,
           plant_log: CsvLog | None, autopilot_log: CsvLog | None) -> Segments | None:
        """The flight's segments, or None when it has none to fly: the JIT off (the loop is
        then the reference it is tested against), another plant, controller, estimator or
        setpoint source (a subclass too: a plug-in may fly otherwise), or wind (their steps
        are the Python loop's)."""
        controller, trajectory = stack.controller, stack.trajectory
        # the classes themselves: a subclass (a user's plug-in) may fly otherwise
        if (not jit.ENABLED or type(plant) is not QuadrotorPlant or plant.wind is not None
                or type(controller) is not HsmoController
                or type(stack.estimator) is not TruthEstimator
                or type(trajectory) is not SampledTrajectory):
            return None
        assert isinstance(plant, QuadrotorPlant) and isinstance(controller, HsmoController)
        assert isinstance(trajectory, SampledTrajectory)
        return Segments(plant, stack, controller, trajectory, wire_rounding, plant_log,
                        autopilot_log)

    def warm_up(self) -> None:
        """Load (or compile) :func:`fly_segment` for this flight's argument types now, flying no
        step (the loop calls it when it is built, :meth:`InProcessAutopilot.prepare_loop`, so
        that the first segment does not wait for it)."""
        plant, stack, controller, battery = self.plant, self.stack, self.controller, \
            self.stack.battery
        s, command, now = plant.compiled_state()
        floats = (tuple(float(x) for x in s), tuple(float(x) for x in command),
                  tuple(float(x) for x in now))
        quiet = QuietTicks(math.inf, 0.0, 0.0, 0.0, -math.inf, 0.0, 0.0)
        self._fly_segment.warm_up(
            0, 0, plant.dt_usec, self.wire_rounding, *floats, *self._plant_form,
            controller.memory, controller.constants, float(controller.tilt_max),
            bool(controller.composite), float(controller.period), self._trajectory, math.nan,
            tuple(quiet), (float(battery.consumed_mah), float(battery.capacity_mah),
                           int(battery.cells), float(battery.efficiency)),
            int(stack.last_step_usec), self._plant_rows.rows, self._autopilot_rows.rows,
            self._logging, self._due_steps, 0, self._due_truth)

    def fly(self, sim: Simulation, limit: int) -> int:
        """Fly at most ``limit`` steps from the loop's next one while they are quiet, as the
        loop would; the number flown (0: the next step is the loop's own)."""
        plant, stack = self.plant, self.stack
        k = sim.k
        task = stack.commander.setpoints.task
        if (k == 0 or sim.sensor_every != 1 or sim.stalls is not None or task is None
                or task.trajectory is not self._trajectory_task or sim.last_command is None
                or not sim.last_command.armed):
            return 0
        if not plant.quiet():
            return 0
        steps = min(limit, MAX_STEPS, self._plant_rows.free(), self._autopilot_rows.free())
        if steps <= 0:
            return 0
        quiet = stack.quiet_ticks(plant.dt_usec)
        if quiet is None:
            return 0
        return self._fly(sim, k, steps, task.start, quiet)

    def _fly(self, sim: Simulation, k: int, steps: int, task_start: float,
             quiet: QuietTicks) -> int:
        plant, stack, controller = self.plant, self.stack, self.controller
        battery = stack.battery
        due = plant.gps.due_steps(k, k + steps)
        self._due_steps[:len(due)] = due
        arguments = (
            k, steps, plant.dt_usec, self.wire_rounding, *plant.compiled_state(),
            *self._plant_form, controller.memory, controller.constants,
            float(controller.tilt_max), bool(controller.composite), float(controller.period),
            self._trajectory, float(task_start), tuple(quiet),
            (float(battery.consumed_mah), float(battery.capacity_mah), int(battery.cells),
             float(battery.efficiency)),
            stack.last_step_usec, self._plant_rows.rows, self._autopilot_rows.rows,
            self._logging, self._due_steps, len(due), self._due_truth)
        fly = self._fly_segment
        if fly.exact is fly.kernel:  # not warmed up (warm_up): compiled or loaded now
            fly.warm_up(*arguments[:1], 0, *arguments[2:])  # no step flown, nothing written
        (done, pending, s, command, now, acceleration, imu, rejected, estimate, controls,
         signals, fraction, consumed, _) = fly(*arguments)
        ticks = done + pending  # a pending step was ticked and logged, not advanced
        if ticks == 0:
            return 0
        self.segments += 1
        self.flown += done
        self._plant_rows.wrote(ticks)
        self._autopilot_rows.wrote(ticks)
        last = k + ticks - 1
        time_usec = last * plant.dt_usec
        p, v, q, euler, w = estimate
        state = tuple.__new__(VehicleEstimate, (time_usec, p, v, q, euler, w))
        truth = {j: (tuple(row[:3]), tuple(row[3:])) for j, row in
                 zip(due, self._due_truth[:len(due)].tolist(), strict=True) if j <= last}
        fix = plant.replay_gps(k, last + 1, truth)  # the receiver asked at the steps flown
        stack.resume(time_usec, state, ticks, fraction, consumed,
                     None if fix is None else self._gps_received(fix))
        controller.resume(tuple(signals))
        sim.last_command = tuple.__new__(ActuatorCommand, (time_usec, controls, True, True))
        if pending:
            # step `last` sensed, answered, applied and logged: its physics step is the plant's
            plant.resume(last, s, command, now, acceleration, None, rejected)
            plant.advance()
        else:  # step `last` flown: the state it integrated to, with its IMU truth
            plant.resume(last, s, command, now, acceleration, imu, rejected)
        sim.k = k + ticks
        return int(ticks)


def _as_measured(fix: GpsSample) -> GpsSample:
    return fix


class _RowsFor:
    """Where :func:`fly_segment` writes a log's rows (``rows``, at most :meth:`free`): a
    :class:`ColumnLog`'s own block (no copy), else an array of MAX_STEPS rows appended to the
    log (a CSV log) when the segment is done; a one-row array nothing is written to when the
    flight keeps no logs."""

    def __init__(self, log: CsvLog | ColumnLog | None, width: int, logging: bool) -> None:
        self.log = log
        self._direct = isinstance(log, ColumnLog)
        self.rows = np.zeros((MAX_STEPS if logging else 1, width))

    def free(self) -> int:
        """Rows that can be written now (refreshing :attr:`rows` to a column log's block)."""
        if not self._direct:
            return MAX_STEPS
        assert isinstance(self.log, ColumnLog)
        self.rows = self.log.free_rows()
        return len(self.rows)

    def wrote(self, n: int) -> None:
        """``n`` rows written: the column log told, or the rows appended to the log."""
        if self.log is None or n == 0:
            return
        if self._direct:
            assert isinstance(self.log, ColumnLog)
            self.log.wrote(n)
        else:
            self.log.extend(self.rows[:n])
