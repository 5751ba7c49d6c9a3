"""What the commander shows and takes: its flight modes, a read-only vehicle status and the
command port (DESIGN.md, "Commander, navigator and setpoints").

PX4's modules talk over uORB topics: the commander publishes ``vehicle_status`` (arming state,
navigation state, failsafe, pre-flight checks) and takes ``vehicle_command`` (arm, set mode,
takeoff, land, RTL, reposition, mission start, ...), which the navigator also reads for the
parameters of its modes. The ground-station face (``autopilot.gcs``) sees the same two things
here: :class:`VehicleStatus` to read and :class:`CommandPort` to command, never the
:class:`~autopilot.commander.commander.Commander` itself.
"""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING, Protocol

from autopilot.commander.land_detector import LandedState
from autopilot.estimation.interface import VehicleEstimate
from autopilot.navigation.attitude_target import AttitudeTarget
from autopilot.navigation.manual import Sticks
from autopilot.navigation.orbit import OrbitShape, YawBehaviour
from autopilot.settings import FlightSettings
from sitl_common.quaternions import Vector3

if TYPE_CHECKING:
    from autopilot.commander.commander import Commander


class Mode(Enum):
    """PX4 (main mode, sub mode) pairs."""

    POSITION = (3, 0)
    ORBIT = (3, 1)  # PX4's NAVIGATION_STATE_ORBIT: main mode POSCTL, sub mode POSCTL_ORBIT
    TAKEOFF = (4, 2)
    HOLD = (4, 3)
    MISSION = (4, 4)
    RETURN = (4, 5)
    LAND = (4, 6)
    OFFBOARD = (6, 0)
    ALTITUDE = (2, 0)  # PX4's ALTCTL (issue 20: manual control)
    STABILIZED = (7, 0)  # PX4's STABILIZED
    FOLLOW = (4, 8)  # PX4's NAVIGATION_STATE_AUTO_FOLLOW_TARGET: AUTO / FOLLOW_TARGET (Follow Me)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @staticmethod
    def from_custom(main: int, sub: int) -> Mode | None:
        """The mode for a PX4 (main, sub) pair a ground station may set; sub modes only matter
        for AUTO (main 4): Orbit is entered with DO_ORBIT only, so POSCTL's sub mode is
        ignored."""
        if main != 4:
            sub = 0
        return next((m for m in Mode if m.value == (main, sub)), None)

    @property
    def label(self) -> str:
        return self.name.capitalize()


# The modes flown by the sticks (autopilot.navigation.manual): PX4 needs manual control to enter
# them, and MAV_MODE_FLAG_MANUAL_INPUT_ENABLED is set in them.
MANUAL_MODES = frozenset((Mode.POSITION, Mode.ALTITUDE, Mode.STABILIZED))


class VehicleStatus:
    """The commander's state as others may read it (PX4's ``vehicle_status`` topic, with the
    land detector's landed state): read-only properties, read when asked, so a ground station
    always sees the state of the last tick."""

    __slots__ = ("_c",)

    def __init__(self, commander: Commander) -> None:
        self._c = commander

    @property
    def armed(self) -> bool:
        return self._c.armed

    @property
    def mode(self) -> Mode:
        """The flight mode (PX4's nav_state)."""
        return self._c.mode

    @property
    def terminated(self) -> bool:
        """A termination or lockdown ended the flight (until the autopilot restarts)."""
        return self._c.terminated

    @property
    def failure(self) -> bool:
        """The failure detector's attitude failure holds (PX4's failure_detector_status)."""
        return self._c.failure_detector.failed

    @property
    def pre_flight_checks_pass(self) -> bool:
        """Arming would be accepted now (the pre-arm checks pass)."""
        return self._c.arm_check() is None

    @property
    def landed_state(self) -> LandedState:
        return self._c.landed_state

    @property
    def estimate(self) -> VehicleEstimate | None:
        """The estimate of the last tick (None before the first)."""
        return self._c.state

    @property
    def settings(self) -> FlightSettings:
        """The flight settings in force (commands are checked against their limits)."""
        return self._c.settings

    @property
    def orbit(self) -> OrbitShape | None:
        """The orbit being flown in Orbit mode (None in any other mode)."""
        return self._c.navigator.orbiting() if self._c.mode is Mode.ORBIT else None


class CommandPort(Protocol):
    """The commands a ground station may give (PX4's ``vehicle_command``). Each returns None
    when accepted, else why it was refused; the commander arbitrates the mode and the navigator
    flies it."""

    def arm(self, force: bool = False) -> str | None: ...

    def disarm(self, force: bool = False) -> str | None: ...

    def set_mode(self, mode: Mode) -> str | None: ...

    def takeoff(self, altitude: float | None = None) -> str | None: ...

    def land(self) -> str | None: ...

    def return_to_launch(self) -> str | None: ...

    def start_mission(self, first: int | None = None) -> str | None: ...

    def reposition(self, position: Vector3 | None, yaw: float | None) -> str | None: ...

    def change_speed(self, speed: float) -> str | None: ...

    def orbit(self, radius: float | None, speed: float | None, yaw: YawBehaviour | None,
              centre: tuple[float, float] | None, altitude: float | None) -> str | None: ...

    def offboard_setpoint(self, position: Vector3 | None, velocity: Vector3 | None,
                          yaw: float | None) -> None: ...

    def offboard_attitude(self, target: AttitudeTarget) -> str | None: ...

    def manual_control(self, sticks: Sticks) -> None: ...

    def follow_target(self, position: Vector3, velocity: Vector3 | None) -> None: ...
