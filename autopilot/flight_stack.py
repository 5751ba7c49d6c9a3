"""The flight stack: one autopilot step with no sockets (DESIGN.md, "The flight stack").

``FlightStack.step(frame)`` takes one physics step's typed sensor samples and returns the
actuator command and the controller's and estimator's named signals. Inside: the estimator turns
the samples into a state, the commander advances modes and picks the setpoint, the controller
computes rotor speeds (or the stack idles the rotors on the ground), and the battery is drained.
In Offboard on an attitude stream the commander's attitude setpoint goes to the controller's
attitude entry instead (``update_attitude``: the position loop bypassed).

Every step is answered. Without an estimate (the filter not aligned yet, or no ground truth for
the truth estimator) the rotors are stopped and the reason is said once, on stderr and as an
event. The estimator's health gates arming (a pre-arm check with its reason), and an unhealthy
estimate in the air is a failsafe: the vehicle lands, as PX4's commander does when its
position estimate fails (COM_POS_FS_EPH). The autopilot
process (:mod:`autopilot.runner`) is MAVLink transport around this object; the in-process loop
(:func:`sitl.simulate.simulate`) calls it directly. Both fly the same code.

The nominal period (:attr:`FlightStack.period`) is learned from the frames: the shortest
interval between two frames seen so far (the sensor period; the first two frames on the ground
give it, and a gap never lowers it). The controller gets it as its ``period``, the step bound
of its integrators (DESIGN.md, "The flight stack": a longer interval is a gap and is caught
up in pieces of about the period, or clamped to it).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import NamedTuple

from autopilot.battery import Battery, rotor_power
from autopilot.commander.commander import Commander, QuietTicks
from autopilot.commander.events import Severity
from autopilot.control.interface import Controller
from autopilot.control.registry import apply_gains
from autopilot.estimation.interface import Estimator, VehicleEstimate
from autopilot.failure_injection import OFF, FailureInjector, Fault
from autopilot.settings import FlightSettings
from sitl_common.airframe import THRUST_FRACTION, VehicleParams
from sitl_common.frames import flip, flip_euler
from sitl_common.quaternions import Quaternion, quaternion_from_euler, rotate
from sitl_common.samples import ActuatorCommand, GpsSample, ImuSample, SensorFrame
from sitl_common.setpoints import Trajectory

IDLE_FRACTION = 0.1  # armed on the ground: rotors spin slowly (lift far below weight)


class StepResult(NamedTuple):
    command: ActuatorCommand
    signals: tuple[float, ...] | None  # controller's + estimator's; None while idling (not logged)


class FlightStack:
    """Estimator -> commander -> controller -> actuator command, for one vehicle model.

    The constructor changes nothing it is given: the builder (:func:`autopilot.build.
    build_stack`) sets the controller's tilt limit and registers :meth:`estimator_check` with
    the commander, once. ``trajectory`` is the setpoint source the builder starts the commander
    on (None: none), kept to be warmed up with the rest (:meth:`warm_up`)."""

    def __init__(self, model: VehicleParams, controller: Controller, estimator: Estimator,
                 commander: Commander, battery: Battery | None = None,
                 trajectory: Trajectory | None = None, faults: Sequence[Fault] = ()) -> None:
        self.model = model
        self.controller = controller
        self.trajectory = trajectory
        self.estimator = estimator
        self.commander = commander
        self.battery = battery or Battery()
        self.state: VehicleEstimate | None = None
        self.gps: GpsSample | None = None  # the last fix, for telemetry
        self.imu: ImuSample | None = None  # the last IMU sample, for the ULog
        self.time = 0.0  # s of simulated time at the last step
        self.rotor_fraction = 0.0  # mean rotor-speed command / omega_max (throttle)
        self.steps = 0
        self.failsafe: str | None = None  # why the estimator failsafe fired (None: it did not)
        self._last_step_usec = -1
        self._unsettled: tuple[tuple[float, ...], bool, int] | None = None  # answered, to settle
        self._said: str | None = None  # the last "no estimate" reason told
        self.period = 0.0  # s, the nominal period: the shortest frame interval (0: not known)
        self._period_usec = 1 << 60  # the same in us (not known: longer than any interval)
        self._last_frame_usec = 1 << 62  # the last frame's time (none yet: after any frame's)
        self._gyro_offset = _gyro_offset_flu(commander.settings)  # CAL_GYRO0_*OFF (None: 0)
        self._board = _board_rotation(commander.settings)  # SENS_BOARD_*_OFF (None: 0)
        # the simulator module's failure injection (issue 20): sensors in, motors out; a
        # scenario's [[autopilot.faults]] scheduled
        self.faults = FailureInjector(len(model.rotors), model.command == THRUST_FRACTION, faults)

    @property
    def log_columns(self) -> tuple[str, ...]:
        """Columns of the per-step log: time, the controller's signals, the estimator's."""
        return ("t", *self.controller.signal_names, *self.estimator.signal_names)

    def step(self, frame: SensorFrame) -> StepResult:
        """One control tick at the frame's time (rotors stopped while there is no estimate):
        :meth:`answer`, then :meth:`settle`."""
        result = self.answer(frame)
        self.settle()
        return result

    def answer(self, frame: SensorFrame) -> StepResult:
        """The part of a tick the actuator command needs. The autopilot process sends the
        command, then calls :meth:`settle` (while the plant steps); anything else calls
        :meth:`step`, which does both."""
        if frame.imu.time_usec >= self.faults.due_usec:  # a failure in force or due
            frame = self._failed(frame)
        if self._board is not None:  # a level calibration's board rotation (issue 20)
            frame = _levelled(frame, self._board)
        if self._gyro_offset is not None:  # a gyro calibration's offsets (issue 20)
            frame = _calibrated(frame, self._gyro_offset)
        imu, gps = frame.imu, frame.gps
        self.imu = imu
        if gps is not None:
            self.gps = gps
        state = self.estimator.update(frame)
        time_usec = imu.time_usec  # frame.time_usec
        interval = time_usec - self._last_frame_usec
        self._last_frame_usec = time_usec
        if 0 < interval < self._period_usec:
            self._learn_period(interval)
        if state is None:
            return self._no_estimate(time_usec)
        t = time_usec * 1e-6
        commander = self.commander
        commander.update(t, state)
        self._check_failsafe()
        signals = None
        if commander.idle:  # disarmed, or armed on the ground with nowhere to go
            self.controller.reset()
            speeds = (IDLE_FRACTION if commander.armed else 0.0,) * 4
        else:
            attitude = commander.attitude_setpoint()  # offboard attitude: no position loop
            if attitude is None:
                rotor_speeds, controller_signals = self.controller.update(
                    t, state, commander.setpoints.setpoint())
            else:
                rotor_speeds, controller_signals = self.controller.update_attitude(
                    t, state, attitude)
            w1, w2, w3, w4 = rotor_speeds
            w_max = self.model.max_rotor_speed
            speeds = (w1 / w_max, w2 / w_max, w3 / w_max, w4 / w_max)
            signals = controller_signals + self.estimator.signals()
        self.state, self.time = state, t
        armed = commander.armed
        self._unsettled = (speeds, armed, time_usec)
        self.steps += 1
        # ActuatorCommand(time_usec, fractions, armed) (lockstep: its default, True) and
        # StepResult(command, signals), built as the tuples they are (a named tuple's __new__
        # costs as much again)
        controls = self.model.command_of(speeds)
        if self.faults.motor_failed:
            controls = self.faults.actuated(controls)
        command = tuple.__new__(ActuatorCommand, (time_usec, controls, armed, True))
        return tuple.__new__(StepResult, (command, signals))

    def quiet_ticks(self, interval_usec: int) -> QuietTicks | None:
        """The conditions under which the coming ticks, ``interval_usec`` apart, are quiet: the
        commander's (:meth:`Commander.quiet_ticks`), bounded by the next failure due, with no
        calibration to apply, a healthy estimate and the period learned (no shorter interval
        to learn). A quiet tick is the estimator, the controller and the battery alone: the
        compiled segments of the in-process loop (:mod:`sitl.segments`) fly such ticks. None:
        the next tick needs this code."""
        if (self._board is not None or self._gyro_offset is not None
                or not self.estimator.status.healthy or self._period_usec > interval_usec
                or self._unsettled is not None):
            return None
        quiet = self.commander.quiet_ticks()
        if quiet is None or self.faults.due_usec < 0:
            return None
        return quiet._replace(until_t=min(quiet.until_t, self.faults.due_usec * 1e-6))

    @property
    def last_step_usec(self) -> int:
        """The time of the last tick settled [us] (-1: none yet): the battery's last drain."""
        return self._last_step_usec

    def resume(self, time_usec: int, state: VehicleEstimate, ticks: int, rotor_fraction: float,
               consumed_mah: float, gps: GpsSample | None) -> None:
        """Take up the flight after a compiled segment (:mod:`sitl.segments`) flew ``ticks``
        quiet ticks, the last at ``time_usec`` on ``state``, each settled (the last one's
        throttle ``rotor_fraction``, the battery drained to ``consumed_mah``), the last GPS fix
        among their frames ``gps`` (None: none came). The setpoint layer's time and estimate
        are the last tick's, as its update leaves them. :attr:`imu` stays the last sample the
        stack itself took (the ground-station face reads it, and there is none in one process;
        the next tick the loop flies takes its sample again)."""
        if gps is not None:
            self.gps = gps
        t = time_usec * 1e-6
        self.state, self.time = state, t
        self.steps += ticks
        self.rotor_fraction = rotor_fraction
        self.battery.consumed_mah = consumed_mah
        self._last_step_usec = self._last_frame_usec = time_usec
        self.commander.setpoints.update(t, state)

    def inject(self, fault: Fault) -> None:
        """Put a failure in force from the next step (a checked MAV_CMD_INJECT_FAILURE or a
        scheduled one), said as an event."""
        self.faults.inject(fault)
        self.commander.events.warning(f"Failure injected: {fault.describe()}")

    def _failed(self, frame: SensorFrame) -> SensorFrame:
        """The frame as the failed sensors deliver it, after the scheduled failures due by
        now are put in force (:mod:`autopilot.failure_injection`)."""
        faults = self.faults
        if faults.schedule:
            for fault in faults.run_schedule(frame.imu.time_usec):
                self.commander.events.warning(f"Failure injected: {fault.describe()}")
        if not faults.sensors_failed:
            return frame
        if faults.gps == OFF:
            self.gps = None  # no receiver: no fix reported (GPS_RAW_INT stops, as in PX4)
        return faults.sensed(frame)

    def _learn_period(self, interval_usec: int) -> None:
        """A shorter frame interval than any before: the nominal period, for the controller."""
        self._period_usec = interval_usec
        self.period = self.controller.period = interval_usec * 1e-6

    def settle(self) -> None:
        """The rest of the tick :meth:`answer` flew, which no command waits for: the throttle
        (telemetry) and the battery's drain over the step, before the next tick reads them."""
        if self._unsettled is None:
            return
        speeds, armed, time_usec = self._unsettled
        self._unsettled = None
        w1, w2, w3, w4 = speeds  # summed in this order (sum() compensates from Python 3.12)
        self.rotor_fraction = rotor_fraction = (w1 + w2 + w3 + w4) / 4
        if self._last_step_usec >= 0:
            power = rotor_power(rotor_fraction, armed)
            self.battery.update(power, (time_usec - self._last_step_usec) * 1e-6)
        self._last_step_usec = time_usec

    def prepare(self, time_usec: int) -> None:
        """Between two steps, work for the step at ``time_usec`` that needs no sensor data (the
        setpoint of a trajectory file, :meth:`FlightModeManager.prepare`); the step is the same
        with or without it, only sooner. The autopilot process calls it once it has answered a
        step, while the plant integrates the next."""
        self.commander.setpoints.prepare(time_usec * 1e-6)

    def _no_estimate(self, time_usec: int) -> StepResult:
        """No state to fly on: answer with the rotors stopped, and say why (once per reason)."""
        reason = self.estimator.status.reason or "no estimate"
        if reason != self._said:
            self._said = reason
            message = f"{self.estimator.name} estimator: {reason}: rotors stopped"
            print(f"autopilot: {message}", file=sys.stderr, flush=True)
            self.commander.events.warning(message)
        self.rotor_fraction = 0.0
        command = ActuatorCommand(time_usec, (0.0, 0.0, 0.0, 0.0), armed=self.commander.armed)
        return StepResult(command, None)

    def warm_up(self) -> None:
        """The slow work of a first tick, done now: each part's ``warm_up()`` (compiling or
        loading kernels; a part without one has none). The autopilot process calls it once
        its first HEARTBEAT is out, so the plant hears it before it spends seconds here."""
        for part in (self.controller, self.estimator, self.trajectory):
            warm = getattr(part, "warm_up", None)
            if warm is not None:
                warm()

    def estimator_check(self) -> str | None:
        """Pre-arm: the estimate must be healthy."""
        status = self.estimator.status
        return None if status.healthy else f"estimator not healthy: {status.reason}"

    def _check_failsafe(self) -> None:
        """An unhealthy estimate in the air: land (once per flight), as PX4 does when its
        position estimate is lost."""
        commander, status = self.commander, self.estimator.status
        if not commander.armed:
            self.failsafe = None
            return
        if status.healthy or commander.landed or self.failsafe is not None:
            return
        self.failsafe = status.reason or "estimator not healthy"
        commander.events.report(Severity.CRITICAL,
                                f"Estimator failsafe ({self.failsafe}): landing")
        commander.land()

    def configure(self, gains: object, settings: FlightSettings, *,
                  composite: bool | None = None) -> None:
        """New gains or flight settings (a parameter change), from the next step on: the gains
        through the controller's ``set_gains`` (``composite``: the HSMO gains' CTRL_COMPOSITE
        switch, :func:`autopilot.control.registry.apply_gains`), the controller's tilt limit
        the settings' MPC_TILTMAX_AIR. The controller is never replaced."""
        apply_gains(self.controller, gains, composite)
        self.controller.tilt_max = settings.tilt_max
        self.controller.period = self.period
        self.commander.settings = settings
        self._gyro_offset = _gyro_offset_flu(settings)
        self._board = _board_rotation(settings)


