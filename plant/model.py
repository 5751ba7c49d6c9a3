"""The plant model: the true vehicle, its rotors, the disturbances and the sensors, advanced one
physics step at a time (DESIGN.md, "The plant").

``QuadrotorPlant`` is what :func:`sitl.simulate.simulate` steps: ``sense(k)`` measures step k,
``apply(command)`` sets the rotors from the autopilot's answer, ``advance()`` integrates to step
k + 1. It knows nothing about MAVLink, sockets or the wall clock.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

from plant.disturbances import Disturbance
from plant.rigid_body import RigidBody, RigidBodyState, Wrench
from plant.sensors import Gps, Imu, Mocap, SensorProfile
from plant.wind import Wind
from sitl.common.airframe import VehicleParams, rotor_wrench
from sitl.common.frames import Home, euler_from_quaternion
from sitl.common.samples import ActuatorCommand, SensorFrame, TruthSample

PLANT_COLUMNS = tuple(
    "t x y z vx vy vz phi theta psi p q r w1 w2 w3 w4 U_L tau_x tau_y tau_z "
    "Fdx Fdy Fdz tau_dx tau_dy tau_dz".split()
)
WIND_COLUMNS = ("wind_x", "wind_y", "wind_z")  # logged only when the scenario has wind
Rotors = tuple[float, float, float, float]
STOPPED: Rotors = (0.0, 0.0, 0.0, 0.0)


class PlantModel(Protocol):
    """What the simulation loop needs from a plant. Example: the loop, one step::

        frame = plant.sense(k)            # the sensors at t = k * dt
        command = autopilot.exchange(frame)
        plant.apply(command)              # rotors for the coming step
        log.append(plant.log_row())       # the truth at t (optional)
        plant.advance()                   # integrate to t + dt
    """

    dt_usec: int  # physics period
    log_columns: tuple[str, ...]

    def sense(self, k: int) -> SensorFrame: ...

    def hold(self, k: int) -> None: ...

    def apply(self, command: ActuatorCommand) -> None: ...

    def advance(self) -> None: ...

    def log_row(self) -> tuple[float, ...]: ...


class QuadrotorPlant:
    """The Zhao et al. (2020) quadrotor: rigid body (Eq. 2, 4), rotors (Eq. 1) with an optional
    first-order motor lag and command delay, disturbances, wind, sensors, a ground."""

    def __init__(self, vehicle: VehicleParams, initial: RigidBodyState, disturbance: Disturbance,
                 home: Home, physics_rate_hz: float, sensors: SensorProfile | None = None,
                 seed: int = 0, wind: Wind | None = None, send_truth: bool = True) -> None:
        self.vehicle = vehicle
        self.body = RigidBody(vehicle, initial)
        self.disturbance = disturbance
        self.wind = wind
        self.home = home
        self.sensors = sensors or SensorProfile()
        self.seed = seed
        self.send_truth = send_truth
        self.dt_usec = int(round(1e6 / physics_rate_hz))
        profile = self.sensors
        self.imu = Imu(profile, home, vehicle.gravity, physics_rate_hz, seed)
        self.gps = Gps(profile.gps, home, physics_rate_hz, self.dt_usec, seed)
        self.mocap = Mocap(profile.mocap, physics_rate_hz, seed) if profile.mocap.enabled \
            else None
        self.log_columns = PLANT_COLUMNS + (WIND_COLUMNS if wind is not None else ())
        self.omega: Rotors = STOPPED  # rotor speeds at the last sensed step [rad/s]
        self.rejected_commands = 0
        self._omega_command: Rotors = STOPPED  # what the rotors are driven towards
        self._delayed: deque[ActuatorCommand] = deque()
        self._t_usec = 0
        self._acceleration = (0.0, 0.0, 0.0)
        self._wrenches: tuple[Wrench, Wrench, Wrench] | None = None
        self._omega_at: tuple[Rotors, Rotors, Rotors] = (STOPPED, STOPPED, STOPPED)

    @property
    def time_usec(self) -> int:
        return self._t_usec

    def hold(self, k: int) -> None:
        """Step k without measuring: a physics step between two sensor steps (DESIGN.md, "The
        loop"); the rotors keep the last command."""
        self._t_usec = k * self.dt_usec

    def sense(self, k: int) -> SensorFrame:
        """The sensors at step k (t = k dt): the IMU sample always, a GPS fix or a mocap pose
        when one arrives, and the truth unless the plant is told not to send it."""
        self._t_usec = t_usec = k * self.dt_usec
        s = self.body.state
        truth = TruthSample(t_usec, s.position, s.velocity, s.attitude, s.angular_rate,
                            self._acceleration) if self.send_truth else None
        gps = self.gps.step(k, t_usec, s)
        mocap = self.mocap.step(k, t_usec, s) if self.mocap is not None else None
        return SensorFrame(self.imu.measure(k, t_usec, s, self._acceleration), gps, truth,
                           mocap)

    def apply(self, command: ActuatorCommand) -> None:
        """Drive the rotors by the command ``command_delay_steps`` steps old (none yet: stopped):
        a fraction of omega_max, limited to [0, omega_max]; zero when disarmed; a non-finite
        command is rejected and the last one held. The rotor speeds and the wrench over the
        coming step are evaluated here, once (logging and RK4 share them)."""
        delayed = self._delayed
        delayed.append(command)
        if len(delayed) > self.vehicle.command_delay_steps:
            self._drive(delayed.popleft())
        self._omega_at = self._rotor_speeds(self.dt_usec * 1e-6)
        self.omega = self._omega_at[0]
        self._wrenches = self._wrenches_from(self._t_usec)

    def _drive(self, command: ActuatorCommand) -> None:
        if not command.armed:
            self._omega_command = STOPPED
        elif not all(math.isfinite(f) for f in command.rotor_fractions):
            self.rejected_commands += 1
        else:
            w_max = self.vehicle.max_rotor_speed
            self._omega_command = tuple(  # type: ignore[assignment]
                min(max(f, 0.0), 1.0) * w_max for f in command.rotor_fractions)

    def _rotor_speeds(self, dt: float) -> tuple[Rotors, Rotors, Rotors]:
        """Rotor speeds at t, t + dt/2 and t + dt (the RK4 nodes). A first-order motor,
        d omega/dt = (omega_cmd - omega) / T, solved exactly over the step (the command is held),
        so RK4 sees the rotor speeds the motor really has at each node. The lag acts on rotor
        speed, as in PX4's Gazebo motor model (gazebo_motor_model: a first-order filter on the
        rotor velocity): the motor and propeller inertia resist changes of speed, and lift
        follows as k_L omega^2 (Eq. 1). T = 0 (the paper's rotors) is the command itself."""
        command, tc = self._omega_command, self.vehicle.motor_time_constant
        if tc == 0.0:
            return (command, command, command)
        now = self.omega
        half, full = math.exp(-dt / (2 * tc)), math.exp(-dt / tc)
        return (now,
                tuple(c + (w - c) * half for c, w in zip(command, now, strict=True)),  # type: ignore
                tuple(c + (w - c) * full for c, w in zip(command, now, strict=True)))  # type: ignore

    def advance(self) -> None:
        """Integrate from the last sensed step to the next one (RK4, rotor commands held)."""
        wrenches = self._wrenches or self._wrenches_from(self._t_usec)
        body, dt = self.body, self.dt_usec * 1e-6
        flying, before = not body.on_ground, body.state.velocity
        body.step(dt, wrenches)
        if flying and body.on_ground:  # touched down: the step's mean acceleration, so the
            after = body.state.velocity  # accelerometer sees the impact the ground stopped
            self._acceleration = tuple((b - a) / dt for a, b in zip(before, after,  # type: ignore
                                                                     strict=True))
        else:
            self._acceleration = body.acceleration(wrenches[2])
        self.omega = self._omega_at[2]
        if self.wind is not None:
            self.wind.advance()
        self._wrenches = None

    def log_row(self) -> tuple[float, ...]:
        """The truth at the last sensed step, with the rotors and wrench applied over it."""
        s = self.body.state
        w = (self._wrenches or self._wrenches_from(self._t_usec))[0]
        wind = w.wind if self.wind is not None else ()
        return (
            self._t_usec * 1e-6, *s.position, *s.velocity, *euler_from_quaternion(s.attitude),
            *s.angular_rate, *self.omega, w.lift, *w.torque, *w.disturbance_force,
            *w.disturbance_torque, *wind,
        )

    def _wrench(self, t: float, omega: Rotors) -> Wrench:
        lift, tx, ty, tz = rotor_wrench(self.vehicle, omega)
        force, torque = self.disturbance.evaluate(t)
        if self.wind is None:
            return Wrench(lift, (tx, ty, tz), force, torque)
        return Wrench(lift, (tx, ty, tz), force, torque, self.wind.velocity(t))

    def _wrenches_from(self, t_usec: int) -> tuple[Wrench, Wrench, Wrench]:
        """The wrench over the coming step for RK4, at t, t + dt/2, t + dt."""
        dt = self.dt_usec * 1e-6
        t = t_usec * 1e-6
        w0, wh, w1 = self._omega_at
        return (self._wrench(t, w0), self._wrench(t + dt / 2, wh), self._wrench(t + dt, w1))
