"""The Follow Me mode's flight task: keep a distance, an angle and a height from a moving target
(FOLLOW_TARGET messages), facing it, as PX4's FlightTaskAutoFollowTarget (PX4 1.13+).

The target: :class:`TargetEstimate` filters the FOLLOW_TARGET positions (and velocities, when
given) with an alpha-beta filter whose gains come from FLW_TGT_RS, as PX4's TargetEstimator
derives its gains from it (PX4: "G is equivalent to 1 - responsiveness"; PX4 runs a third,
acceleration state, left out here). Between two messages the estimate moves on at its velocity.
Once no message came for ``STALE_TIMEOUT`` the target is lost: as PX4's estimator it stops
moving (velocity zeroed, position kept), so the vehicle holds its place beside where the
target was last estimated to be; the next message finds it again.

The vehicle: :class:`FollowTrajectory` puts it FLW_TGT_DST from the target at the orbit angle,
the target's course plus FLW_TGT_FA (0 in front of the target, clockwise seen from above,
180 behind, PX4's convention). The course is the target's direction of motion once it moves
faster than ``COURSE_SPEED`` and stays as it was below that; it starts at north (0), as PX4's
does at every entry to the mode. The orbit angle turns towards its setting at most at
FLW_TGT_MAX_VEL / FLW_TGT_DST rad/s (PX4's rate-limited orbit angle), so a change of angle or
course takes the vehicle round the target, not across it. Height: FLW_TGT_ALT_M 0 (2D) keeps
FLW_TGT_HT above home, 1 (2D + terrain) the same over this SITL's flat ground, 2 (3D) FLW_TGT_HT
above the target's altitude; never lower than ``MIN_HEIGHT`` above home (PX4 climbs away from
the ground below its MINIMUM_SAFETY_ALTITUDE). As PX4, the vehicle first reaches the follow
height and moves horizontally only within ``ALT_ACCEPTANCE`` of it. The yaw faces the target
once more than ``MIN_YAW_DISTANCE`` away from it.

The envelope: the point beside the target (with the target's velocity as its own, up to
``FEED_FORWARD_SHARE`` of the speed limits) is the moving target of the offboard follower
(``autopilot.navigation.reference.TargetFollower``), looked at every ``AIM_PERIOD`` and re-aimed
when it has moved off the follower's plan by ``AIM_TOLERANCE``, so every setpoint keeps
MPC_XY_VEL_MAX, MPC_ACC_HOR, MPC_JERK_AUTO and the vertical limits, and the yaw
MPC_YAWRAUTO_MAX. PX4 instead hands the raw point and the target's
velocity to its position controller after a second-order filter (1 rad/s) on the target.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from autopilot.commander.events import EventQueue
from autopilot.navigation.reference import TargetFollower, within_speeds
from autopilot.settings import FlightSettings
from sitl_common.quaternions import Vector3, wrap_pi
from sitl_common.setpoints import Setpoint

STALE_TIMEOUT = 3.0  # s without FOLLOW_TARGET before the target counts as lost (PX4: 3 s)
MIN_FUSION_INTERVAL = 0.1  # s: closer messages are not fused (PX4 throttles its fusion too)
RESPONSIVENESS_MIN = 0.1  # FLW_TGT_RS is used within [0.1, 1], as PX4's estimator clamps it
COURSE_SPEED = 1.0  # m/s: below it the course stays (PX4's speed deadzone for the course)
ALT_ACCEPTANCE = 3.0  # m: farther from the follow height, climb first (PX4's threshold)
MIN_HEIGHT = 1.0  # m above home the follow height never goes below (PX4's safety altitude)
MIN_YAW_DISTANCE = 1.0  # m: closer to the target the yaw stays (PX4's)
AIM_PERIOD = 0.1  # s between two looks at the target (the follower is re-aimed if it moved)
AIM_TOLERANCE = 0.1  # m, or m/s: a goal this close to where the follower's goal has got to,
# moving as fast as it, leaves the follower's plan as it is (a re-plan every look wobbles)
FEED_FORWARD_SHARE = 0.9  # of the envelope's speeds the target's velocity may take as
# feed-forward: the rest closes the gap to a target faster than the envelope


def filter_gains(responsiveness: float) -> tuple[float, float]:
    """The alpha-beta gains (position, velocity-from-position) for FLW_TGT_RS: a fading-memory
    filter with memory theta = sqrt(RS), so alpha = 1 - RS as in PX4 and beta = (1 - theta)^2.
    Lower RS follows the measurements more closely and filters less noise out."""
    theta = math.sqrt(min(max(responsiveness, RESPONSIVENESS_MIN), 1.0))
    return 1.0 - theta * theta, (1.0 - theta) ** 2



def flown_height(target_height: float, s: FlightSettings) -> float:
    """The height above home Follow Me flies at for a target ``target_height`` above home:
    FLW_TGT_HT above home, or above the target with FLW_TGT_ALT_M 2; never below
    MIN_HEIGHT."""
    return max(s.follow_height + (target_height if s.follow_altitude_mode == 2 else 0.0),
               MIN_HEIGHT)

class TargetEstimate:
    """The filtered target position and velocity (paper frame) from FOLLOW_TARGET messages."""

    def __init__(self) -> None:
        self.position: Vector3 | None = None  # at time ``t`` (None: no target yet)
        self.velocity: Vector3 = (0.0, 0.0, 0.0)
        self.t = 0.0  # s, commander time of the last fusion
        self.last_message = -math.inf  # s, when the last message came
        self.lost_said = False

    def measure(self, t: float, position: Vector3, velocity: Vector3 | None,
                responsiveness: float) -> None:
        """A FOLLOW_TARGET at ``t``: its position and, when the message gives one, velocity."""
        self.last_message = t
        p = self.position
        if p is None:
            self.position, self.velocity, self.t = position, velocity or (0.0, 0.0, 0.0), t
            return
        dt = t - self.t
        if dt < MIN_FUSION_INTERVAL:
            return
        alpha, beta = filter_gains(responsiveness)
        predicted = self.at(t)
        v = self.velocity
        r = [position[i] - predicted[i] for i in range(3)]
        new_v = [v[i] + beta * r[i] / dt for i in range(3)]
        if velocity is not None:  # a measured velocity pulls the estimate towards itself
            new_v = [new_v[i] + alpha * (velocity[i] - new_v[i]) for i in range(3)]
        self.position = (predicted[0] + alpha * r[0], predicted[1] + alpha * r[1],
                         predicted[2] + alpha * r[2])
        self.velocity = (new_v[0], new_v[1], new_v[2])
        self.t = t
        self.lost_said = False

    def stale(self, t: float) -> bool:
        return t - self.last_message >= STALE_TIMEOUT

    def at(self, t: float) -> Vector3:
        """The estimated position at ``t``: moved on at the estimated velocity, and stopped
        where it got to when the target was lost."""
        p, v = self.position, self.velocity
        assert p is not None
        dt = min(t, self.last_message + STALE_TIMEOUT) - self.t
        return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt)

    def moving(self, t: float) -> Vector3:
        """The estimated velocity at ``t`` (zero once lost)."""
        return (0.0, 0.0, 0.0) if self.stale(t) else self.velocity


class FollowTrajectory:
    """Follows the target of ``estimate`` from ``start`` for ever (until another mode comes).
    ``settings`` gives the parameters in force (a PARAM_SET acts at once); ``t0`` is the
    commander time of the task's start, since the estimate lives in commander time."""

    duration = math.inf

    def __init__(self, estimate: TargetEstimate, start: Setpoint, t0: float,
                 settings: Callable[[], FlightSettings], events: EventQueue) -> None:
        self.estimate = estimate
        self.t0 = t0
        self.settings = settings
        self.events = events
        self.follower = TargetFollower(start, settings().limits)
        self.course = 0.0  # rad, paper frame (counter-clockwise from north): north, as PX4
        self.orbit_angle: float | None = None  # rad, paper frame, from the target to the vehicle
        self._aimed = -math.inf  # task time of the last look at the target
        self._goal: tuple[float, Vector3, Vector3] | None = None  # the follower's: when, where
        # and moving how fast

    def sample(self, t: float) -> Setpoint:
        if t - self._aimed >= AIM_PERIOD:
            self._aim(t, t - self._aimed if math.isfinite(self._aimed) else 0.0)
            self._aimed = t
        return self.follower.sample(t)

    def _aim(self, t: float, dt: float) -> None:
        """Point the follower at the place beside the target (or hold, with no target yet)."""
        s = self.settings()
        f = self.follower
        f.limits = s.limits
        est, now = self.estimate, self.t0 + t
        if est.position is None:
            return  # no target yet: the follower holds where the task started
        if est.stale(now) and not est.lost_said:
            est.lost_said = True
            self.events.warning("Follow target lost: holding")
        target, v = est.at(now), est.moving(now)
        if math.hypot(v[0], v[1]) >= COURSE_SPEED:
            self.course = math.atan2(v[1], v[0])
        angle = self._turn(wrap_pi(self.course - s.follow_angle), dt, s)
        here = f.sample(t).position  # the setpoint being flown, close to the vehicle
        height = flown_height(target[2], s)
        d = s.follow_distance
        goal: Vector3 = (target[0] + d * math.cos(angle), target[1] + d * math.sin(angle),
                         height)
        velocity: Vector3 = (v[0], v[1], v[2] if s.follow_altitude_mode == 2 else 0.0)
        if abs(height - here[2]) > ALT_ACCEPTANCE:  # reach the follow height first, as PX4
            goal, velocity = (here[0], here[1], height), (0.0, 0.0, 0.0)
        dx, dy = target[0] - here[0], target[1] - here[1]
        yaw = math.atan2(dy, dx) if math.hypot(dx, dy) > MIN_YAW_DISTANCE else f.target_yaw
        lim = s.limits
        share = replace(lim, speed_hor=FEED_FORWARD_SHARE * lim.speed_hor,
                        speed_up=FEED_FORWARD_SHARE * lim.speed_up,
                        speed_down=FEED_FORWARD_SHARE * lim.speed_down)
        velocity = within_speeds(velocity, share)
        if self._goal is not None and self._steady(t, goal, velocity):
            f.set_target(f.target, yaw, self._goal[2])  # the same goal: only the yaw turns
            return
        self._goal = (t, goal, velocity)
        f.set_target(goal, yaw, velocity)

    def _steady(self, t: float, goal: Vector3, velocity: Vector3) -> bool:
        """The follower's goal, moved on at its velocity to ``t``, is within AIM_TOLERANCE of
        ``goal`` and moves within AIM_TOLERANCE of ``velocity``."""
        assert self._goal is not None
        t0, p, v = self._goal
        moved = (p[0] + v[0] * (t - t0), p[1] + v[1] * (t - t0), p[2] + v[2] * (t - t0))
        return math.dist(moved, goal) < AIM_TOLERANCE and math.dist(v, velocity) < AIM_TOLERANCE

    def _turn(self, setting: float, dt: float, s: FlightSettings) -> float:
        """The orbit angle, turned towards ``setting`` at most FLW_TGT_MAX_VEL / FLW_TGT_DST
        rad/s (the first one is the setting itself)."""
        if self.orbit_angle is None:
            self.orbit_angle = setting
            return setting
        step = s.follow_max_speed / s.follow_distance * dt
        error = wrap_pi(setting - self.orbit_angle)
        self.orbit_angle = wrap_pi(self.orbit_angle + max(-step, min(step, error)))
        return self.orbit_angle

