"""Turn navigation targets into a smooth, time-parameterised trajectory in the paper frame.

Path design (and why):

* Straight legs between waypoints, stopping at each one, as PX4 multicopters fly missions.
  A rest-to-rest leg never overshoots a corner, passes exactly through every waypoint (so
  MISSION_ITEM_REACHED times are exact and the acceptance radius needs no modelling), and
  every leg can be planned alone in closed form: no optimiser, no look-ahead.
* Along each leg the speed follows a smoothed trapezoid: a quintic-smoothstep ramp up to the
  leg speed, a cruise, and the mirrored ramp down. Position, velocity, acceleration and even
  jerk are continuous, which matters because the controller uses acceleration feed-forward
  and derives the attitude from it. A single minimum-jerk quintic over the whole leg would be
  as smooth but never cruises (its peak speed is 1.875x its mean), so long legs would be
  almost twice as slow for the same speed limit.
* The leg speed is the mission cruise speed (changed by DO_CHANGE_SPEED), capped by the
  climb/descent limits for its vertical part; the ramps are sized so the acceleration peak
  equals ``max_acceleration``; short legs simply peak below the cruise speed.
* Yaw moves along the shortest way with the same smoothstep over the leg's duration; a leg is
  stretched (flown slower) if the turn would otherwise exceed ``max_yaw_rate``.

Targets (``autopilot.navigation.targets``, all local): a Waypoint is flown to and held; a
Takeoff climbs vertically from the current position; a Land flies over its point (if given)
and descends vertically to z = 0, the last ``land_slow_altitude`` at ``land_speed``; a Return
climbs to ``rtl_altitude`` if lower, flies over home and lands; a ChangeSpeed applies to the
legs after it. A target's yaw is honoured; without one the vehicle faces along horizontal legs
and keeps its yaw otherwise. Mission items become targets in ``autopilot.mission.targets``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from autopilot.navigation.setpoint import Setpoint
from autopilot.navigation.targets import (
    ChangeSpeed,
    Hold,
    Land,
    NavTarget,
    Return,
    SpeedKind,
    Takeoff,
    Waypoint,
)
from sitl.common.frames import wrap_pi

# Peak of the smoothstep's slope: a ramp changing speed by dv in time T peaks at 1.875 dv / T.
_PEAK = 1.875
_EPS = 1e-9
_FACE_ALONG_MIN = 1.0  # m; shorter horizontal legs keep the yaw instead of facing along them


def _smoothstep(u: float) -> tuple[float, float, float]:
    """Quintic smoothstep 10u^3 - 15u^4 + 6u^5 on [0, 1] and its first two derivatives."""
    return (
        u**3 * (10.0 - 15.0 * u + 6.0 * u * u),
        30.0 * u * u * (1.0 - u) ** 2,
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )


def _smoothstep_integral(u: float) -> float:
    """Integral of the smoothstep from 0 to u (distance covered during a speed ramp)."""
    return u**4 * (2.5 - 3.0 * u + u * u)


@dataclass(frozen=True)
class LegProfile:
    """Rest-to-rest distance profile along a straight leg: ramp up, cruise, ramp down."""

    length: float  # m
    speed: float  # cruise speed reached on this leg, m/s
    ramp: float  # duration of each speed ramp, s
    duration: float  # s

    @classmethod
    def fit(
        cls, length: float, max_speed: float, max_acceleration: float, min_duration: float = 0.0
    ) -> LegProfile:
        """Fastest profile within the limits that lasts at least ``min_duration``."""
        if length < _EPS:
            return cls(0.0, 0.0, 0.0, min_duration)
        ramp_per_speed = _PEAK / max_acceleration
        # Both ramps together cover ramp_per_speed * speed^2; short legs never reach max_speed.
        speed = min(max_speed, math.sqrt(length / ramp_per_speed))
        ramp = ramp_per_speed * speed
        duration = ramp + length / speed
        if min_duration > duration:
            # Same shape, slowed down in time: speed / c, acceleration / c^2.
            scale = min_duration / duration
            speed, ramp, duration = speed / scale, ramp * scale, min_duration
        return cls(length, speed, ramp, duration)

    def sample(self, t: float) -> tuple[float, float, float]:
        """Distance, speed and acceleration along the leg ``t`` seconds after its start."""
        if self.length == 0.0:
            return 0.0, 0.0, 0.0
        t = min(max(t, 0.0), self.duration)
        v, ramp = self.speed, self.ramp
        if t < ramp:
            u = t / ramp
            q, dq, _ = _smoothstep(u)
            return v * ramp * _smoothstep_integral(u), v * q, v / ramp * dq
        if t > self.duration - ramp:
            u = (self.duration - t) / ramp
            q, dq, _ = _smoothstep(u)
            return self.length - v * ramp * _smoothstep_integral(u), v * q, -v / ramp * dq
        return v * ramp / 2.0 + v * (t - ramp), v, 0.0


@dataclass(frozen=True, eq=False)
class Segment:
    """One piece of the trajectory flown for mission item ``seq`` between ``start`` and ``end``.

    It is a straight leg (or a hold, if ``origin`` equals ``target``) with a smooth yaw change.
    """

    start: float  # s
    end: float  # s
    seq: int
    origin: np.ndarray  # paper frame, m
    target: np.ndarray  # paper frame, m
    yaw: float  # yaw at start, rad
    yaw_change: float  # rad, shortest way
    profile: LegProfile

    def sample(self, t: float) -> Setpoint:
        """Setpoint at absolute time ``t`` (clamped to the segment)."""
        distance, speed, accel = self.profile.sample(t - self.start)
        length = self.profile.length
        direction = (self.target - self.origin) / length if length > 0 else np.zeros(3)
        duration = self.end - self.start
        yaw, yaw_rate = self.yaw, 0.0
        if duration > 0:
            q, dq, _ = _smoothstep(min(max((t - self.start) / duration, 0.0), 1.0))
            yaw += self.yaw_change * q
            yaw_rate = self.yaw_change * dq / duration
        return Setpoint(
            position=_vec(self.origin + distance * direction),
            velocity=_vec(speed * direction),
            acceleration=_vec(accel * direction),
            yaw=wrap_pi(yaw),
            yaw_rate=yaw_rate,
        )


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    """numpy 3-vector to a tuple of floats."""
    return (float(v[0]), float(v[1]), float(v[2]))


class WaypointTrajectory:
    """Trajectory through a mission: consecutive segments, then the final setpoint at rest."""

    def __init__(self, segments: Sequence[Segment], position: np.ndarray, yaw: float) -> None:
        """Chain ``segments``; ``position``/``yaw`` is where the vehicle is after the last."""
        self.segments = tuple(segments)
        self.duration = self.segments[-1].end if self.segments else 0.0
        self._starts = [segment.start for segment in self.segments]
        self._final = Setpoint(_vec(position), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), wrap_pi(yaw), 0.0)

    def sample(self, t: float) -> Setpoint:
        """Setpoint at time ``t`` s after the mission start."""
        if t >= self.duration or not self.segments:
            return self._final
        index = max(bisect.bisect_right(self._starts, t) - 1, 0)
        return self.segments[index].sample(t)

    def item_reached_times(self) -> list[tuple[int, float]]:
        """(seq, time) at which each item is complete, in mission order, for MISSION_ITEM_REACHED.

        Like PX4, an item with a hold time counts as reached when the hold is over.
        """
        reached: dict[int, float] = {}
        for segment in self.segments:
            reached[segment.seq] = segment.end
        return list(reached.items())


class _Builder:
    """Appends segments while tracking the time, position, yaw and speeds after the last one."""

    def __init__(
        self,
        position: np.ndarray,
        yaw: float,
        cruise_speed: float,
        climb_speed: float,
        descent_speed: float,
        max_speed: float,
        max_acceleration: float,
        max_yaw_rate: float,
    ) -> None:
        """Start at rest at ``position`` with ``yaw``."""
        self.segments: list[Segment] = []
        self.time = 0.0
        self.position = position
        self.yaw = yaw
        self.defaults = (cruise_speed, climb_speed, descent_speed)
        self.cruise_speed, self.climb_speed, self.descent_speed = self.defaults
        self.max_speed = max_speed
        self.max_acceleration = max_acceleration
        self.max_yaw_rate = max_yaw_rate

    def move(
        self,
        seq: int,
        target: np.ndarray,
        yaw: float | None = None,
        speed: float = math.inf,
        min_duration: float = 0.0,
    ) -> None:
        """Fly straight to ``target`` (rest to rest), turning to ``yaw`` (None: keep it)."""
        delta = target - self.position
        length = float(np.linalg.norm(delta))
        limit = min(speed, self.cruise_speed, self.max_speed)
        if length > _EPS:
            climb = float(delta[2]) / length
            if climb > _EPS:
                limit = min(limit, self.climb_speed / climb)
            elif climb < -_EPS:
                limit = min(limit, self.descent_speed / -climb)
        yaw_change = 0.0 if yaw is None else wrap_pi(yaw - self.yaw)
        min_duration = max(min_duration, _PEAK * abs(yaw_change) / self.max_yaw_rate)
        profile = LegProfile.fit(length, limit, self.max_acceleration, min_duration)
        end = self.time + profile.duration
        self.segments.append(
            Segment(self.time, end, seq, self.position, target, self.yaw, yaw_change, profile)
        )
        self.time, self.position, self.yaw = end, target, wrap_pi(self.yaw + yaw_change)

    def hold(self, seq: int, duration: float) -> None:
        """Stay where the vehicle is for ``duration`` s (zero: just mark the item reached)."""
        self.move(seq, self.position, min_duration=duration)

    def facing(self, target: np.ndarray) -> float | None:
        """Yaw that faces along a horizontal leg to ``target``; None for short or vertical legs."""
        dx, dy = target[0] - self.position[0], target[1] - self.position[1]
        return math.atan2(dy, dx) if math.hypot(dx, dy) >= _FACE_ALONG_MIN else None

    def change_speed(self, change: ChangeSpeed) -> None:
        """Apply a speed change to the following legs (speed None: back to the default)."""
        default_cruise, default_climb, default_descent = self.defaults
        if change.kind is SpeedKind.CLIMB:
            self.climb_speed = default_climb if change.speed is None else change.speed
        elif change.kind is SpeedKind.DESCENT:
            self.descent_speed = default_descent if change.speed is None else change.speed
        else:
            self.cruise_speed = default_cruise if change.speed is None else change.speed


def plan_trajectory(
    targets: Sequence[NavTarget],
    start_position: Sequence[float],
    start_yaw: float,
    cruise_speed: float = 5.0,
    *,
    max_speed: float = 12.0,
    max_acceleration: float = 3.0,
    climb_speed: float = 3.0,
    descent_speed: float = 1.5,
    land_speed: float = 0.7,
    land_slow_altitude: float = 2.0,
    rtl_altitude: float = 15.0,
    max_yaw_rate: float = math.radians(45.0),
) -> WaypointTrajectory:
    """Plan the trajectory that flies ``targets`` from rest at ``start_position``/``start_yaw``.

    Paper frame, origin at home: positions in m, yaw in rad; speeds in m/s, acceleration in
    m/s^2, altitudes in m above home.
    """
    builder = _Builder(
        np.asarray(start_position, dtype=float),
        start_yaw,
        cruise_speed,
        climb_speed,
        descent_speed,
        max_speed,
        max_acceleration,
        max_yaw_rate,
    )

    def land(seq: int, yaw: float | None) -> None:
        """Descend vertically to z = 0, the last metres at the land speed."""
        x, y, z = builder.position
        if z > land_slow_altitude:
            builder.move(seq, np.array([x, y, land_slow_altitude]), yaw)
            yaw = None
        builder.move(seq, np.array([x, y, 0.0]), yaw, speed=land_speed)

    for target in targets:
        seq = target.seq
        match target:
            case Takeoff():
                x, y, _ = builder.position
                builder.move(seq, np.array([x, y, target.altitude]), target.yaw)
            case Waypoint():
                point = np.asarray(target.position, dtype=float)
                yaw = target.yaw if target.yaw is not None else builder.facing(point)
                builder.move(seq, point, yaw)
                if target.hold > 0:
                    builder.hold(seq, target.hold)
            case Land():
                if target.over is not None:
                    point = np.array([*target.over, builder.position[2]])
                    builder.move(seq, point, builder.facing(point))
                land(seq, target.yaw)
            case Return():
                x, y, z = builder.position
                if z < rtl_altitude:
                    builder.move(seq, np.array([x, y, rtl_altitude]))
                point = np.array([0.0, 0.0, max(z, rtl_altitude)])
                builder.move(seq, point, builder.facing(point))
                land(seq, None)
            case ChangeSpeed():
                builder.change_speed(target)
                builder.hold(seq, 0.0)
            case Hold():
                builder.hold(seq, target.seconds)
    return WaypointTrajectory(builder.segments, builder.position, builder.yaw)