def _gyro_offset_flu(settings: FlightSettings) -> tuple[float, float, float] | None:
    """CAL_GYRO0_*OFF (body FRD, as PX4 stores them) in this stack's body FLU; None when all
    are 0, so an uncalibrated vehicle's samples pass untouched."""
    x, y, z = settings.gyro_offset
    return None if x == y == z == 0.0 else flip((x, y, z))  # FRD -> FLU (frames.py)


def _calibrated(frame: SensorFrame, offset: tuple[float, float, float]) -> SensorFrame:
    """The frame with the gyro offsets subtracted from its IMU sample's rates (PX4's
    sensors module applies CAL_GYRO0_*OFF before the estimator sees a sample)."""
    imu = frame.imu
    p, q, r = imu.angular_rate
    rate = (p - offset[0], q - offset[1], r - offset[2])
    return frame._replace(imu=imu._replace(angular_rate=rate))


def _board_rotation(settings: FlightSettings) -> Quaternion | None:
    """SENS_BOARD_X_OFF / _Y_OFF (the IMU's roll and pitch in the body, FRD degrees, as PX4
    stores them) as the rotation IMU -> body in this stack's FLU; None when both are 0, so an
    uncalibrated vehicle's samples pass untouched."""
    x, y = settings.board_offset
    if x == y == 0.0:
        return None
    roll, pitch, _ = flip_euler(math.radians(x), math.radians(y), 0.0)  # FRD -> FLU
    return quaternion_from_euler(roll, pitch, 0.0)


def _levelled(frame: SensorFrame, board: Quaternion) -> SensorFrame:
    """The frame with its IMU sample's rates and specific force turned from the IMU's axes
    into the body's (PX4's sensors module applies SENS_BOARD_*_OFF so, before the estimator and
    the gyro offsets). The gyro offsets are then body-frame offsets (PX4's are the sensor's;
    the same while the board offsets are 0)."""
    imu = frame.imu
    return frame._replace(imu=imu._replace(angular_rate=rotate(board, imu.angular_rate),
                                           specific_force=rotate(board, imu.specific_force)))
