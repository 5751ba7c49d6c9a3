"""The plant model: the true vehicle, its rotors, the disturbances and the sensors, advanced one
physics step at a time (DESIGN.md, "The plant").

``QuadrotorPlant`` is what :func:`sitl.simulate.simulate` steps: ``sense(k)`` measures step k,
``apply(command)`` sets the rotors from the autopilot's answer, ``advance()`` integrates to step
k + 1. It knows nothing about MAVLink, sockets or the wall clock.
"""

from __future__ import annotations

import math
from collections import deque
from math import isfinite
from typing import Any, Protocol

import numpy as np

from plant.disturbances import Disturbance, disturbance_at
from plant.rigid_body import Body, RigidBody, RigidBodyState, State, Wrench, derivative, rk4_step
from plant.sensors import Gps, Imu, Mocap, imu_truth
from plant.wind import Wind
from sitl_common.airframe import THRUST_FRACTION, VehicleParams, commanded_speeds, wrench_kernel
from sitl_common.frames import Home
from sitl_common.jit import CompiledStep, kernel, new_record
from sitl_common.quaternions import Vector3, euler_kernel
from sitl_common.samples import ActuatorCommand, GpsSample, SensorFrame, TruthSample
from sitl_common.sensor_profile import SensorProfile

PLANT_COLUMNS = tuple(
    "t x y z vx vy vz phi theta psi p q r w1 w2 w3 w4 U_L tau_x tau_y tau_z "
    "Fdx Fdy Fdz tau_dx tau_dy tau_dz".split()
)
WIND_COLUMNS = ("wind_x", "wind_y", "wind_z")  # logged only when the scenario has wind
# A touchdown is a crash faster than this (twice MPC_Z_VEL_MAX_DN's 1.5 m/s descent limit;
# PX4's landings touch at MPC_LAND_SPEED, 0.7 m/s) or tilted more than this (a landing is level
# within a few degrees; on its arms or back the vehicle has not landed).
CRASH_SPEED = 3.0  # m/s
CRASH_TILT_DEG = 45.0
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

    def warm_up(self) -> None: ...


# Disturbance force and torque and the wind at one instant: 9 floats (F_d, tau_d, wind).
External = tuple[float, ...]


@kernel
def motor_speeds(command: Rotors, now: Rotors, dt: float,
                 time_constant: float) -> tuple[Rotors, Rotors, Rotors]:
    """Rotor speeds at t, t + dt/2 and t + dt (the RK4 nodes). A first-order motor,
    d omega/dt = (omega_cmd - omega) / T, solved exactly over the step (the command is held),
    so RK4 sees the rotor speeds the motor really has at each node. The lag acts on rotor
    speed, as in PX4's Gazebo motor model (gazebo_motor_model: a first-order filter on the
    rotor velocity): the motor and propeller inertia resist changes of speed, and lift
    follows as k_L omega^2 (Eq. 1). T = 0 (the paper's rotors) is the command itself."""
    if time_constant == 0.0:
        return (command, command, command)
    half, full = math.exp(-dt / (2 * time_constant)), math.exp(-dt / time_constant)
    c1, c2, c3, c4 = command
    n1, n2, n3, n4 = now
    return (now,
            (c1 + (n1 - c1) * half, c2 + (n2 - c2) * half, c3 + (n3 - c3) * half,
             c4 + (n4 - c4) * half),
            (c1 + (n1 - c1) * full, c2 + (n2 - c2) * full, c3 + (n3 - c3) * full,
             c4 + (n4 - c4) * full))


@kernel
def _wrench_at(omega: Rotors, rotors: tuple[Any, ...], e: External) -> Wrench:
    lift, tx, ty, tz = wrench_kernel(omega[0], omega[1], omega[2], omega[3], rotors)
    return (lift, tx, ty, tz, e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8])


# The wind's velocity at t, t + dt/2 and t + dt (the RK4 nodes; STILL without wind).
Winds = tuple[Vector3, Vector3, Vector3]
STILL: Winds = ((0.0, 0.0, 0.0),) * 3


