"""Manual flight: the sticks of MANUAL_CONTROL flown as PX4's Position, Altitude and Stabilized
modes (DESIGN.md, "Commander, navigator and setpoints").

:class:`Sticks` are PX4's ``manual_control_setpoint``: pitch (forward +), roll (right +) and
yaw (clockwise seen from above +) in [-1, 1], throttle in [0, 1] (MANUAL_CONTROL's x, y, r and
z over 1000, clamped at the door: ``autopilot.gcs.commands``). They are shaped as PX4's
``Sticks`` class shapes them: a deadzone (MPC_HOLD_DZ) rescaled so the output stays continuous,
then an expo curve (MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO, MPC_YAW_EXPO; :func:`expo_deadzone`), the
throttle first made zero-centred (0.5 -> 0). Horizontal sticks are turned by the heading
(forward stick is forward whatever the heading) and kept within the unit circle.

:class:`ManualTask` is the setpoint source of the three modes, sampled once per tick by the
setpoint layer with that tick's estimate (``FlightModeManager.state``) and sticks:

* Position (PX4's FlightTaskManualPosition, MPC_POS_MODE 0 "direct velocity"): the sticks ask
  for a horizontal velocity up to MPC_VEL_MANUAL and a climb or descent up to MPC_Z_VEL_MAX_UP /
  _DN; the velocity setpoint moves towards it within MPC_ACC_HOR, MPC_ACC_UP_MAX / _DOWN_MAX
  and the position setpoint integrates it, so centred sticks brake and then hold the position
  (and height) where the setpoint came to rest. There is no acceleration feed-forward, as in
  PX4's task (its acceleration setpoint is NaN): with it, sticks flicked between full
  deflections every 0.1 s (MAVSDK's ``manual_control.py`` example) step the attitude
  reference by the feed-forward's jumps and flipped the HSMO-flown vehicle within a minute.
  The position setpoint is kept within ``LEASH`` of the vehicle, so a vehicle that cannot keep
  up never flies back to a far setpoint once the sticks are centred.
* Altitude (PX4's FlightTaskManualAltitude with StickTiltXY): vertical as in Position; the
  horizontal sticks (not shaped, as PX4's) ask for a horizontal acceleration
  g tan(MPC_MAN_TILT_MAX) at full stick, the tilt that gives it; the horizontal position and
  velocity setpoints are the vehicle's own, so nothing holds the position.
* Stabilized: the horizontal sticks tilt the thrust by up to MPC_MAN_TILT_MAX (PX4's
  axis-angle map: forward stick tilts it forward, right stick right) and the throttle asks for
  a collective thrust (PX4's MPC_THR_CURVE 0: MPC_MANTHR_MIN at the lowest stick, the hover
  thrust at the centre, the maximum at the top), no deadzone or expo. This is flown as the
  acceleration that thrust gives at that tilt, with the vehicle's own position and velocity as
  the setpoint's, through the controller's acceleration feed-forward (README, "Manual
  control": PX4 sends an attitude and thrust setpoint past its position controller).

In every mode the yaw stick turns at up to MPC_MAN_Y_MAX (filtered with MPC_MAN_Y_TAU but in
Stabilized, as PX4) and the yaw setpoint integrates the rate, so a centred stick holds the
heading.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import Enum
from typing import NamedTuple, Protocol

from autopilot.estimation.interface import VehicleEstimate
from autopilot.settings import FlightSettings
from sitl_common.airframe import VehicleParams
from sitl_common.frames import heading_frd_to_world
from sitl_common.setpoints import Setpoint

LEASH = 2.0  # m: the most the position setpoint of Position mode may lead the vehicle by
GAP = 0.1  # s: a longer pause between two samples starts the task afresh from the vehicle
TAKEOFF_THROTTLE = 0.65  # PX4's _checkTakeoff: a zero-centred throttle above 0.3 climbs out


class Sticks(NamedTuple):
    """One MANUAL_CONTROL, normalised (module docstring)."""

    pitch: float  # [-1, 1], forward +
    roll: float  # [-1, 1], right +
    throttle: float  # [0, 1], 0.5 centre
    yaw: float  # [-1, 1], clockwise seen from above +


CENTRED = Sticks(0.0, 0.0, 0.5, 0.0)


class ManualKind(Enum):
    """What the sticks fly (the commander's Position, Altitude and Stabilized modes)."""

    POSITION = "position"
    ALTITUDE = "altitude"
    STABILIZED = "stabilized"


class StickSource(Protocol):
    """What a manual task reads each tick: the setpoint layer's estimate, sticks and the
    flown vehicle (its gravity, hover thrust and maximum thrust)."""

    state: VehicleEstimate | None
    sticks: Sticks | None
    vehicle: VehicleParams


def _clamp(x: float, low: float, high: float) -> float:
    return min(max(x, low), high)


def expo(x: float, e: float) -> float:
    """PX4's ``math::expo``: (1 - e) x + e x^3, both clamped to their ranges."""
    x, e = _clamp(x, -1.0, 1.0), _clamp(e, 0.0, 1.0)
    return (1.0 - e) * x + e * x * x * x


def deadzone(x: float, dz: float) -> float:
    """PX4's ``math::deadzone``: 0 within ``dz`` of the centre, linear from there to +-1."""
    x, dz = _clamp(x, -1.0, 1.0), _clamp(dz, 0.0, 0.99)
    if abs(x) <= dz:
        return 0.0
    return (x - math.copysign(dz, x)) / (1.0 - dz)


def expo_deadzone(x: float, e: float, dz: float) -> float:
    """PX4's ``math::expo_deadzone``: the deadzone, then the expo curve."""
    return expo(deadzone(x, dz), e)


def unit_limited(x: float, y: float) -> tuple[float, float]:
    """(x, y) shortened to length 1 if longer (PX4's limitStickUnitLengthXY)."""
    n = math.hypot(x, y)
    return (x / n, y / n) if n > 1.0 else (x, y)


def wants_takeoff(sticks: Sticks | None) -> bool:
    """The throttle asks to leave the ground (PX4's threshold, every manual mode here)."""
    return sticks is not None and sticks.throttle > TAKEOFF_THROTTLE


def collective_thrust(throttle: float, thrust_min: float, hover: float) -> float:
    """PX4's throttle curve (MPC_THR_CURVE 0): the throttle stick [0, 1] as the thrust's share
    of the maximum, ``thrust_min`` at 0, ``hover`` at 0.5, 1 at the top."""
    c = 2.0 * _clamp(throttle, 0.0, 1.0) - 1.0
    if c < 0.0:
        return hover + c * (hover - thrust_min)
    return hover + c * (1.0 - hover)


def _toward(value: float, target: float, step: float) -> float:
    return value + _clamp(target - value, -step, step)


class ManualTask:
    """The setpoint source of a manual mode (module docstring): each ``sample`` advances from
    the last one with the sticks and the estimate of the tick."""

    duration = math.inf

    def __init__(self, kind: ManualKind, start: Setpoint, source: StickSource,
                 settings: Callable[[], FlightSettings]) -> None:
        self.kind = kind
        self._source = source
        self._settings = settings
        self._position = start.position
        self._velocity = start.velocity
        self._yaw = start.yaw
        self._yaw_rate = 0.0
        self._t = math.nan  # the last sample's time (NaN: none yet)

    def sample(self, t: float) -> Setpoint:
        state = self._source.state
        assert state is not None  # the setpoint layer samples after its first update
        dt = t - self._t
        if not 0.0 <= dt <= GAP:  # the first sample, or after a pause (idling on the ground)
            if not math.isnan(self._t):
                self._position, self._velocity = state.position, (0.0, 0.0, 0.0)
                self._yaw, self._yaw_rate = state.euler[2], 0.0
            dt = 0.0
        self._t = t
        s, sticks = self._settings(), self._source.sticks or CENTRED
        if self.kind is ManualKind.STABILIZED:
            return self._stabilized(state, sticks, s, dt)
        yaw_rate = self._yaw_from_stick(sticks, s, dt)
        self._vertical(state, sticks, s, dt)
        if self.kind is ManualKind.POSITION:
            return self._position_mode(state, sticks, s, dt, yaw_rate)
        return self._altitude_mode(state, sticks, s, yaw_rate)

    # --- the parts ---------------------------------------------------------------------------

    def _yaw_from_stick(self, sticks: Sticks, s: FlightSettings, dt: float) -> float:
        """The yaw rate asked for (paper frame: counter-clockwise +), filtered (MPC_MAN_Y_TAU),
        and the yaw setpoint advanced by it."""
        target = (-expo_deadzone(sticks.yaw, s.yaw_expo, s.stick_deadzone)
                  * math.radians(s.manual_yaw_rate))
        tau = s.manual_yaw_tau
        self._yaw_rate += (target - self._yaw_rate) * (dt / (tau + dt) if tau + dt > 0 else 1.0)
        self._yaw += self._yaw_rate * dt
        return self._yaw_rate

    def _vertical(self, state: VehicleEstimate, sticks: Sticks, s: FlightSettings,
                  dt: float) -> None:
        """Position and Altitude: the climb rate the throttle asks for, reached within
        MPC_ACC_UP_MAX / _DOWN_MAX; the height setpoint integrates it."""
        c = expo_deadzone(2.0 * sticks.throttle - 1.0, s.z_expo, s.stick_deadzone)
        wanted = c * (s.climb_speed if c > 0 else s.descent_speed)
        vz = self._velocity[2]
        new = _toward(vz, wanted, (s.acc_up if wanted > vz else s.acc_down) * dt)
        z = self._position[2] + 0.5 * (vz + new) * dt
        z = _clamp(z, state.position[2] - LEASH, state.position[2] + LEASH)
        self._position = (self._position[0], self._position[1], z)
        self._velocity = (self._velocity[0], self._velocity[1], new)

    def _position_mode(self, state: VehicleEstimate, sticks: Sticks, s: FlightSettings,
                       dt: float, yaw_rate: float) -> Setpoint:
        """Horizontal velocity from the sticks (MPC_VEL_MANUAL), reached within MPC_ACC_HOR;
        the position setpoint integrates it, kept within LEASH of the vehicle."""
        x, y = unit_limited(expo_deadzone(sticks.pitch, s.xy_expo, s.stick_deadzone),
                            expo_deadzone(sticks.roll, s.xy_expo, s.stick_deadzone))
        speed = min(s.manual_speed, s.max_speed)
        wx, wy, _ = heading_frd_to_world((x * speed, y * speed, 0.0), self._yaw)
        vx, vy, vz = self._velocity
        dx, dy = wx - vx, wy - vy
        change = math.hypot(dx, dy)
        step = s.max_acceleration * dt
        if change > step:
            dx, dy = dx * step / change, dy * step / change
        nx, ny = vx + dx, vy + dy
        px, py, pz = self._position
        px, py = px + 0.5 * (vx + nx) * dt, py + 0.5 * (vy + ny) * dt
        ox, oy = px - state.position[0], py - state.position[1]
        lead = math.hypot(ox, oy)
        if lead > LEASH:
            px, py = state.position[0] + ox * LEASH / lead, state.position[1] + oy * LEASH / lead
        self._position, self._velocity = (px, py, pz), (nx, ny, vz)
        return Setpoint(self._position, self._velocity, (0.0, 0.0, 0.0), self._yaw, yaw_rate)

    def _altitude_mode(self, state: VehicleEstimate, sticks: Sticks, s: FlightSettings,
                       yaw_rate: float) -> Setpoint:
        """Horizontal acceleration from the raw sticks (g tan(MPC_MAN_TILT_MAX) at full
        stick); the horizontal position and velocity the vehicle's own."""
        x, y = unit_limited(sticks.pitch, sticks.roll)
        scale = self._source.vehicle.gravity * math.tan(s.manual_tilt_max)
        ax, ay, _ = heading_frd_to_world((x * scale, y * scale, 0.0), self._yaw)
        p, v = state.position, state.velocity
        self._position = (p[0], p[1], self._position[2])
        self._velocity = (v[0], v[1], self._velocity[2])
        return Setpoint(self._position, self._velocity, (ax, ay, 0.0), self._yaw, yaw_rate)

    def _stabilized(self, state: VehicleEstimate, sticks: Sticks, s: FlightSettings,
                    dt: float) -> Setpoint:
        """Tilt and collective thrust from the sticks, as the acceleration they give (module
        docstring); the yaw turns at MPC_MAN_Y_MAX times the stick, unfiltered."""
        v = self._source.vehicle
        x, y = _clamp(sticks.pitch, -1.0, 1.0), _clamp(sticks.roll, -1.0, 1.0)
        tilt = min(math.hypot(x, y), 1.0) * s.manual_tilt_max
        thrust = collective_thrust(sticks.throttle, s.manual_thrust_min, v.hover_thrust)
        lift = v.thrust_newtons(thrust) / v.mass  # m/s^2: thrust over mass
        n = math.hypot(x, y)
        fx, fy = (x / n, y / n) if n > 0 else (0.0, 0.0)
        horizontal = lift * math.sin(tilt)
        ax, ay, _ = heading_frd_to_world((fx * horizontal, fy * horizontal, 0.0), self._yaw)
        self._yaw_rate = -_clamp(sticks.yaw, -1.0, 1.0) * math.radians(s.manual_yaw_rate)
        self._yaw += self._yaw_rate * dt
        self._position, self._velocity = state.position, state.velocity
        return Setpoint(state.position, state.velocity,
                        (ax, ay, lift * math.cos(tilt) - v.gravity), self._yaw, self._yaw_rate)
