"""The full control chain of Zhao et al. (2020), one ``update(t, state, setpoint)`` per tick.

estimate -> setpoint -> position HSMOs (Eq. 11-13) and CNDI (Eq. 21) -> tilt limit
(MPC_TILTMAX_AIR, :func:`autopilot.control.position.limit_tilt`) -> attitude reference and lift
(Eq. 7) -> attitude HSMOs (Eq. 17-19) and CNTSM (Eq. 22-24) -> rotor speeds (Eq. 25, with
yaw given up first when the rotors saturate), limited to [0, omega_max] and, if CTRL_ROTOR_SLEW
is set, to a rate of change (a motor driver's slew limit; off by default, as in the paper).

The tilt limit is the flight envelope's, not the paper's: Eq. 7 turns any a_u into an
attitude, up to flipping over. A limited a_u is what the position observers are fed as the
"commanded" input (the attitude loop is asked for it, not for the unreachable one), so the
disturbance estimate does not wind up while the tilt is limited. Within the limit, and in the
paper's experiment (its a_u tilts at most 52 deg, inside the 60 deg its scenario flies with),
nothing changes. The logged a_u is Eq. 21's, before the limit.

``composite=False`` gives the paper's "traditional" baseline (Section 4.1): the same loops
without the disturbance estimates F_hat and D_hat, with the attitude-error rate from a plain
backward-difference differentiator (the paper used MATLAB's derivative block). The observers
still run, so their estimates are logged for comparison, but the baseline does not use them.

The whole tick is one kernel, :func:`hsmo_step` (compiled by numba unless ``SITL_JIT=0``,
:mod:`sitl_common.jit`), called through a :class:`sitl_common.jit.CompiledStep`: a function of
the controller's memory, the estimate, the setpoint and the constants (gains and vehicle model),
returning the rotor speeds and the logged signals. :class:`HsmoController` holds the memory
between ticks. The memory and the constants are named records (:data:`MEMORY`,
:data:`CONSTANTS`), which the kernel reads by field name and writes the memory into.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from autopilot.control.attitude import (
    body_torque,
    cntsm_virtual_torque,
    known_dynamics,
    virtual_torque,
)
from autopilot.control.gains import Gains
from autopilot.control.hsmo import (
    Observer,
    catch_up_pieces,
    observer_advance,
    observer_catch_up,
    observer_gains,
)
from autopilot.control.interface import DEFAULT_TILT_MAX, ControlOutput
from autopilot.control.mixer import allocate_kernel
from autopilot.control.position import (
    attitude_reference,
    cndi_acceleration,
    limit_tilt,
    thrust_acceleration,
)
from autopilot.estimation.interface import VehicleEstimate
from sitl_common.airframe import VehicleParams, wrench_kernel
from sitl_common.jit import CompiledStep, clear_record, kernel, new_record
from sitl_common.quaternions import (
    Quaternion,
    Vector3,
    euler_from_quaternion,
    quaternion_from_euler,
    wrap_pi,
)
from sitl_common.setpoints import AttitudeSetpoint, Setpoint

SIGNAL_NAMES = tuple((
    "xd yd zd psid vxd vyd vzd axd ayd azd a_xu a_yu a_zu phid thetad U_L_cmd "
    "tau_x_cmd tau_y_cmd tau_z_cmd w1_cmd w2_cmd w3_cmd w4_cmd Fdx_hat Fdy_hat Fdz_hat "
    "e_phi e_theta e_psi edot_phi_hat edot_theta_hat edot_psi_hat DA1_hat DA2_hat DA3_hat "
    "sigma1 sigma2 sigma3"
).split())

ZERO3: Vector3 = (0.0, 0.0, 0.0)
# The controller's memory between ticks and its constants, as named records (numpy structured
# dtypes: numba reads and writes a record's fields by name, in place, as CPython does;
# sitl_common.jit.new_record).
MEMORY = np.dtype([
    ("started", np.bool_),  # a tick has run since the last reset
    ("observers_started", np.bool_),  # the observers have left their first state
    ("last_t", np.float64),  # the last tick's time [s]
    ("yaw_unwrapped", np.float64),  # the measured yaw, unwrapped over time [rad]
    ("last_error", np.float64, 3),  # the last tick's attitude error (the baseline's difference)
    ("observers", np.float64, (6, 3)),  # (z1, z2, z3): x, y, z position, roll, pitch, yaw
    ("measured", np.float64, 6),  # each observer's measurement y from the last tick
    ("known_input", np.float64, 6),  # ... and its known input u over the coming interval
    ("last_omega", np.float64, 4),  # the last tick's rotor-speed commands (the slew limit)
], align=True)
CONSTANTS = np.dtype([
    ("observer_gains", np.float64, (6, 3)),  # (3 L^(1/3), 1.5 L^(1/2), 1.1 L), as MEMORY's
    ("k_p1", np.float64, 3), ("k_p2", np.float64, 3),  # Eq. 21
    ("c", np.float64, 3), ("m", np.float64, 3), ("n", np.float64, 3),  # Eq. 22-23, per axis
    ("k", np.float64, 3), ("phi", np.float64, 3),
    ("start_at_measurement", np.bool_),  # HSMO_START: at the measurement, else at zero
    ("applied_input", np.bool_),  # HSMO_INPUT: the wrench the rotors apply, else commanded
    ("substeps", np.int64),  # HSMO_SUBSTEPS
    ("rotor_slew", np.float64),  # CTRL_ROTOR_SLEW [rad/s^2], 0: off
    ("mass", np.float64), ("gravity", np.float64), ("drag", np.float64),  # the vehicle
    ("jx", np.float64), ("jy", np.float64), ("jz", np.float64),
    ("k_lift", np.float64), ("arm_lift", np.float64), ("yaw_drag", np.float64),  # Eq. 1
    ("omega_max_sq", np.float64),
    ("mixer_matrix", np.float64, 16),  # Eq. 25 (VehicleParams.mixer_matrix)
    ("geometry", np.float64, 12),  # Eq. 1 (VehicleParams.geometry)
], align=True)
# where the commanded attitude is among the signals: Eq. 7's roll and pitch, the setpoint's yaw
ROLL_D, PITCH_D, YAW_D = (SIGNAL_NAMES.index(n) for n in ("phid", "thetad", "psid"))


@kernel
def _observer(memory: Any, i: int, c: Any) -> Observer:
    """Observer i's state; before the observers started, the measurement (or zero) with zero
    derivative and disturbance estimates."""
    if memory.observers_started:
        z = memory.observers[i]
        return (z[0], z[1], z[2])
    return (memory.measured[i] if c.start_at_measurement else 0.0, 0.0, 0.0)


@kernel
def _set_observer(memory: Any, i: int, z: Observer) -> None:
    row = memory.observers[i]
    row[0] = z[0]
    row[1] = z[1]
    row[2] = z[2]


@kernel
def _gains(c: Any, i: int) -> tuple[float, float, float]:
    g = c.observer_gains[i]
    return (g[0], g[1], g[2])


@kernel
def _advance_observers(memory: Any, dt: float, c: Any) -> None:
    """Every observer by explicit Euler over the last interval (in ``substeps`` steps),
    measurement and input from its start (:func:`autopilot.control.hsmo.observer_advance`)."""
    for i in range(6):
        z = _observer(memory, i, c)
        if dt > 0:
            z = observer_advance(z, memory.measured[i], memory.known_input[i], dt, _gains(c, i),
                                 1 if i < 3 else 2, c.substeps)
        _set_observer(memory, i, z)


@kernel
def _catch_up_three(memory: Any, first: int, measured: Vector3, dt: float, c: Any,
                    pieces: int) -> None:
    """After a gap: observers ``first`` .. ``first + 2`` (the position or the attitude ones)
    caught up over it in ``pieces`` (:func:`autopilot.control.hsmo.observer_catch_up`: the
    input from its start held, the measurement going to this tick's ``measured``)."""
    level = 1 if first < 3 else 2
    for j in range(3):
        i = first + j
        z = observer_catch_up(_observer(memory, i, c), memory.measured[i], measured[j],
                              memory.known_input[i], dt, _gains(c, i), level, c.substeps,
                              pieces)
        _set_observer(memory, i, z)


@kernel
def _slew_one(w: float, last: float, step: float) -> float:
    """w moved at most ``step`` from ``last``: Python's ``min(max(w, last - step), last + step)``
    written out (its comparisons, so a NaN goes through as it does there)."""
    low = last - step
    if low > w:
        w = low
    high = last + step
    if high < w:
        w = high
    return w


@kernel
def _slew(omega: tuple[float, float, float, float], last: tuple[float, float, float, float],
          slew: float, dt: float) -> tuple[float, float, float, float]:
    """The rotor-speed commands moved at most ``slew * dt`` from the last tick's (CTRL_ROTOR_SLEW
    [rad/s^2]; no limit when it is 0 or dt is not positive). After a gap dt is the nominal
    period (:func:`hsmo_step`): the rotors held the last command through it, and the new one is
    flown over the coming interval."""
    if not (slew > 0.0 and dt > 0.0):
        return omega
    step = slew * dt
    return (_slew_one(omega[0], last[0], step), _slew_one(omega[1], last[1], step),
            _slew_one(omega[2], last[2], step), _slew_one(omega[3], last[3], step))


@kernel
def _cntsm(e: Vector3, e_dot: Vector3, f_a: Vector3, d_hat: Vector3,
           c: Any) -> tuple[Vector3, Vector3]:
    """Eq. 22-23 per axis -> (virtual torques tau_i, sliding variables sigma_i)."""
    t1, s1 = cntsm_virtual_torque(e[0], e_dot[0], f_a[0], d_hat[0], c.c[0], c.m[0], c.n[0],
                                  c.k[0], c.phi[0])
    t2, s2 = cntsm_virtual_torque(e[1], e_dot[1], f_a[1], d_hat[1], c.c[1], c.m[1], c.n[1],
                                  c.k[1], c.phi[1])
    t3, s3 = cntsm_virtual_torque(e[2], e_dot[2], f_a[2], d_hat[2], c.c[2], c.m[2], c.n[2],
                                  c.k[2], c.phi[2])
    return (t1, t2, t3), (s1, s2, s3)


@kernel
def _remember(memory: Any, t: float, yaw: float, e_att: Vector3, velocity: Vector3,
              a_obs: Vector3, virtual_obs: Vector3, f_a: Vector3,
              omega: tuple[float, float, float, float], c: Any) -> None:
    """This tick into the memory: its time, yaw and attitude error, the rotor commands, and
    each observer's measurement and known input over the coming interval (Eq. 11-13: the
    velocity, -k_t/m v + a; Eq. 17-19: the attitude error, tau_i + f_Ai)."""
    memory.started = True
    memory.last_t = t
    memory.yaw_unwrapped = yaw
    for i in range(3):
        memory.last_error[i] = e_att[i]
        memory.measured[i] = velocity[i]
        memory.known_input[i] = -c.drag / c.mass * velocity[i] + a_obs[i]
        memory.measured[3 + i] = e_att[i]
        memory.known_input[3 + i] = virtual_obs[i] + f_a[i]
    for i in range(4):
        memory.last_omega[i] = omega[i]


@kernel
def hsmo_step(memories: Any, t: float, position: Vector3, velocity: Vector3, euler: Vector3,
              rates: Vector3, sp_position: Vector3, sp_velocity: Vector3,
              sp_acceleration: Vector3, sp_yaw: float, constants: Any, tilt_max: float,
              composite: bool, period: float, attitude_mode: bool, attitude_d: Vector3,
              lift_d: float) -> tuple[tuple[float, float, float, float], Any]:
    """One control tick (the module docstring) -> (rotor speeds [rad/s], signals); the new
    memory is written into ``memories``, a :data:`MEMORY` record (as an array of one,
    :func:`sitl_common.jit.new_record`).

    ``constants`` is the :data:`CONSTANTS` record (gains and vehicle model), as an array of
    one. ``period`` is the nominal
    tick period [s] (0: not known): the step bound of every integrator here. An interval
    longer than 1.5 periods (a gap) is caught up by the observers in pieces of about the period
    (:func:`autopilot.control.hsmo.observer_catch_up`); the slew limit allows one period's
    change; the traditional baseline's backward difference is the mean rate over the interval,
    whatever its length (a difference, not an integrator: bounded by the rates flown).

    ``attitude_mode`` (``update_attitude``): the position loop is bypassed; the attitude loop
    flies ``attitude_d`` (phi_d, theta_d, psi_d) with lift ``lift_d`` [N] instead of Eq. 7's,
    and the position observers are fed the acceleration that attitude and lift give (Eq. 5),
    so their estimates are current when a position setpoint takes over again."""
    memory, c = memories[0], constants[0]
    mass, gravity, drag = c.mass, c.gravity, c.drag
    inertia = (c.jx, c.jy, c.jz)
    started = memory.started
    dt = t - memory.last_t if started else 0.0
    pieces = catch_up_pieces(dt, period)
    gap = started and pieces > 1
    if gap:  # the position observers caught up first (Eq. 11-13), the attitude ones below
        _catch_up_three(memory, 0, velocity, dt, c, pieces)
    elif started:  # a nominal tick: every observer over the last interval
        _advance_observers(memory, dt, c)
        memory.observers_started = True
    roll, pitch, yaw_wrapped = euler
    # the measured yaw unwrapped over time, so e_psi never jumps by 2 pi
    last_yaw = memory.yaw_unwrapped
    yaw = last_yaw + wrap_pi(yaw_wrapped - last_yaw) if started else yaw_wrapped

    # Position loop: Eq. 21 with the HSMO estimates F_hat = m z2 (Eq. 11-13).
    z = memory.observers
    f_hat = (mass * z[0][1], mass * z[1][1], mass * z[2][1])
    if attitude_mode:  # an attitude setpoint: its attitude and lift, and what they give (Eq. 5)
        roll_d, pitch_d, sp_yaw = attitude_d
        lift = lift_d
        a_u = thrust_acceleration(roll_d, pitch_d, yaw_wrapped, lift, mass, gravity)
        a_ref = a_u
    else:
        e_p = (position[0] - sp_position[0], position[1] - sp_position[1],
               position[2] - sp_position[2])
        e_v = (velocity[0] - sp_velocity[0], velocity[1] - sp_velocity[1],
               velocity[2] - sp_velocity[2])
        f_used = f_hat if composite else ZERO3
        a_u = cndi_acceleration(e_p, e_v, velocity, sp_acceleration, f_used, c.k_p1, c.k_p2,
                                mass, drag)
        # Eq. 7 within the tilt limit: attitude reference and lift (with the measured heading).
        a_ref = limit_tilt(a_u, gravity, tilt_max)
        roll_d, pitch_d, lift = attitude_reference(a_ref, yaw_wrapped, mass, gravity)

    # Attitude loop: errors, HSMO estimates (Eq. 17-19), CNTSM (Eq. 22-23), Eq. 24. The yaw
    # error is taken the short way round when the setpoint's yaw and the unwrapped measured one
    # are more than half a turn apart (a source that wraps its yaw to (-pi, pi], a planner or an
    # orbit, would otherwise command a whole turn when either crosses +-pi); within half a turn,
    # as in the paper's experiment, it is their plain difference, bit for bit.
    e_psi = yaw - sp_yaw
    if e_psi > math.pi or e_psi < -math.pi:
        e_psi = wrap_pi(e_psi)
    e_att = (roll - roll_d, pitch - pitch_d, e_psi)
    if gap:  # the attitude observers caught up to this tick's error (Eq. 17-19)
        _catch_up_three(memory, 3, e_att, dt, c, pieces)
        memory.observers_started = True
    edot_hat = (z[3][1], z[4][1], z[5][1])
    disturbance_hat = (z[3][2], z[4][2], z[5][2])
    if composite:
        e_dot, d_hat = edot_hat, disturbance_hat
    else:  # the traditional baseline: a backward difference, no disturbance estimate
        last = memory.last_error
        e_dot = ((e_att[0] - last[0]) / dt, (e_att[1] - last[1]) / dt,
                 (e_att[2] - last[2]) / dt) if started and dt > 0 else ZERO3
        d_hat = ZERO3
    f_a = known_dynamics(roll, pitch, rates, inertia)
    virtual, sigma = _cntsm(e_att, e_dot, f_a, d_hat, c)
    torque = body_torque(virtual, roll, pitch, inertia)

    # Eq. 25 with rotor limits (and the slew limit from the last tick's commands, once there is
    # one), then what the limited rotors really apply (Eq. 1).
    mixer = (c.k_lift, c.arm_lift, c.yaw_drag, c.omega_max_sq, c.mixer_matrix)
    omega = allocate_kernel(mixer, lift, torque[0], torque[1], torque[2])
    if started:
        omega = _slew(omega, memory.last_omega, c.rotor_slew, period if gap else dt)
    # Observer inputs over the coming interval (Eq. 11-13, 17-19): the virtual controls as
    # commanded (the paper: the observers then estimate the lumped disturbance, attitude-loop
    # lag included) or as the limited rotors really apply them at the measured attitude.
    if c.applied_input:
        rotors = (c.k_lift, c.arm_lift, c.yaw_drag, c.geometry)
        lift_applied, tx, ty, tz = wrench_kernel(omega[0], omega[1], omega[2], omega[3],
                                                 rotors)
        a_obs = thrust_acceleration(roll, pitch, yaw_wrapped, lift_applied, mass, gravity)
        virtual_obs = virtual_torque((tx, ty, tz), roll, pitch, inertia)
    else:
        a_obs, virtual_obs = a_ref, virtual
    _remember(memory, t, yaw, e_att, velocity, a_obs, virtual_obs, f_a, omega, c)
    signals = (
        sp_position[0], sp_position[1], sp_position[2], sp_yaw, sp_velocity[0], sp_velocity[1],
        sp_velocity[2], sp_acceleration[0], sp_acceleration[1], sp_acceleration[2],
        a_u[0], a_u[1], a_u[2], roll_d, pitch_d, lift, torque[0], torque[1], torque[2],
        omega[0], omega[1], omega[2], omega[3], f_hat[0], f_hat[1], f_hat[2],
        e_att[0], e_att[1], e_att[2], edot_hat[0], edot_hat[1], edot_hat[2],
        disturbance_hat[0], disturbance_hat[1], disturbance_hat[2], sigma[0], sigma[1], sigma[2],
    )
    return omega, signals


class HsmoController:
    """Composite HSMO controller (or the traditional baseline) for one vehicle model."""

    signal_names = SIGNAL_NAMES
    gains_type = Gains
    param_prefix = ""  # built in: its names predate prefixes (HSMO_, CNDI_, NTSM_, CTRL_)

    def __init__(self, vehicle: VehicleParams, gains: Gains, composite: bool = True,
                 tilt_max: float = DEFAULT_TILT_MAX) -> None:
        self.vehicle = vehicle
        self.composite = composite
        self.tilt_max = tilt_max  # rad, MPC_TILTMAX_AIR (the flight stack keeps it current)
        self.period = 0.0  # s, the nominal tick period (the flight stack's; 0: not known)
        self.memory = new_record(MEMORY)  # what the kernel keeps between ticks
        self.constants = new_record(CONSTANTS)
        self._set_model(vehicle)
        self.gains = gains
        self._signals: tuple[float, ...] | None = None  # the last tick's (None: none since reset)
        self._step = CompiledStep(hsmo_step, result=ControlOutput)

    def _set_model(self, vehicle: VehicleParams) -> None:
        """The vehicle's part of the constants (Eq. 1, 21, 24, 25)."""
        c = self.constants[0]
        c.mass, c.gravity, c.drag = vehicle.mass, vehicle.gravity, vehicle.drag_coefficient
        c.jx, c.jy, c.jz = vehicle.inertia
        c.k_lift, c.arm_lift, c.yaw_drag, c.omega_max_sq, c.mixer_matrix = vehicle.mixer
        c.geometry = vehicle.geometry

    def warm_up(self) -> None:
        """One tick on a vehicle at rest, forgotten at once: compiling or loading the kernel
        (sitl_common/jit.py) happens here, before the autopilot answers its first step (the
        flight stack's builder, or the autopilot process after its first HEARTBEAT)."""
        zero = (0.0, 0.0, 0.0)
        self._step.warm_up(self.memory, 0.0, zero, zero, zero, zero, zero, zero, zero, 0.0,
                           self.constants, float(self.tilt_max), bool(self.composite),
                           float(self.period), False, zero, 0.0)
        self.reset()

    @property
    def name(self) -> str:
        return "composite" if self.composite else "traditional"

    @property
    def gains(self) -> Gains:
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        """Change gains between ticks (takes effect on the next update), observers kept."""
        self._gains = gains
        c = self.constants[0]
        c.observer_gains = [observer_gains(g) for g in (*gains.l_po, *gains.l_ao)]
        c.k_p1, c.k_p2 = gains.k_p1, gains.k_p2
        c.c, c.m, c.n, c.k, c.phi = gains.c, gains.m, gains.n, gains.k, gains.phi
        c.start_at_measurement = gains.observer_start == "measurement"
        c.applied_input = gains.observer_input == "applied"
        c.substeps = int(gains.observer_substeps)
        c.rotor_slew = float(gains.rotor_slew)

    def set_gains(self, gains: Gains) -> None:
        """New gains from the next tick on (a PARAM_SET); the observers are kept."""
        self.gains = gains

    @property
    def observers(self) -> tuple[Observer, ...]:
        """(z1, z2, z3) of the x, y, z position and roll, pitch, yaw attitude observers."""
        return tuple((float(z1), float(z2), float(z3)) for z1, z2, z3 in self.memory[0].observers)

    def reset(self) -> None:
        """Forget the observers' state (while idle on the ground, where the ground reaction
        would otherwise wind the disturbance estimates up)."""
        clear_record(self.memory)
        self._signals = None

    def resume(self, signals: tuple[float, ...]) -> None:
        """The last tick's signals, after a compiled segment (:mod:`sitl.segments`) flew the
        ticks with :func:`hsmo_step` on :attr:`memory`, as :meth:`update` keeps them."""
        self._signals = signals

    def attitude_reference(self) -> Quaternion:
        """The attitude the last tick commanded: Eq. 7's (phi_d, theta_d) within the tilt limit
        and the setpoint's yaw psi_d (what e_phi, e_theta, e_psi are errors from); level before
        the first tick after a reset."""
        if self._signals is None:
            return (1.0, 0.0, 0.0, 0.0)
        s = self._signals
        return quaternion_from_euler(s[ROLL_D], s[PITCH_D], s[YAW_D])

    def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
        # the named tuples taken apart by position (reading a field by name is a call each)
        _, position, velocity, _, euler, rates = state
        sp_position, sp_velocity, sp_acceleration, sp_yaw, _ = sp
        out: ControlOutput = self._step(
            self.memory, t, position, velocity, euler, rates, sp_position, sp_velocity,
            sp_acceleration, sp_yaw, self.constants, self.tilt_max, self.composite, self.period,
            False, ZERO3, 0.0)
        self._signals = out[1]
        return out

    def update_attitude(self, t: float, state: VehicleEstimate,
                        sp: AttitudeSetpoint) -> ControlOutput:
        """One tick flying an attitude setpoint (the interface's ``update_attitude``): the
        attitude loop (Eq. 16-25) tracks its attitude as ZYX Euler angles, with lift its thrust
        fraction of the vehicle's maximum; the position loop is bypassed and the logged
        position setpoint is the vehicle's own position and velocity. The body rates are not
        fed forward: the attitude HSMOs (Eq. 17-19) estimate the error's rate, the reference's
        motion included. The Euler angles are singular at +-90 deg of pitch, as Eq. 16 is."""
        _, position, velocity, _, euler, rates = state
        attitude_d = euler_from_quaternion(sp.attitude)
        lift = self.vehicle.thrust_newtons(sp.thrust)
        out: ControlOutput = self._step(
            self.memory, t, position, velocity, euler, rates, position, velocity, ZERO3,
            attitude_d[2], self.constants, self.tilt_max, self.composite, self.period,
            True, attitude_d, lift)
        self._signals = out[1]
        return out