@kernel
def externals(t_usec: int, dt: float, terms: Any, summed: bool,
              winds: Winds) -> tuple[External, External, External]:
    """The disturbance (:func:`plant.disturbances.disturbance_at`, its compiled form) and the
    wind over the step from t = t_usec 1e-6, at t, t + dt/2 and t + dt (the RK4 nodes)."""
    t = t_usec * 1e-6
    return (_external(disturbance_at(t, terms, summed), winds[0]),
            _external(disturbance_at(t + dt / 2, terms, summed), winds[1]),
            _external(disturbance_at(t + dt, terms, summed), winds[2]))


@kernel
def _external(d: tuple[float, ...], wind: Vector3) -> External:
    return (d[0], d[1], d[2], d[3], d[4], d[5], wind[0], wind[1], wind[2])


# The physics step's constants, one named record (sitl_common.jit.new_record): the vehicle's
# numbers as the kernels take them (plant.rigid_body.body_model, VehicleParams.rotor_model) and
# the motor's time constant. Passed as one pointer, not rebuilt from tuples at every call.
CONSTANTS = np.dtype([
    ("body", np.float64, 6),  # m, k_t, g, J_x, J_y, J_z (Body)
    ("k_lift", np.float64), ("arm_lift", np.float64), ("yaw_drag", np.float64),  # Eq. 1
    ("geometry", np.float64, 12),  # VehicleParams.geometry
    ("time_constant", np.float64),  # the motor's [s] (0: the command itself)
], align=True)


def physics_constants(vehicle: VehicleParams, body: Body) -> Any:
    """The :data:`CONSTANTS` record of a vehicle (``body``: its :func:`body_model`)."""
    constants = new_record(CONSTANTS)
    c = constants[0]
    c.body = [float(x) for x in body]
    k_lift, arm_lift, yaw_drag, geometry = vehicle.rotor_model
    c.k_lift, c.arm_lift, c.yaw_drag = float(k_lift), float(arm_lift), float(yaw_drag)
    c.geometry = [float(x) for x in geometry]
    c.time_constant = float(vehicle.motor_time_constant)
    return constants


@kernel
def _unpacked(constants: Any) -> tuple[Body, tuple[Any, ...], float]:
    """The :data:`CONSTANTS` record as the tuples the kernels take: (body, rotors, the motor's
    time constant)."""
    c = constants[0]
    b, g = c.body, c.geometry
    return ((b[0], b[1], b[2], b[3], b[4], b[5]),
            (c.k_lift, c.arm_lift, c.yaw_drag, (g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7],
                                                g[8], g[9], g[10], g[11])),
            c.time_constant)


# What the physics step returns: the state at t + dt, the world acceleration there, the rotor
# speeds there, and what an exact accelerometer and magnetometer measure there (body frame).
StepResult = tuple[State, Vector3, Rotors, Vector3, Vector3]


@kernel
def flight_step(s: State, t_usec: int, dt: float, constants: Any, command: Rotors, now: Rotors,
                terms: Any, summed: bool, winds: Winds) -> StepResult:
    """One physics step in the air from t = t_usec 1e-6: the motors (:func:`motor_speeds`), the
    disturbance and wind (:func:`externals`) and Eq. 1 at the RK4 nodes, RK4 (Eq. 2, 4) ->
    (the state at t + dt, the acceleration there under the wrench at t + dt, the rotor speeds
    at t + dt, and the IMU's truth there, :func:`plant.sensors.imu_truth`). ``constants``: the
    vehicle's :data:`CONSTANTS` record."""
    body, rotors, time_constant = _unpacked(constants)
    e0, eh, e1 = externals(t_usec, dt, terms, summed, winds)
    o0, oh, o1 = motor_speeds(command, now, dt, time_constant)
    w1 = _wrench_at(o1, rotors, e1)
    s1 = rk4_step(s, dt, body, _wrench_at(o0, rotors, e0), _wrench_at(oh, rotors, eh), w1)
    d = derivative(s1, body, w1)
    acceleration = (d[3], d[4], d[5])
    specific_force, field = imu_truth(s1, acceleration, body[2])
    return s1, acceleration, o1, specific_force, field


