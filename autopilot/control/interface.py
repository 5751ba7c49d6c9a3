"""The controller interface: state and setpoint in, rotor speeds and named log signals out.

A controller is anything with ``update(t, state, setpoint) -> ControlOutput``, a ``reset()``
(called while the vehicle idles on the ground), the names of the signals it logs, the
``attitude_reference()`` it commands, and a ``tilt_max``: the flight envelope's tilt limit
(MPC_TILTMAX_AIR, rad), which that attitude reference must keep; the flight stack's builder
sets it from the flight settings; and a ``period``, the nominal tick period [s] (0 while not
known) that the flight stack learns from the frames (a tick after a gap is longer; the built-in
controllers bound their integrators' steps by it, DESIGN.md, "The flight stack").
:class:`Controller` states the contract; :mod:`autopilot.control.conformance` checks a class
against it (that, and no more). The flight stack turns the rotor speeds into the actuator
command on the wire; the controller never sees MAVLink, sockets or the commander.

Its gains are its own: ``gains_type`` is a frozen dataclass declared with
:func:`autopilot.parameters.param` (with a ``name: str`` field), whose parameter names all start
with ``param_prefix``; the gain files of that class, the ground station's parameter table and
PARAM_SET then work for it with no edit of this project. ``set_gains(gains)`` takes new gains
between ticks (a PARAM_SET), keeping the controller's state; ``warm_up()`` does the slow work
of a first tick (compiling or loading kernels) and is called once before the first tick, by
the autopilot process after its first HEARTBEAT is out (optional: a class without it has
nothing to warm). The class is built as ``Class(vehicle, gains)``. Built-in controllers are
selected by name (:mod:`autopilot.control.registry`), any other by ``module:Class`` or
``file.py:Class`` (:mod:`autopilot.plugins`). Example, a hover-thrust-only controller::

    @dataclass(frozen=True)
    class HoverGains:
        name: str = "hover"
        scale: float = param(1.0, "HOV_SCALE", min=0.5, max=1.5, doc="Share of the weight")

    class HoverThrust:
        name = "hover_thrust"
        gains_type = HoverGains
        param_prefix = "HOV_"
        signal_names = ("U_L_cmd",)
        tilt_max = math.radians(45.0)  # never tilts anyway
        period = 0.0  # nothing integrated

        def __init__(self, vehicle: VehicleParams, gains: HoverGains) -> None:
            self.vehicle, self.gains = vehicle, gains

        def set_gains(self, gains: HoverGains) -> None:
            self.gains = gains

        def reset(self) -> None:
            pass

        def attitude_reference(self) -> Quaternion:
            return (1.0, 0.0, 0.0, 0.0)  # always level

        def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
            lift = self.gains.scale * self.vehicle.mass * self.vehicle.gravity
            return ControlOutput(allocate(self.vehicle, lift, 0.0, 0.0, 0.0), (lift,))

An attitude setpoint (:class:`sitl_common.setpoints.AttitudeSetpoint`: offboard
SET_ATTITUDE_TARGET) is flown through ``update_attitude(t, state, setpoint)``, the position loop
bypassed: the attitude loop tracks the setpoint's attitude (the PID feeds its body rates
forward to its rate loop; the HSMO, with no rate loop, does not: its observers estimate the
reference's motion) and the collective thrust is the setpoint's fraction of ``vehicle.max_thrust``;
``attitude_reference()`` is then that attitude, tilted as the setpoint asks (PX4 holds no tilt
limit on offboard attitude either). It is optional: attitude offboard is refused (DENIED, with
the reason) for a controller without it. Both kinds of tick may follow each other (offboard
attitude, then Hold); the controller's state carries over.

``examples/se3_controller.py`` is a worked one (README, "Your own controller").
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol

from autopilot.estimation.interface import VehicleEstimate
from sitl_common.quaternions import Quaternion
from sitl_common.setpoints import AttitudeSetpoint, Setpoint

Rotors = tuple[float, float, float, float]
# the tilt limit a controller keeps until the flight stack's builder sets the envelope's: the
# default of MPC_TILTMAX_AIR (autopilot.settings.FlightSettings.tilt_max, PX4's 45 deg)
DEFAULT_TILT_MAX = math.radians(45.0)


class ControlOutput(NamedTuple):
    """One control tick's result."""

    rotor_speeds: Rotors  # rad/s, four finite floats, each within [0, omega_max] of the model
    signals: tuple[float, ...]  # finite values of the controller's ``signal_names``, in order


