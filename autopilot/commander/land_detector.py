"""Landing detection: whether the vehicle rests on the ground, and the landed state ground
stations show (EXTENDED_SYS_STATE: on ground, taking off, in the air, landing).

Like PX4's land detector it works from the vehicle's motion and is told by the commander when
a climb-out has just started, since a vehicle whose rotors are still spinning up rests on the
ground without having landed. It has hysteresis, as PX4's has (there in time): landed means
low (below GROUND_HEIGHT) and nearly still; taken off means higher than TAKEOFF_HEIGHT. So the
drop of the last centimetres when the rotors go to idle at touchdown, or a bounce, is not a
takeoff, and "Landing detected" / "Takeoff detected" come once per touchdown and liftoff.
Taking off and landing are read from the setpoint, as PX4 reads them from the navigator's
setpoint type: climbing out after leaving the ground, or on the final descent of a trajectory
that ends on the ground (the commander says when that has begun).

Coming to rest tilted more than LEVEL_TILT (on its side, upside down) is being on the ground
after a crash, not a landing: ``crashed`` says so, and the commander reports a crash instead
of "Landing detected" (it is on the ground all the same, and is disarmed as a landed one is).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import Enum

from autopilot.estimation.interface import VehicleEstimate
from sitl_common.setpoints import Setpoint

GROUND_HEIGHT = 0.05  # m: below this height above home the vehicle can be on the ground
REST_SPEED = 0.3  # m/s: ... if it is also slower than this
TAKEOFF_HEIGHT = 0.15  # m: a landed vehicle has taken off once it is higher than this
CLIMB_SPEED = 0.1  # m/s: a setpoint climbing or descending faster than this takes off or lands
LEVEL_TILT = math.radians(30.0)  # at rest tilted more than this: on the ground after a crash
COS_LEVEL_TILT = math.cos(LEVEL_TILT)


class LandedState(Enum):
    """On the ground, taking off, in the air or landing (the ground-station face sends it as
    EXTENDED_SYS_STATE's MAV_LANDED_STATE, ``autopilot.gcs.telemetry``)."""

    ON_GROUND = "on ground"
    IN_AIR = "in air"
    TAKEOFF = "taking off"
    LANDING = "landing"


# The states as module names: the detector answers one every tick, and an enum member read
# through its class costs three times a global's lookup.
ON_GROUND, IN_AIR, TAKEOFF, LANDING = (LandedState.ON_GROUND, LandedState.IN_AIR,
                                       LandedState.TAKEOFF, LandedState.LANDING)


class LandDetector:
    """Landed or flying, and the landed state, updated once per control tick."""

    def __init__(self) -> None:
        self.landed = True  # the vehicle starts on the ground
        self.landed_since = 0.0  # s, when it last landed
        self.crashed = False  # it came to rest tilted (more than LEVEL_TILT): a crash
        self.tilt = 0.0  # rad, its tilt when it came to rest
        self.state = LandedState.ON_GROUND
        self._climbing_out = False  # took off and the setpoint has been climbing ever since

    def update(self, t: float, estimate: VehicleEstimate, *, spinning_up: bool,
               setpoint: Callable[[], Setpoint] | None, landing: bool = False) -> bool:
        """Take the estimate at time ``t``; True if ``landed`` changed.

        ``spinning_up``: a climb-out started moments ago (resting on the ground is not landing
        then). ``setpoint``: the commander's setpoint while it flies a trajectory armed, else
        None; it is called only in the air. ``landing``: the trajectory is on its final
        descent to the ground.
        """
        changed = self._detect(t, estimate, spinning_up)
        self.state = self._landed_state(setpoint, landing)
        return changed

    def _detect(self, t: float, s: VehicleEstimate, spinning_up: bool) -> bool:
        if self.landed:
            if s.position[2] > TAKEOFF_HEIGHT:
                self.landed, self._climbing_out = False, True
                return True
            return False
        # The speed only matters low and not spinning up: in the air it is not computed (the
        # conditions have no side effects, so their order does not change the answer).
        if s.position[2] < GROUND_HEIGHT and not spinning_up:
            speed = math.sqrt(sum(v * v for v in s.velocity))
            if speed < REST_SPEED:
                self.landed, self.landed_since = True, t
                roll, pitch, _ = s.euler
                cos_tilt = math.cos(roll) * math.cos(pitch)
                self.crashed = cos_tilt < COS_LEVEL_TILT
                self.tilt = math.acos(max(-1.0, min(1.0, cos_tilt)))
                return True
        return False

    def quiet_climb(self, landing: bool) -> float | None:
        """In the air following a setpoint, with ``landing`` as at the last tick: the climb
        [m/s] the setpoint must exceed at a tick for the landed state to stay what it is
        (-inf: any climb), or None if it may change whatever the climb (the commander's
        :meth:`~autopilot.commander.commander.Commander.quiet_ticks`). Climbing out, the
        state stays taking off while the setpoint climbs faster than CLIMB_SPEED; else it is
        landing or in the air by ``landing`` alone."""
        if self.landed:
            return None
        if self._climbing_out:
            return CLIMB_SPEED if self.state is TAKEOFF else None
        return -math.inf if self.state is (LANDING if landing else IN_AIR) else None

    def _landed_state(self, setpoint: Callable[[], Setpoint] | None,
                      landing: bool) -> LandedState:
        if self.landed:
            return ON_GROUND
        if setpoint is None:
            return IN_AIR
        climb = setpoint().velocity[2]
        if climb > CLIMB_SPEED and self._climbing_out:
            return TAKEOFF
        self._climbing_out = False
        return LANDING if landing else IN_AIR