@kernel
def log_row_kernel(s: State, t: float, omega: Rotors, rotors: tuple[Any, ...], terms: Any,
                   summed: bool) -> tuple[float, ...]:
    """:meth:`QuadrotorPlant.log_row` without the wind: the state (attitude as Euler angles),
    the rotor speeds, Eq. 1's lift and torques and the disturbance at t (PLANT_COLUMNS)."""
    lift, tx, ty, tz = wrench_kernel(omega[0], omega[1], omega[2], omega[3], rotors)
    roll, pitch, yaw = euler_kernel((s[6], s[7], s[8], s[9]))
    d = disturbance_at(t, terms, summed)
    return (t, s[0], s[1], s[2], s[3], s[4], s[5], roll, pitch, yaw, s[10], s[11], s[12],
            omega[0], omega[1], omega[2], omega[3], lift, tx, ty, tz, d[0], d[1], d[2], d[3],
            d[4], d[5])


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
        self._dt = self.dt_usec * 1e-6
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
        self._acceleration: Vector3 = (0.0, 0.0, 0.0)
        # the wind over the coming step, at t, t + dt/2, t + dt (apply; None: not yet)
        self._winds: Winds | None = STILL if wind is None else None
        # (state, specific force, field): the IMU's truth in that state, from the physics step
        self._imu_truth: tuple[State, Vector3, Vector3] | None = None
        # Per-step constants: the disturbance's compiled form, the compiled steps.
        self._terms, self._summed = disturbance.terms, disturbance.summed
        self._flight_step = CompiledStep(flight_step)
        self._constants = physics_constants(vehicle, self.body.body)
        self._log_row = CompiledStep(log_row_kernel)
        self._delay = vehicle.command_delay_steps
        self._instant_motors = vehicle.motor_time_constant == 0.0
        self._thrust_command = vehicle.command == THRUST_FRACTION
        self._commanded_speeds = CompiledStep(commanded_speeds)
        self._omega_max = vehicle.max_rotor_speed
        self.crash: tuple[float, str] | None = None  # (t, what): the first crash (crashed())

    def warm_up(self) -> None:
        """Call each physics kernel once, results discarded, so that compiling or loading it
        (sitl_common/jit.py) happens before the loop's first step (in free-run the plant's clock
        is running by then); the loop calls it. Building a plant only to check a scenario's
        files (``sitl fly`` does) costs no compile."""
        v, s, dt = self.vehicle, self.body.s, self._dt
        terms, summed = self._terms, self._summed
        e = externals(0, dt, terms, summed, STILL)[0]
        o0, _, _ = motor_speeds(STOPPED, STOPPED, dt, v.motor_time_constant)
        w = _wrench_at(o0, v.rotor_model, e)
        rk4_step(s, dt, self.body.body, w, w, w)
        derivative(s, self.body.body, w)
        self._flight_step.warm_up(s, 0, dt, self._constants, STOPPED, STOPPED, terms, summed,
                                  STILL)
        self._log_row.warm_up(s, 0.0, STOPPED, v.rotor_model, terms, summed)
        self._commanded_speeds.warm_up(STOPPED, self._omega_max, self._thrust_command)
        imu_truth(s, self._acceleration, v.gravity)
        wrench_kernel(*STOPPED, v.rotor_model)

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
        s = self.body.s
        x, y, z, vx, vy, vz, qw, qx, qy, qz, p, q, r = s
        position, velocity, attitude, rate = (x, y, z), (vx, vy, vz), (qw, qx, qy, qz), (p, q, r)
        acceleration = self._acceleration
        # the samples built by tuple.__new__: a named tuple's own __new__ costs as much again
        truth = tuple.__new__(TruthSample, (t_usec, position, velocity, attitude, rate,
                                            acceleration)) if self.send_truth else None
        gps = self.gps.fix(k, t_usec, position, velocity)
        mocap = self.mocap.pose(k, t_usec, position, attitude) if self.mocap is not None \
            else None
        known = self._imu_truth  # from the physics step that made this state, if one did
        if known is not None and known[0] is s:
            specific_force, field = known[1], known[2]
        else:  # the first step, on the ground, a touchdown
            specific_force, field = imu_truth(s, acceleration, self.vehicle.gravity)
        imu = self.imu.sample(k, t_usec, specific_force, rate, field, z)
        return tuple.__new__(SensorFrame, (imu, gps, truth, mocap))

    def quiet(self) -> bool:
        """Whether the coming steps need no Python on the plant's side: in the air, no crash
        yet, no wind, no command delay, no mocap, exact IMU samples (the truth of the step
        alone), the truth sent. The compiled segments of the in-process loop
        (:mod:`sitl.segments`) fly such steps; the GPS receiver is asked afterwards for the
        steps they flew (:meth:`replay_gps`)."""
        return not (self.body.on_ground or self.crash is not None or self.wind is not None
                    or self._delay or self.mocap is not None or not self.imu.exact
                    or not self.send_truth)

    def replay_gps(self, k: int, end: int,
                   truth: dict[int, tuple[Vector3, Vector3]]) -> GpsSample | None:
        """The GPS receiver asked at the steps of [k, end) a compiled segment flew, with the
        true position and velocity at the steps a fix was due (:meth:`plant.sensors.Gps.
        due_steps`, :meth:`plant.sensors.Gps.replay`): the last fix delivered (None: none)."""
        return self.gps.replay(k, end, self.dt_usec, truth)

    def compiled_state(self) -> tuple[State, Rotors, Rotors]:
        """(state, rotor command, rotor speeds) as a compiled loop takes them up."""
        return self.body.s, self._omega_command, self.omega

    def compiled_form(self) -> tuple[Any, tuple[Any, ...], Any, bool, float, bool, bool]:
        """What a compiled loop (:mod:`sitl.segments`, :mod:`sitl.floor`) needs of the plant's
        constants: the :data:`CONSTANTS` record, the rotor model (:func:`log_row_kernel`), the
        disturbance's compiled form, omega_max, whether the command is a thrust fraction and
        whether the motors are instant."""
        v = self.vehicle
        return (self._constants, v.rotor_model, self._terms, self._summed, v.max_rotor_speed,
                self._thrust_command, self._instant_motors)

    def resume(self, k: int, s: State, command: Rotors, omega: Rotors, acceleration: Vector3,
               imu_truth: tuple[Vector3, Vector3] | None, rejected: int) -> None:
        """Take up the flight after a compiled segment (:mod:`sitl.segments`) as if its steps
        had been flown here: the plant at step k (sensed, applied; ``imu_truth`` None: not
        yet advanced) in state ``s``, driving the rotors at ``command`` from ``omega``, under
        ``acceleration`` (and with the exact IMU's specific force and field there, from the
        physics step that made ``s``); ``rejected`` non-finite commands more."""
        self._t_usec = k * self.dt_usec
        self.body.s = s
        self._omega_command, self.omega, self._acceleration = command, omega, acceleration
        self._imu_truth = None if imu_truth is None else (s, *imu_truth)
        self.rejected_commands += rejected

    def apply(self, command: ActuatorCommand) -> None:
        """Drive the rotors by the command ``command_delay_steps`` steps old (none yet: stopped):
        each control the rotor speed it asks for in the vehicle file's command type, within
        [0, omega_max]; zero when disarmed; a non-finite command is rejected and the last one
        held. The wind over the coming step is evaluated here, once (logging and RK4 share
        it); the disturbance, in the physics step (its compiled form)."""
        if self._delay:
            delayed = self._delayed
            delayed.append(command)
            if len(delayed) > self._delay:
                self._drive(delayed.popleft())
        else:
            self._drive(command)
        if self._instant_motors:
            self.omega = self._omega_command
        if self.wind is not None:
            self._winds = self._wind_nodes(self._t_usec)

    def _drive(self, command: ActuatorCommand) -> None:
        if not command.armed:
            self._omega_command = STOPPED
            return
        f1, f2, f3, f4 = command.rotor_fractions
        if not (isfinite(f1) and isfinite(f2) and isfinite(f3) and isfinite(f4)):
            self.rejected_commands += 1
            return
        # any finite number converts to the compiled floats: the entry point, no fallback needed
        self._omega_command = self._commanded_speeds.exact((f1, f2, f3, f4), self._omega_max,
                                                           self._thrust_command)

    def advance(self) -> None:
        """Integrate from the last sensed step to the next one (RK4, rotor commands held)."""
        body, v, dt = self.body, self.vehicle, self._dt
        command, now, t_usec = self._omega_command, self.omega, self._t_usec
        winds = self._winds or self._wind_nodes(t_usec)
        self._imu_truth = None
        if body.on_ground:
            e0, eh, e1 = externals(t_usec, dt, self._terms, self._summed, winds)
            o0, oh, o1 = motor_speeds(command, now, dt, v.motor_time_constant)
            w0, w1 = _wrench_at(o0, v.rotor_model, e0), _wrench_at(o1, v.rotor_model, e1)
            body.step(dt, w0, _wrench_at(oh, v.rotor_model, eh), w1)
            self._acceleration = body.acceleration(w1)
        else:
            before = body.s
            s1, acceleration, o1, specific_force, field = self._flight_step.exact(
                before, t_usec, dt, self._constants, command, now, self._terms, self._summed,
                winds)
            body.settle(s1)
            if self.crash is None and (body.on_ground or s1[7] * s1[7] + s1[8] * s1[8] > 0.5):
                self._crashed(s1, body.on_ground)
            if body.on_ground:  # touched down: the step's mean acceleration, so the
                after = body.s  # accelerometer sees the impact the ground stopped
                acceleration = ((after[3] - before[3]) / dt, (after[4] - before[4]) / dt,
                                (after[5] - before[5]) / dt)
            else:
                self._imu_truth = (s1, specific_force, field)
            self._acceleration = acceleration
        self.omega = o1
        if self.wind is not None:
            self.wind.advance()
            self._winds = None

    def _crashed(self, s: State, touched_down: bool) -> None:
        """The crash rule (DESIGN.md, "The plant"): a flip, the tilt past 90 deg (qx^2 + qy^2 >
        1/2: the lift points down), in the air; or a touchdown faster than CRASH_SPEED or
        tilted more than CRASH_TILT. ``s`` is the state the step integrated to (for a
        touchdown: before the ground stopped it). The first one is kept in ``crash``."""
        qw, qx, qy, qz = s[6:10]
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))))
        speed = math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5])
        t = (self._t_usec + self.dt_usec) * 1e-6
        if not touched_down:
            self.crash = (t, f"flipped over in the air, tilt {tilt:.0f} deg")
        elif speed > CRASH_SPEED or tilt > CRASH_TILT_DEG:
            self.crash = (t, f"hit the ground at {speed:.1f} m/s, tilted {tilt:.0f} deg")

    def outcome(self) -> dict[str, object]:
        """The plant's part of ``sitl_common.outcome``: the first crash, if any."""
        crash = self.crash
        return {"crashed_at_s": crash[0] if crash else None,
                "crash": crash[1] if crash else None}

    def log_row(self) -> tuple[float, ...]:
        """The truth at the last sensed step, with the rotors and wrench applied over it."""
        t = self._t_usec * 1e-6
        row = self._log_row.exact(self.body.s, t, self.omega, self.vehicle.rotor_model, self._terms,
                            self._summed)
        if self.wind is None:
            return row  # type: ignore[no-any-return]
        winds = self._winds or self._wind_nodes(self._t_usec)
        return (*row, *winds[0])

    def _wind_nodes(self, t_usec: int) -> Winds:
        """The wind over the coming step for RK4, at t, t + dt/2, t + dt (STILL: none)."""
        if self.wind is None:
            return STILL
        dt, t, velocity = self._dt, t_usec * 1e-6, self.wind.velocity
        return (velocity(t), velocity(t + dt / 2), velocity(t + dt))
