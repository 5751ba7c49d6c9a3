"""The setpoint interface: what the position loop tracks, and anything that produces it.

A setpoint source (a trajectory file, a waypoint plan, a reference filter following a target)
is anything with ``duration`` and ``sample(t) -> Setpoint``, ``t`` in seconds from its start.
A source whose ``sample`` depends on ``t`` alone (no state that a call changes) may say so with
``pure = True``; the flight stack may then sample it ahead of a tick. One with slow first work
(compiling a kernel) may do it in a ``warm_up()``, which the flight stack calls once before the
first tick. That is all the flight stack reads of a source: a scenario or ``--trajectory`` may
name a class of one's own (``pkg.module:Class``, ``file.py:Class``; built with no arguments),
as ``examples/figure_eight.py`` is. Example, a hover at 2 m that turns slowly::

    class SlowTurn:
        duration = math.inf

        def sample(self, t: float) -> Setpoint:
            return Setpoint((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.1 * t, 0.1)
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from sitl_common.quaternions import Quaternion, Vector3


class Setpoint(NamedTuple):
    position: Vector3  # paper frame (NWU), m
    velocity: Vector3  # m/s
    acceleration: Vector3  # m/s^2
    yaw: float  # rad, paper frame (counter-clockwise from north)
    yaw_rate: float  # rad/s


class AttitudeSetpoint(NamedTuple):
    """What an attitude loop tracks with the position loop bypassed: PX4's
    vehicle_attitude_setpoint (offboard SET_ATTITUDE_TARGET only). A controller flies it
    through ``update_attitude`` (:class:`autopilot.control.interface.Controller`)."""

    attitude: Quaternion  # (w, x, y, z), body FLU -> world NWU: the attitude to hold now
    body_rates: Vector3  # rad/s, body FLU: its own rate (the PID's feed-forward; 0 if fixed)
    thrust: float  # collective thrust along body +z, 0..1 of the vehicle's max_thrust (PX4's)


class Trajectory(Protocol):
    duration: float  # s; math.inf for a source without an end

    def sample(self, t: float) -> Setpoint: ...


def hold(position: Vector3, yaw: float) -> Setpoint:
    """A setpoint at rest."""
    return Setpoint(position, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw, 0.0)
