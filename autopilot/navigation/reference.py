"""A critically damped reference filter: the setpoint source for hold and offboard targets.

A target jumps when a ground station sends one, but the controller needs a smooth position,
velocity and acceleration (the position law feeds p_d'' forward, Zhao et al. 2020, Eq. 21).
The filter p'' = w^2 (target - p) + 2 w (target' - p') follows the target without overshoot,
starting from the motion the vehicle has, so a hold brakes from the current velocity.
"""

from __future__ import annotations

import math

from autopilot.navigation.setpoint import Setpoint
from sitl.common.frames import Vector3, wrap_pi


class ReferenceFilter:
    """Critically damped second-order reference: follows a target with smooth position,
    velocity and acceleration (natural frequency ``omega``), starting from a given motion.

    It is integrated as it is sampled, one step per new time: ``sample`` must be called with
    non-decreasing times, and sampling again at the same time returns the same setpoint (so
    the land detector, telemetry and the controller may all read it in one tick).
    """

    def __init__(self, position: Vector3, velocity: Vector3, yaw: float, omega: float = 1.2):
        self.p, self.v = list(position), list(velocity)
        self.target, self.target_velocity = list(position), [0.0, 0.0, 0.0]
        self.yaw = self.target_yaw = yaw
        self.omega = omega
        self.duration = math.inf
        self._t: float | None = None
        self._last: Setpoint | None = None  # the setpoint at time _t

    def set_target(self, position: Vector3, yaw: float, velocity: Vector3 = (0.0, 0.0, 0.0)):
        """Follow ``position`` (moving at ``velocity``) and turn the shortest way to ``yaw``."""
        self.target, self.target_velocity = list(position), list(velocity)
        self.target_yaw = self.yaw + wrap_pi(yaw - self.yaw)

    def sample(self, t: float) -> Setpoint:
        """Advance the filter to ``t`` (explicit Euler) and return its setpoint."""
        if t == self._t and self._last is not None:
            return self._last
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        w = self.omega
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            # moving target: the filter tracks target + target_velocity * t
            self.target[i] += self.target_velocity[i] * dt
            acc[i] = w * w * (self.target[i] - self.p[i]) + 2 * w * (self.target_velocity[i]
                                                                      - self.v[i])
            self.v[i] += acc[i] * dt
            self.p[i] += self.v[i] * dt
        yaw_rate = 2.0 * (self.target_yaw - self.yaw)
        self.yaw += yaw_rate * dt
        self._last = Setpoint(tuple(self.p), tuple(self.v), tuple(acc),  # type: ignore[arg-type]
                              self.yaw, yaw_rate)
        return self._last