class Controller(Protocol):
    """The contract, for the vehicle model it is built for, every state and setpoint of the
    flight envelope (tilts up to 60 deg, speeds up to 10 m/s, setpoints metres to tens of metres
    away, any yaw) and any ticks (irregular, repeated times, gaps of half a second); the
    conformance kit (:mod:`autopilot.control.conformance`) checks exactly this:

    * ``name`` is a non-empty string; ``signal_names`` are distinct non-empty strings, none
      ``"t"`` (the log's time column);
    * ``update`` returns a :class:`ControlOutput`: four finite rotor speeds within
      [0, ``vehicle.max_rotor_speed``] and one finite float per signal name;
    * after every ``update``, ``attitude_reference()`` is a finite unit quaternion tilted at
      most ``tilt_max`` from level, with ``tilt_max`` (and ``period``) set on the controller
      after it was built, as the flight stack does;
    * after ``reset()`` the controller answers every later tick (outputs and attitude
      reference) exactly as a fresh one with the same settings does.
    """

    @property
    def name(self) -> str:
        """The controller's registered name (:class:`autopilot.control.registry.ControllerKind`)."""
        ...

    signal_names: tuple[str, ...]  # column names of ``ControlOutput.signals`` in autopilot.csv
    tilt_max: float  # rad: the attitude reference never tilts further (MPC_TILTMAX_AIR)
    period: float  # s: the nominal tick period, set by the flight stack (0: not known)

    def update(self, t: float, state: VehicleEstimate, setpoint: Setpoint) -> ControlOutput:
        """One tick at simulated time ``t`` [s] (ticks may be irregular; t never decreases)."""
        ...

    def reset(self) -> None:
        """Forget internal state (observers, integrators, filters, clock) before a fresh start;
        settings (gains, ``tilt_max``, ``period``) are kept."""
        ...

    def attitude_reference(self) -> Quaternion:
        """The attitude (w, x, y, z), body FLU -> world NWU, the last ``update`` commanded (the
        one the attitude loop tracks), so the stack can check and log it; level before the
        first update after construction or ``reset()``. Its tilt (the body z axis's angle from
        world z) is at most ``tilt_max``."""
        ...

    @property
    def gains_type(self) -> type:
        """The gain dataclass (declared with ``param()``, with a ``name`` field); a class
        attribute."""
        ...

    @property
    def param_prefix(self) -> str:
        """What every MAVLink name of ``gains_type`` starts with (``"SE3_"``); a class
        attribute (the built-ins, whose names predate it: "")."""
        ...

    def set_gains(self, gains: Any) -> None:
        """New gains (of ``gains_type``) from the next tick on; the state is kept."""
        ...

    def warm_up(self) -> None:
        """Compile or load whatever the first tick would (optional; see the module
        docstring): called once, before the first tick, and leaves the controller fresh."""
        ...

    def update_attitude(self, t: float, state: VehicleEstimate,
                        setpoint: AttitudeSetpoint) -> ControlOutput:
        """One tick flying an attitude setpoint, the position loop bypassed (optional; see
        the module docstring); the same outputs' contract as ``update``."""
        ...


# What a controller class from outside must have (autopilot.control.registry checks them).
CONTROLLER_MEMBERS = ("update", "reset", "set_gains", "signal_names", "gains_type",
                      "param_prefix")
ATTITUDE_ENTRY = "update_attitude"  # the optional member that flies an AttitudeSetpoint


def attitude_refusal(controller: object) -> str | None:
    """Why ``controller`` cannot fly attitude setpoints (None: it can)."""
    if callable(getattr(controller, ATTITUDE_ENTRY, None)):
        return None
    name = getattr(controller, "name", type(controller).__name__)
    return f"controller '{name}' has no attitude-setpoint entry ({ATTITUDE_ENTRY})"
