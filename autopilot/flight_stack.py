"""The flight stack: one autopilot step with no sockets (DESIGN.md, "The flight stack").

``FlightStack.step(frame)`` takes one physics step's typed sensor samples and returns the
actuator command and the controller's named signals. Inside: the estimator turns the samples
into a state, the commander advances modes and picks the setpoint, the controller computes rotor
speeds (or the stack idles the rotors on the ground), and the battery is drained. The autopilot
process (:mod:`autopilot.runner`) is MAVLink transport around this object; the in-process loop
(:func:`sitl.simulate.simulate`) calls it directly. Both fly the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.battery import Battery, rotor_power
from autopilot.commander.commander import Commander
from autopilot.control.interface import Controller
from autopilot.control.registry import ControllerKind, retarget
from autopilot.estimation.interface import Estimator, VehicleEstimate
from autopilot.settings import FlightSettings
from sitl.common.airframe import VehicleParams
from sitl.common.samples import ActuatorCommand, GpsSample, SensorFrame

IDLE_FRACTION = 0.1  # armed on the ground: rotors spin slowly (lift far below weight)


@dataclass(frozen=True)
class StepResult:
    command: ActuatorCommand
    signals: tuple[float, ...] | None  # the controller's signals; None while idling (not logged)


class FlightStack:
    """Estimator -> commander -> controller -> actuator command, for one vehicle model."""

    def __init__(self, model: VehicleParams, controller: Controller, estimator: Estimator,
                 commander: Commander, battery: Battery | None = None) -> None:
        self.model = model
        self.controller = controller
        controller.tilt_max = commander.settings.tilt_max  # the envelope's, for every controller
        self.estimator = estimator
        self.commander = commander
        self.battery = battery or Battery()
        self.state: VehicleEstimate | None = None
        self.gps: GpsSample | None = None  # the last fix, for telemetry
        self.time = 0.0  # s of simulated time at the last step
        self.rotor_fraction = 0.0  # mean rotor command / omega_max (throttle)
        self.steps = 0
        self._last_step_usec = -1

    @property
    def log_columns(self) -> tuple[str, ...]:
        """Columns of the per-step log: time, then the controller's signals."""
        return ("t", *self.controller.signal_names)

    def step(self, frame: SensorFrame) -> StepResult | None:
        """One control tick at the frame's time; None if the estimator has no state for it."""
        if frame.gps is not None:
            self.gps = frame.gps
        state = self.estimator.update(frame)
        if state is None:
            return None
        time_usec = frame.time_usec
        t = time_usec * 1e-6
        commander = self.commander
        commander.update(t, state)
        signals = None
        if commander.idle:  # disarmed, or armed on the ground with nowhere to go
            self.controller.reset()
            fractions = (IDLE_FRACTION if commander.armed else 0.0,) * 4
        else:
            out = self.controller.update(t, state, commander.setpoint())
            w_max = self.model.max_rotor_speed
            fractions = tuple(w / w_max for w in out.rotor_speeds)  # type: ignore[assignment]
            signals = out.signals
        self.state, self.time = state, t
        self.rotor_fraction = sum(fractions) / 4
        if self._last_step_usec >= 0:
            power = rotor_power(self.rotor_fraction, commander.armed)
            self.battery.update(power, (time_usec - self._last_step_usec) * 1e-6)
        self._last_step_usec = time_usec
        self.steps += 1
        command = ActuatorCommand(time_usec, fractions, armed=commander.armed)  # type: ignore
        return StepResult(command, signals)

    def configure(self, gains: object, settings: FlightSettings, kind: ControllerKind) -> None:
        """New gains, flight settings or controller kind (a parameter change): they take
        effect on the next step (the controller's tilt limit is the settings' MPC_TILTMAX_AIR)."""
        self.controller = retarget(self.controller, kind, self.model, gains)
        self.controller.tilt_max = settings.tilt_max
        self.commander.settings = settings
