"""The offboard follower: a jerk-limited setpoint that follows streamed targets.

An offboard client streams targets (SET_POSITION_TARGET_LOCAL_NED) that may jump by metres, but
the controller needs a smooth position, velocity and acceleration within the flight envelope
(the position law feeds p_d'' forward, Zhao et al. 2020, Eq. 21, and the attitude reference
follows from it, Eq. 7). So whenever the target changes, the follower plans a move per axis from
its current position, velocity and acceleration to the target
(:class:`autopilot.navigation.smoothing.AxisMove`: jerk-limited, within MPC_ACC_HOR,
MPC_ACC_UP_MAX / _DOWN_MAX, MPC_JERK_AUTO, MPC_XY_VEL_MAX and the climb and descent limits,
ending at rest on the target, or moving with it if it has a velocity) and samples it in closed
form until the next change. A velocity-only target is reached the same way without the
position part. The horizontal limits are shared out along the direction of the move, so a move
from rest is a straight line. The yaw turns at a limited rate. PX4 does not smooth offboard
setpoints (its position controller and tilt limit take the step); here they are smoothed like
every other setpoint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from autopilot.navigation.smoothing import (
    AxisMove,
    AxisProfile,
    Limits,
    axis_vectors,
    brake,
    horizontal_shares,
)
from sitl_common.quaternions import Vector3, wrap_pi
from sitl_common.setpoints import Setpoint

YAW_GAIN = 2.0  # 1/s: yaw rate per rad of heading error (then limited to MPC_YAWRAUTO_MAX)


def _vector3(v: Sequence[float]) -> Vector3:
    """A 3-vector given as any sequence (a list, an array) as a tuple, to compare and keep."""
    x, y, z = v
    return (x, y, z)


class TargetFollower:
    """Follows a position (possibly moving) or a velocity target within ``limits``.

    ``sample`` must be called with non-decreasing times; sampling again at the same time
    returns the same setpoint (the land detector, telemetry and the controller may all read it
    in one tick).
    """

    def __init__(self, start: Setpoint, limits: Limits) -> None:
        self.limits = limits
        self.duration = math.inf
        self.yaw = self.target_yaw = start.yaw
        self._target: tuple[Vector3 | None, Vector3] = (start.position, (0.0, 0.0, 0.0))
        self._last = start  # the setpoint at time _t
        self._t: float | None = None
        self._plan: tuple[float, tuple[AxisMove | AxisProfile, ...]] | None = None
        self._pending = True  # the target changed: plan from the next sample

    def set_target(self, position: Vector3 | None, yaw: float,
                   velocity: Vector3 = (0.0, 0.0, 0.0)) -> None:
        """Follow ``position`` moving at ``velocity`` (position None: fly ``velocity``), and
        turn the shortest way to ``yaw``."""
        target = (None if position is None else _vector3(position), _vector3(velocity))
        if target != self._target:
            self._target, self._pending = target, True
        self.target_yaw = self.yaw + wrap_pi(yaw - self.yaw)

    def follow_as(self, other: TargetFollower) -> None:
        """Follow ``other``'s target and yaw (a follower restarted from a newer state)."""
        position, velocity = other._target
        self.set_target(position, other.target_yaw, velocity)

    @property
    def target(self) -> Vector3 | None:
        """The position target (None while following a velocity)."""
        return self._target[0]

    def sample(self, t: float) -> Setpoint:
        """The setpoint at ``t``."""
        if t == self._t:
            return self._last
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        if self._pending:
            self._replan(t, self._last)
        assert self._plan is not None
        start, axes = self._plan
        states = [axis.sample(t - start) for axis in axes]
        yaw_rate = self._turn(dt)
        self._last = Setpoint(*axis_vectors(states), wrap_pi(self.yaw), yaw_rate)
        return self._last

    def _turn(self, dt: float) -> float:
        """Advance the yaw by ``dt`` towards the target yaw; the yaw rate."""
        error = self.target_yaw - self.yaw
        rate = max(-self.limits.yaw_rate, min(self.limits.yaw_rate, YAW_GAIN * error))
        self.yaw += rate * dt
        if (self.target_yaw - self.yaw) * error <= 0.0:  # never overshoot the heading
            self.yaw, rate = self.target_yaw, 0.0
        return rate

    def _replan(self, t: float, now: Setpoint) -> None:
        """Plan the move from the setpoint ``now`` to the target, one profile per axis."""
        lim = self.limits
        position, velocity = self._target
        p, v, a = now.position, now.velocity, now.acceleration
        if position is None:
            goal = within_speeds(velocity, lim)
            direction = (goal[0] - v[0], goal[1] - v[1])
            sx, sy = horizontal_shares(direction)
            axes: tuple[AxisMove | AxisProfile, ...] = (
                AxisProfile.plan(p[0], v[0], a[0], goal[0], lim.jerk * sx, lim.acc_hor * sx,
                                 lim.acc_hor * sx),
                AxisProfile.plan(p[1], v[1], a[1], goal[1], lim.jerk * sy, lim.acc_hor * sy,
                                 lim.acc_hor * sy),
                AxisProfile.plan(p[2], v[2], a[2], goal[2], lim.jerk, lim.acc_up, lim.acc_down),
            )
        else:
            sx, sy = horizontal_shares(_effort(now, position, lim))
            speed, acc, jerk = lim.speed_hor, lim.acc_hor, lim.jerk
            axes = (
                AxisMove.plan(p[0], v[0], a[0], position[0], velocity[0], speed * sx,
                              speed * sx, jerk * sx, acc * sx, acc * sx),
                AxisMove.plan(p[1], v[1], a[1], position[1], velocity[1], speed * sy,
                              speed * sy, jerk * sy, acc * sy, acc * sy),
                AxisMove.plan(p[2], v[2], a[2], position[2], velocity[2], lim.speed_up,
                              lim.speed_down, jerk, lim.acc_up, lim.acc_down),
            )
        self._plan, self._pending = (t, axes), False


def _effort(now: Setpoint, target: Vector3, limits: Limits) -> tuple[float, float]:
    """How far each horizontal axis has to go: to the target, plus the way it needs to stop
    first. Sharing the limits by it gives a move from rest a straight line."""
    stops = [axis.sample(axis.duration)[0] for axis in brake(now, limits)[:2]]
    p = now.position
    return (abs(target[0] - p[0]) + abs(stops[0] - p[0]),
            abs(target[1] - p[1]) + abs(stops[1] - p[1]))


def within_speeds(v: Vector3, limits: Limits) -> Vector3:
    """``v`` scaled down (direction kept) until it keeps MPC_XY_VEL_MAX horizontally and
    MPC_Z_VEL_MAX_UP / _DN vertically."""
    scale = 1.0
    horizontal = math.hypot(v[0], v[1])
    if horizontal > limits.speed_hor:
        scale = limits.speed_hor / horizontal
    vertical_limit = limits.speed_up if v[2] > 0 else limits.speed_down
    if abs(v[2]) * scale > vertical_limit:
        scale = vertical_limit / abs(v[2])
    return (v[0] * scale, v[1] * scale, v[2] * scale)
