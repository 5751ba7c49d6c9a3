"""6-DOF rigid-body dynamics of the quadrotor, Eq. 2 and Eq. 4 of Zhao et al. (2020), with a
ground, integrated by fixed-step RK4.

Frames are the paper's (see :mod:`sitl.common.frames`): world NWU (z up), body FLU.
Attitude is a unit quaternion rather than the Euler angles of Eq. 3: the same kinematics
without the singularity at theta = +-90 deg (Eq. 3 is recovered by converting).
The gyroscopic term is -J^-1 (Omega x J Omega) (Eq. 8); Eq. 4's printed signs are a typesetting
slip (DESIGN.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.common.airframe import VehicleParams
from sitl.common.frames import Quaternion, Vector3, quaternion_from_euler, rotate


@dataclass
class RigidBodyState:
    position: Vector3  # world NWU [m]
    velocity: Vector3  # world NWU [m/s]
    attitude: Quaternion  # body FLU -> world NWU
    angular_rate: Vector3  # body FLU [rad/s]

    def as_list(self) -> list[float]:
        return [*self.position, *self.velocity, *self.attitude, *self.angular_rate]

    @staticmethod
    def from_list(s: list[float]) -> RigidBodyState:
        return RigidBodyState(
            (s[0], s[1], s[2]), (s[3], s[4], s[5]), (s[6], s[7], s[8], s[9]), (s[10], s[11], s[12])
        )

    @staticmethod
    def from_euler(
        position: Vector3, velocity: Vector3, euler: Vector3, angular_rate: Vector3
    ) -> RigidBodyState:
        return RigidBodyState(position, velocity, quaternion_from_euler(*euler), angular_rate)


@dataclass(frozen=True)
class Wrench:
    """Rotor lift along body z and body torques (Eq. 1), plus external disturbances and the wind
    the drag term of Eq. 2 acts against."""

    lift: float  # U_L [N]
    torque: Vector3  # tau [N m], body
    disturbance_force: Vector3  # F_d [N], world
    disturbance_torque: Vector3  # tau_d [N m], body
    wind: Vector3 = (0.0, 0.0, 0.0)  # air-mass velocity [m/s], world


def derivative(s: list[float], v: VehicleParams, w: Wrench) -> list[float]:
    """d/dt of the 13-element state list [p, v, q, omega] (Eq. 2, Eq. 4, quaternion kinematics).

    Eq. 2's drag acts on the velocity relative to the air, -k_t (v - v_wind); without wind
    that is -k_t v, bit for bit."""
    vx, vy, vz = s[3], s[4], s[5]
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    p, q, r = s[10], s[11], s[12]
    m, kt = v.mass, v.drag_coefficient
    # Eq. 2: thrust direction R e_z = third column of the rotation matrix.
    tx = 2 * (qx * qz + qw * qy)
    ty = 2 * (qy * qz - qw * qx)
    tz = 1 - 2 * (qx * qx + qy * qy)
    fdx, fdy, fdz = w.disturbance_force
    wx, wy, wz = w.wind
    ax = (w.lift * tx - kt * (vx - wx) + fdx) / m
    ay = (w.lift * ty - kt * (vy - wy) + fdy) / m
    az = (w.lift * tz - kt * (vz - wz) + fdz) / m - v.gravity
    # q_dot = 0.5 q (x) (0, omega)
    dqw = 0.5 * (-qx * p - qy * q - qz * r)
    dqx = 0.5 * (qw * p + qy * r - qz * q)
    dqy = 0.5 * (qw * q + qz * p - qx * r)
    dqz = 0.5 * (qw * r + qx * q - qy * p)
    # Eq. 4 / Eq. 8: J omega_dot = tau + tau_d - omega x (J omega)
    jx, jy, jz = v.jx, v.jy, v.jz
    tau_x, tau_y, tau_z = w.torque
    tdx, tdy, tdz = w.disturbance_torque
    dp = (tau_x + tdx - (jz - jy) * q * r) / jx
    dq = (tau_y + tdy - (jx - jz) * r * p) / jy
    dr = (tau_z + tdz - (jy - jx) * p * q) / jz
    return [vx, vy, vz, ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr]


def _add(s: list[float], k: list[float], h: float) -> list[float]:
    return [a + h * b for a, b in zip(s, k, strict=True)]


def rk4_step(
    s: list[float], dt: float, v: VehicleParams, wrench_at: tuple[Wrench, Wrench, Wrench]
) -> list[float]:
    """One classic RK4 step; ``wrench_at`` gives the wrench at t, t + dt/2 and t + dt
    (rotor commands are held, disturbances are time-varying)."""
    w0, wh, w1 = wrench_at
    k1 = derivative(s, v, w0)
    k2 = derivative(_add(s, k1, dt / 2), v, wh)
    k3 = derivative(_add(s, k2, dt / 2), v, wh)
    k4 = derivative(_add(s, k3, dt), v, w1)
    out = [
        a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)
    ]
    n = math.sqrt(out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2)
    out[6], out[7], out[8], out[9] = out[6] / n, out[7] / n, out[8] / n, out[9] / n
    return out


class RigidBody:
    """The vehicle's true motion, with a ground at z = 0.

    On the ground the vehicle rests (no motion, no rotation) until the vertical force of lift and
    disturbance exceeds its weight; it never goes below z = 0 (touching down stops it).
    """

    def __init__(self, vehicle: VehicleParams, state: RigidBodyState) -> None:
        self.vehicle = vehicle
        self._s = state.as_list()
        self.on_ground = state.position[2] <= 0.0 and state.velocity[2] <= 0.0
        if self.on_ground:
            self._rest()

    @property
    def state(self) -> RigidBodyState:
        return RigidBodyState.from_list(self._s)

    def acceleration(self, wrench: Wrench) -> Vector3:
        """World acceleration [m/s^2] under ``wrench`` (zero while resting on the ground)."""
        if self.on_ground and not self._lifts_off(wrench):
            return (0.0, 0.0, 0.0)
        d = derivative(self._s, self.vehicle, wrench)
        return (d[3], d[4], d[5])

    def step(self, dt: float, wrench_at: tuple[Wrench, Wrench, Wrench]) -> None:
        """Advance by ``dt`` seconds with the wrench at t, t + dt/2, t + dt."""
        if self.on_ground:
            if not self._lifts_off(wrench_at[0]):
                return
            self.on_ground = False
        self._s = rk4_step(self._s, dt, self.vehicle, wrench_at)
        if self._s[2] < 0.0:
            self._s[2] = 0.0
            self.on_ground = True
            self._rest()

    def _lifts_off(self, w: Wrench) -> bool:
        tz = rotate(self._s[6:10], (0.0, 0.0, 1.0))[2]
        return w.lift * tz + w.disturbance_force[2] > self.vehicle.mass * self.vehicle.gravity

    def _rest(self) -> None:
        self._s[3:6] = [0.0, 0.0, 0.0]
        self._s[10:13] = [0.0, 0.0, 0.0]
