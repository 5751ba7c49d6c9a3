"""A cascaded PID controller as PX4 flies a multicopter: the baseline most users know.

The loops and their order follow PX4 (PX4-Autopilot, ``src/modules/mc_pos_control``,
``mc_att_control`` and ``mc_rate_control``, read for reference, not copied):

1. Position P -> velocity setpoint, with the setpoint's velocity as feed-forward
   (``PositionControl::_positionControl``).
2. Velocity PID -> acceleration setpoint, with the setpoint's acceleration as feed-forward; the
   D term acts on the measured acceleration, not on the error; the vertical integrator stops
   while the thrust is limited and is bounded by g, the horizontal one has tracking anti-windup
   (gain 2 / MPC_XY_VEL_P_ACC, after Rundqwist 1990) (``PositionControl::_velocityControl``).
3. Thrust direction from the acceleration setpoint and gravity, tilted at most
   MPC_TILTMAX_AIR (the flight envelope's, :class:`autopilot.settings.FlightSettings`; the
   flight stack keeps ``tilt_max`` current); the collective thrust gives the setpoint's
   vertical acceleration (``PositionControl::_accelerationControl``). Attitude setpoint from
   that direction and the setpoint's yaw (``ControlMath::bodyzToAttitude``).
4. Quaternion attitude P with reduced-attitude (tilt) priority: the tilt error is corrected
   first and only MC_YAW_WEIGHT of the heading error is mixed in (Brescianini, Hehn and
   D'Andrea 2013, "Nonlinear quadrocopter attitude control", ETH Zurich technical report), plus
   the setpoint's yaw rate as feed-forward, limited to MC_*RATE_MAX (``AttitudeControl``).
5. Rate PID, D on the measured angular acceleration, integrator with PX4's anti-windup
   (frozen in the direction the mixer saturates, gain reduced for large errors, bounded by
   MC_*R_INT_LIM) (``RateControl``).
6. Torques and lift -> rotor speeds through the shared mixer (Eq. 25 of Zhao et al. 2020,
   :func:`autopilot.control.mixer.allocate`).

Where this differs from PX4 (units and simplifications):

* PX4's thrust and torques are normalised to [0, 1] / [-1, 1]. Here the lift is in newtons
  (mass times the demanded vertical acceleration plus g, over the tilt's cosine: PX4's hover
  thrust is the model's m g) and the rate loop outputs an angular acceleration [rad/s^2],
  multiplied by the model inertia plus the gyroscopic term Omega x J Omega to give a torque
  [N m]. So MC_*RATE_P/I/D and MC_*R_INT_LIM are in rad/s^2 per rad/s (per rad, per rad/s^2,
  rad/s^2), and their values are not PX4's.
* MPC_THR_MIN / MPC_THR_MAX are fractions of the four rotors' maximum lift; the thrust is
  limited in magnitude along its direction (PX4 also trades horizontal for vertical thrust at
  MPC_THR_MAX, keeping MPC_THR_XY_MARG; with thrust/weight 6 the limit is never reached here).
* The measured accelerations the D terms need are backward differences of the estimate's
  velocity and rates, low-passed at MPC_VELD_LP and IMU_DGYRO_CUTOFF (PX4 takes them from its
  estimator and gyro filters). No velocity-setpoint limits (the setpoint sources here are
  smooth), no attitude reference model (MC_REF_FF = 0, PX4's default), no yaw-torque low-pass,
  no rate feed-forward (MC_*RATE_FF = 0, PX4's default), no thrust-curve or battery scaling.

Step bound (DESIGN.md, "The flight stack"): no integrator steps further than the nominal period
``period`` (the flight stack's, learned from the frames; 0 while not known: no bound). After a
gap (a tick more than 1.5 periods after the last; a shorter one steps its own dt, as before)
the velocity and rate integrators and the derivative low-passes take one period's step, as PX4
clamps its controllers' dt (``MulticopterRateControl``: 0.125-20 ms): the error seen now is not
known to have stood for the whole gap, and a gap's worth of it would wind the integrators up at
once. The backward differences the D terms filter still divide by the true interval: over a gap
they are the mean rate across it (dividing by the clamped step would overstate it by the gap /
period).

Paper frame throughout: world NWU (z up), body FLU, so the thrust axis is body +z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from autopilot.control.gains import PidGains
from autopilot.control.interface import DEFAULT_TILT_MAX, ControlOutput
from autopilot.control.mixer import allocate
from autopilot.control.quaternion import (
    between,
    canonical,
    conjugate,
    multiply,
    rotation_vector,
)
from autopilot.estimation.interface import VehicleEstimate
from sitl_common.airframe import VehicleParams, rotor_wrench
from sitl_common.quaternions import (
    Quaternion,
    Vector3,
    euler_from_quaternion,
    quaternion_from_euler,
    rotate,
    rotate_inverse,
)
from sitl_common.setpoints import AttitudeSetpoint, Setpoint

# Logged per tick. Names shared with the HSMO controller mean the same thing, so the report
# overlays them: the setpoint (xd ... azd), the acceleration setpoint a_u (PX4's acc_sp: the
# acceleration the thrust is asked for, gravity excluded, as Eq. 5's a_u), the attitude setpoint
# (ZYX roll and pitch; its yaw is psid), lift, torques and rotor speeds as commanded. Then the
# PID's own: the velocity and rate setpoints and the velocity and rate integrators.
SIGNAL_NAMES = tuple((
    "xd yd zd psid vxd vyd vzd axd ayd azd vx_sp vy_sp vz_sp a_xu a_yu a_zu phid thetad "
    "U_L_cmd p_sp q_sp r_sp tau_x_cmd tau_y_cmd tau_z_cmd w1_cmd w2_cmd w3_cmd w4_cmd "
    "vel_int_x vel_int_y vel_int_z rate_int_p rate_int_q rate_int_r"
).split())

ZERO: Vector3 = (0.0, 0.0, 0.0)
UP: Vector3 = (0.0, 0.0, 1.0)
I_FACTOR_RATE = math.radians(400.0)  # rad/s: PX4 RateControl's integrator-gain roll-off


class LowPassDerivative:
    """Backward difference of a vector, through a first-order low-pass."""

    def __init__(self) -> None:
        self.value: Vector3 = ZERO
        self._last: Vector3 | None = None

    def update(self, x: Sequence[float], dt: float, cutoff_hz: float,
               step: float | None = None) -> Vector3:
        """The filtered derivative after an interval ``dt``; the low-pass advances by ``step``
        (the step bound: at most the nominal period; None: dt)."""
        if self._last is not None and dt > 0:
            h = dt if step is None else step
            alpha = h / (h + 1.0 / (2.0 * math.pi * cutoff_hz))
            self.value = tuple(  # type: ignore[assignment]
                d + alpha * ((xi - li) / dt - d)
                for d, xi, li in zip(self.value, x, self._last, strict=True))
        self._last = (x[0], x[1], x[2])
        return self.value


def limit_tilt(direction: Vector3, tilt_max: float) -> Vector3:
    """The unit ``direction`` turned towards the vertical until it is at most ``tilt_max`` from
    it (PX4 ControlMath::limitTilt), in the same vertical plane."""
    cos_tilt = max(-1.0, min(1.0, direction[2]))
    if math.acos(cos_tilt) <= tilt_max:
        return direction
    horizontal = math.hypot(direction[0], direction[1])
    if horizontal < 1e-9:
        return (math.sin(tilt_max), 0.0, math.cos(tilt_max))
    s = math.sin(tilt_max) / horizontal
    return (direction[0] * s, direction[1] * s, math.cos(tilt_max))


def thrust_direction(acc_sp: Sequence[float], gravity: float, tilt_max: float) -> Vector3:
    """Body z axis (the thrust's direction) for an acceleration setpoint: along
    (a_x, a_y, g), with g rather than a_z + g as PX4 does, then tilt-limited."""
    ax, ay = acc_sp[0], acc_sp[1]
    n = math.sqrt(ax * ax + ay * ay + gravity * gravity)
    return limit_tilt((ax / n, ay / n, gravity / n), tilt_max)


def attitude_setpoint(body_z: Vector3, yaw: float) -> tuple[float, float]:
    """(roll, pitch) of the ZYX attitude with thrust axis ``body_z`` and heading ``yaw``.

    PX4 builds the body x axis normal to body z and to the heading's left vector
    (-sin yaw, cos yaw, 0); that attitude is R_z(yaw) R_y(pitch) R_x(roll), whose body z axis
    seen in the heading frame is (cos roll sin pitch, -sin roll, cos roll cos pitch).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    bx = c * body_z[0] + s * body_z[1]
    by = -s * body_z[0] + c * body_z[1]
    roll = -math.asin(max(-1.0, min(1.0, by)))
    pitch = math.atan2(bx, body_z[2])
    return roll, pitch


def attitude_error(q: Sequence[float], q_d: Sequence[float], yaw_weight: float) -> Vector3:
    """The rotation vector from the attitude ``q`` to ``q_d`` with reduced-attitude priority
    (Brescianini, Hehn and D'Andrea 2013; PX4 AttitudeControl::update), body frame.

    The reduced setpoint turns the current thrust axis onto the desired one by the shortest
    way (tilt only); the remaining rotation about the desired thrust axis (the heading error)
    is scaled by ``yaw_weight`` before the two are combined again.
    """
    e_z, e_z_d = rotate(q, UP), rotate(q_d, UP)
    q_tilt = between(e_z, e_z_d)
    q_red = multiply(q_tilt, q)
    if abs(q_tilt[1]) > 1.0 - 1e-5 or abs(q_tilt[2]) > 1.0 - 1e-5:
        q_red = (q_d[0], q_d[1], q_d[2], q_d[3])  # thrust axes opposite: no tilt priority
    w, _, _, z = canonical(multiply(conjugate(q_red), q_d))  # about body z only
    w, z = max(-1.0, min(1.0, w)), max(-1.0, min(1.0, z))
    q_yaw = (math.cos(yaw_weight * math.acos(w)), 0.0, 0.0, math.sin(yaw_weight * math.asin(z)))
    return rotation_vector(multiply(conjugate(q), multiply(q_red, q_yaw)))


class PidController:
    """PX4's multicopter position, attitude and rate controllers (see the module docstring)."""

    name = "pid"
    signal_names = SIGNAL_NAMES
    gains_type = PidGains
    param_prefix = ""  # built in: PX4's names (MPC_, MC_, IMU_)

    def __init__(self, vehicle: VehicleParams, gains: PidGains,
                 tilt_max: float = DEFAULT_TILT_MAX) -> None:
        self.vehicle = vehicle
        self.tilt_max = tilt_max  # rad, MPC_TILTMAX_AIR
        self.period = 0.0  # s, the nominal tick period (the flight stack's; 0: not known)
        self.max_lift = vehicle.max_thrust
        self.gains = gains  # may be changed between ticks; integrators and filters are kept
        self.reset()

    def set_gains(self, gains: PidGains) -> None:
        """New gains from the next tick on (a PARAM_SET); integrators and filters are kept."""
        self.gains = gains

    def warm_up(self) -> None:
        """Load or compile the mixer's kernel (the rest is plain Python) before the first tick."""
        allocate(self.vehicle, 0.0, 0.0, 0.0, 0.0)

    def reset(self) -> None:
        """Forget integrators and derivative filters (while idle on the ground)."""
        self.vel_int: list[float] = [0.0, 0.0, 0.0]
        self.rate_int: list[float] = [0.0, 0.0, 0.0]
        self.vel_dot = LowPassDerivative()
        self.rate_dot = LowPassDerivative()
        self._saturated = ((False, False, False), (False, False, False))  # (positive, negative)
        self._last_t: float | None = None
        self._reference: Vector3 | None = None  # the last tick's attitude setpoint (ZYX)

    def attitude_reference(self) -> Quaternion:
        """The attitude setpoint of the last tick (step 3: the tilt-limited thrust axis and
        the setpoint's yaw); level before the first tick after a reset."""
        if self._reference is None:
            return (1.0, 0.0, 0.0, 0.0)
        return quaternion_from_euler(*self._reference)

    def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        period = self.period
        step = period if dt > 1.5 * period > 0.0 else dt  # the step bound (module docstring)
        vel_sp, acc_sp, body_z, lift = self._position_loop(state, sp, dt, step)
        roll_d, pitch_d = attitude_setpoint(body_z, sp.yaw)
        self._reference = (roll_d, pitch_d, sp.yaw)
        q_d = quaternion_from_euler(roll_d, pitch_d, sp.yaw)
        yaw_rate_ff = rotate_inverse(state.attitude, (0.0, 0.0, sp.yaw_rate))
        rate_sp = self._attitude_loop(state, q_d, yaw_rate_ff)
        torque = self._rate_loop(state, rate_sp, dt, step)
        omega = allocate(self.vehicle, lift, *torque)
        self._note_saturation(torque, omega)
        signals = (
            *sp.position, sp.yaw, *sp.velocity, *sp.acceleration, *vel_sp, *acc_sp, roll_d,
            pitch_d, lift, *rate_sp, *torque, *omega, *self.vel_int, *self.rate_int,
        )
        return ControlOutput(omega, signals)

    def update_attitude(self, t: float, state: VehicleEstimate,
                        sp: AttitudeSetpoint) -> ControlOutput:
        """Steps 4-6 on an attitude setpoint, as PX4's mc_att_control and mc_rate_control fly
        an offboard vehicle_attitude_setpoint: the position loop bypassed (its integrator kept,
        its derivative filter fed), the lift the setpoint's thrust fraction of the vehicle's
        maximum, the setpoint's body rates the rate loop's feed-forward. The logged position
        setpoint is the vehicle's own position and velocity, a_u what the lift gives along the
        measured thrust axis."""
        dt = 0.0 if self._last_t is None else t - self._last_t
        self._last_t = t
        period = self.period
        step = period if dt > 1.5 * period > 0.0 else dt  # the step bound (module docstring)
        self.vel_dot.update(state.velocity, dt, self.gains.vel_deriv_cutoff, step)
        roll_d, pitch_d, yaw_d = euler_from_quaternion(sp.attitude)
        self._reference = (roll_d, pitch_d, yaw_d)
        rate_sp = self._attitude_loop(state, sp.attitude, sp.body_rates)
        torque = self._rate_loop(state, rate_sp, dt, step)
        lift = self.vehicle.thrust_newtons(sp.thrust)
        omega = allocate(self.vehicle, lift, *torque)
        self._note_saturation(torque, omega)
        v = self.vehicle
        ax, ay, az = rotate(state.attitude, (0.0, 0.0, lift / v.mass))
        signals = (
            *state.position, yaw_d, *state.velocity, *ZERO, *state.velocity, ax, ay,
            az - v.gravity, roll_d, pitch_d, lift, *rate_sp, *torque, *omega, *self.vel_int,
            *self.rate_int,
        )
        return ControlOutput(omega, signals)

    # ------------------------------------------------------------------ mc_pos_control

    def _position_loop(self, state: VehicleEstimate, sp: Setpoint, dt: float,
                       step: float) -> tuple[Vector3, Vector3, Vector3, float]:
        """Steps 1-3: (velocity setpoint, acceleration setpoint, thrust axis, lift [N]); ``dt``
        the interval since the last tick, ``step`` its step bound (the module docstring)."""
        g, v = self.gains, self.vehicle
        kp = (g.xy_p, g.xy_p, g.z_p)
        kv = (g.xy_vel_p, g.xy_vel_p, g.z_vel_p)
        kd = (g.xy_vel_d, g.xy_vel_d, g.z_vel_d)
        vel_dot = self.vel_dot.update(state.velocity, dt, g.vel_deriv_cutoff, step)
        vel_sp = tuple(vf + k * (pd - p) for vf, k, pd, p in
                       zip(sp.velocity, kp, sp.position, state.position, strict=True))
        vel_err = [vs - vm for vs, vm in zip(vel_sp, state.velocity, strict=True)]
        acc_sp = tuple(
            af + k * e + i - d * a for af, k, e, i, d, a in
            zip(sp.acceleration, kv, vel_err, self.vel_int, kd, vel_dot, strict=True))
        body_z = thrust_direction(acc_sp, v.gravity, self.tilt_max)
        lift = v.mass * (acc_sp[2] + v.gravity) / body_z[2]
        lift_min, lift_max = g.thrust_min * self.max_lift, g.thrust_max * self.max_lift
        limited_low, limited_high = lift <= lift_min, lift >= lift_max
        lift = min(max(lift, lift_min), lift_max)
        self._integrate_velocity(vel_err, acc_sp, body_z, lift, limited_low, limited_high, step)
        return vel_sp, acc_sp, body_z, lift  # type: ignore[return-value]

    def _integrate_velocity(self, vel_err: list[float], acc_sp: Vector3, body_z: Vector3,
                            lift: float, limited_low: bool, limited_high: bool,
                            dt: float) -> None:
        """PX4's velocity integrator with its anti-windup (step 2)."""
        g, m = self.gains, self.vehicle.mass
        if (limited_low and vel_err[2] <= 0.0) or (limited_high and vel_err[2] >= 0.0):
            vel_err[2] = 0.0
        # Tracking anti-windup: the horizontal acceleration the thrust really gives (tilt limit,
        # thrust limit) replaces the setpoint's in the integrator's input when it is smaller.
        produced = (lift / m * body_z[0], lift / m * body_z[1])
        wanted = (acc_sp[0], acc_sp[1])
        if wanted[0] ** 2 + wanted[1] ** 2 > produced[0] ** 2 + produced[1] ** 2:
            arw = 2.0 / g.xy_vel_p
            vel_err[0] -= arw * (wanted[0] - produced[0])
            vel_err[1] -= arw * (wanted[1] - produced[1])
        ki = (g.xy_vel_i, g.xy_vel_i, g.z_vel_i)
        for i in range(3):
            self.vel_int[i] += ki[i] * vel_err[i] * dt
        gravity = self.vehicle.gravity
        self.vel_int[2] = max(-gravity, min(gravity, self.vel_int[2]))

    # ------------------------------------------------------------------ mc_att_control

    def _attitude_loop(self, state: VehicleEstimate, q_d: Quaternion,
                       rate_ff: Vector3) -> Vector3:
        """Step 4: body rate setpoint [rad/s] towards attitude ``q_d``, with the body-rate
        feed-forward ``rate_ff`` (the setpoint's yaw rate, or an attitude setpoint's rates)."""
        g = self.gains
        e = attitude_error(state.attitude, q_d, g.yaw_weight)
        # PX4 divides the yaw gain by the weight, so MC_YAW_P is the small-error heading gain
        # (a zero weight leaves no heading error to scale).
        yaw_gain = g.yaw_p / g.yaw_weight if g.yaw_weight > 1e-4 else g.yaw_p
        gain = (g.roll_p, g.pitch_p, yaw_gain)
        limit = (g.roll_rate_max, g.pitch_rate_max, g.yaw_rate_max)
        return tuple(  # type: ignore[return-value]
            max(-lim, min(lim, k * ei + ff))
            for k, ei, ff, lim in zip(gain, e, rate_ff, limit, strict=True))

    # ------------------------------------------------------------------ mc_rate_control

    def _rate_loop(self, state: VehicleEstimate, rate_sp: Vector3, dt: float,
                   step: float) -> Vector3:
        """Step 5: body torque [N m] = J (rate PID [rad/s^2]) + Omega x J Omega; the integrator
        and the D term's low-pass advance by ``step`` (the module docstring)."""
        g = self.gains
        kp = (g.roll_rate_p, g.pitch_rate_p, g.yaw_rate_p)
        ki = (g.roll_rate_i, g.pitch_rate_i, g.yaw_rate_i)
        kd = (g.roll_rate_d, g.pitch_rate_d, g.yaw_rate_d)
        limit = (g.roll_rate_int_lim, g.pitch_rate_int_lim, g.yaw_rate_int_lim)
        rates = state.angular_rate
        rate_dot = self.rate_dot.update(rates, dt, g.rate_deriv_cutoff, step)
        err = [s - r for s, r in zip(rate_sp, rates, strict=True)]
        alpha = [kp[i] * err[i] + self.rate_int[i] - kd[i] * rate_dot[i] for i in range(3)]
        positive, negative = self._saturated
        for i in range(3):
            e = min(err[i], 0.0) if positive[i] else err[i]
            e = max(e, 0.0) if negative[i] else e
            i_factor = max(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
            self.rate_int[i] = max(-limit[i], min(limit[i],
                                                  self.rate_int[i] + i_factor * ki[i] * e * step))
        j = self.vehicle.inertia
        p, q, r = rates
        jw = (j[0] * p, j[1] * q, j[2] * r)
        gyro = (q * jw[2] - r * jw[1], r * jw[0] - p * jw[2], p * jw[1] - q * jw[0])
        return tuple(j[i] * alpha[i] + gyro[i] for i in range(3))  # type: ignore[return-value]

    def _note_saturation(self, torque: Vector3, omega: Sequence[float]) -> None:
        """Per axis, whether the limited rotors give less (positive) or more (negative) torque
        than asked: the next tick's rate integrator does not push further that way (PX4 gets
        these flags from its control allocator)."""
        _, *applied = rotor_wrench(self.vehicle, omega)  # type: ignore[arg-type]
        tol = 1e-9
        self._saturated = (
            tuple(a < c - tol for a, c in zip(applied, torque, strict=True)),  # type: ignore
            tuple(a > c + tol for a, c in zip(applied, torque, strict=True)),
        )
