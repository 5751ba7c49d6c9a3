"""The plant model: the true vehicle, its rotors, the disturbances and the sensors, advanced one
physics step at a time (DESIGN.md, "The plant").

``QuadrotorPlant`` is what :func:`sitl.simulate.simulate` steps: ``sense(k)`` measures step k,
``apply(command)`` sets the rotors from the autopilot's answer, ``advance()`` integrates to step
k + 1. It knows nothing about MAVLink, sockets or the wall clock.
"""

from __future__ import annotations

import math
from typing import Protocol

from plant.disturbances import Disturbance
from plant.rigid_body import RigidBody, RigidBodyState, Wrench
from plant.sensors import IdealGps, IdealImu
from sitl.common.airframe import VehicleParams, rotor_wrench
from sitl.common.frames import Home, euler_from_quaternion
from sitl.common.samples import ActuatorCommand, SensorFrame, TruthSample

PLANT_COLUMNS = tuple(
    "t x y z vx vy vz phi theta psi p q r w1 w2 w3 w4 U_L tau_x tau_y tau_z "
    "Fdx Fdy Fdz tau_dx tau_dy tau_dz".split()
)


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

    def apply(self, command: ActuatorCommand) -> None: ...

    def advance(self) -> None: ...

    def log_row(self) -> tuple[float, ...]: ...


class QuadrotorPlant:
    """The Zhao et al. (2020) quadrotor: rigid body (Eq. 2, 4), rotors (Eq. 1), disturbances,
    ideal sensors, a ground."""

    log_columns = PLANT_COLUMNS

    def __init__(self, vehicle: VehicleParams, initial: RigidBodyState, disturbance: Disturbance,
                 home: Home, physics_rate_hz: float, gps_rate_hz: float = 10.0,
                 send_truth: bool = True) -> None:
        self.vehicle = vehicle
        self.body = RigidBody(vehicle, initial)
        self.disturbance = disturbance
        self.home = home
        self.imu = IdealImu(home, vehicle.gravity)
        self.gps = IdealGps(home, gps_rate_hz)
        self.send_truth = send_truth
        self.dt_usec = int(round(1e6 / physics_rate_hz))
        self.gps_every = max(1, int(round(physics_rate_hz / gps_rate_hz)))
        self.omega = (0.0, 0.0, 0.0, 0.0)
        self.rejected_commands = 0
        self._t_usec = 0
        self._acceleration = (0.0, 0.0, 0.0)
        self._wrenches: tuple[Wrench, Wrench, Wrench] | None = None

    @property
    def time_usec(self) -> int:
        return self._t_usec

    def sense(self, k: int) -> SensorFrame:
        """The sensors at step k (t = k dt): IMU always, GPS when a fix is due, and the truth."""
        self._t_usec = t_usec = k * self.dt_usec
        s = self.body.state
        truth = TruthSample(t_usec, s.position, s.velocity, s.attitude, s.angular_rate,
                            self._acceleration) if self.send_truth else None
        gps = self.gps.measure(t_usec, s) if k % self.gps_every == 0 else None
        return SensorFrame(self.imu.measure(t_usec, s, self._acceleration), gps, truth)

    def apply(self, command: ActuatorCommand) -> None:
        """Rotor speeds from the command: fraction of omega_max, limited to [0, omega_max];
        zero when disarmed; a non-finite command is rejected and the last one held. The wrench
        over the coming step is evaluated here, once (logging and RK4 share it)."""
        if not command.armed:
            self.omega = (0.0, 0.0, 0.0, 0.0)
        elif not all(math.isfinite(f) for f in command.rotor_fractions):
            self.rejected_commands += 1
        else:
            w_max = self.vehicle.max_rotor_speed
            self.omega = tuple(  # type: ignore[assignment]
                min(max(f, 0.0), 1.0) * w_max for f in command.rotor_fractions)
        self._wrenches = self._wrenches_from(self._t_usec)

    def advance(self) -> None:
        """Integrate from the last sensed step to the next one (RK4, rotor commands held)."""
        wrenches = self._wrenches or self._wrenches_from(self._t_usec)
        self.body.step(self.dt_usec * 1e-6, wrenches)
        self._acceleration = self.body.acceleration(wrenches[2])
        self._wrenches = None

    def log_row(self) -> tuple[float, ...]:
        """The truth at the last sensed step, with the rotors and wrench applied over it."""
        s = self.body.state
        w = (self._wrenches or self._wrenches_from(self._t_usec))[0]
        return (
            self._t_usec * 1e-6, *s.position, *s.velocity, *euler_from_quaternion(s.attitude),
            *s.angular_rate, *self.omega, w.lift, *w.torque, *w.disturbance_force,
            *w.disturbance_torque,
        )

    def _wrench(self, t: float) -> Wrench:
        lift, tx, ty, tz = rotor_wrench(self.vehicle, self.omega)
        force, torque = self.disturbance.evaluate(t)
        return Wrench(lift, (tx, ty, tz), force, torque)

    def _wrenches_from(self, t_usec: int) -> tuple[Wrench, Wrench, Wrench]:
        """The wrench over the coming step for RK4, at t, t + dt/2, t + dt."""
        dt = self.dt_usec * 1e-6
        t = t_usec * 1e-6
        return (self._wrench(t), self._wrench(t + dt / 2), self._wrench(t + dt))
