"""Offboard attitude targets (SET_ATTITUDE_TARGET) turned into the attitude setpoint of a tick.

A target is PX4's either kind: an attitude with a collective thrust, or body rates with one.
An attitude is flown as given. Body rates are integrated into an attitude reference
(:class:`AttitudeReference`): it starts at the vehicle's attitude when rates take over and turns
at the commanded rates, q <- q exp(omega dt / 2), with the rates as its feed-forward. So every
controller flies both kinds through its one attitude entry (``update_attitude``), and the
HSMO's attitude loop (Zhao et al. 2020, Eq. 16-25), a law on attitude errors with no rate loop
of its own, flies rate targets too (DESIGN.md, "Commander, navigator and setpoints", says why).
The reference never leads the vehicle's attitude by more than :data:`MAX_LEAD`: a vehicle that
cannot turn as fast (its rotors saturated, a rate beyond its authority) is not left chasing an
error that grows while the rate is held.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.control.quaternion import multiply
from sitl_common.quaternions import Quaternion, Vector3
from sitl_common.setpoints import AttitudeSetpoint

MAX_LEAD = 0.5  # rad: how far the integrated rate reference may run ahead of the vehicle
ZERO3: Vector3 = (0.0, 0.0, 0.0)


class AttitudeTarget(NamedTuple):
    """One SET_ATTITUDE_TARGET, in the paper frame (``autopilot.gcs.offboard`` reads it)."""

    attitude: Quaternion | None  # body FLU -> world NWU, unit; None: fly the body rates
    body_rates: Vector3  # rad/s, body FLU (with an attitude: unused)
    thrust: float  # collective, 0..1 of the vehicle's max thrust


def _rotation(v: Vector3, scale: float) -> Quaternion:
    """exp(scale v / 2): the rotation by angle scale |v| about v."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n * scale == 0.0:
        return (1.0, 0.0, 0.0, 0.0)
    half = 0.5 * n * scale
    s = math.sin(half) / n
    return (math.cos(half), s * v[0], s * v[1], s * v[2])


def _normalised(q: Quaternion) -> Quaternion:
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def within_lead(reference: Quaternion, vehicle: Quaternion, lead: float) -> Quaternion:
    """``reference``, or if it is more than ``lead`` rad of rotation from ``vehicle``, the
    attitude that far from ``vehicle`` towards it (the same axis of the error)."""
    vw, vx, vy, vz = vehicle
    error = multiply((vw, -vx, -vy, -vz), reference)  # vehicle -> reference, body axes
    if error[0] < 0.0:
        error = (-error[0], -error[1], -error[2], -error[3])
    angle = 2.0 * math.acos(min(1.0, error[0]))
    if angle <= lead:
        return reference
    axis = (error[1], error[2], error[3])
    return _normalised(multiply(vehicle, _rotation(axis, lead / math.sqrt(
        axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2))))


class AttitudeReference:
    """The streamed target and, for body rates, the attitude integrated from them."""

    def __init__(self, target: AttitudeTarget) -> None:
        self.target = target
        self._q: Quaternion | None = None  # the integrated reference (None: start afresh)
        self._t = 0.0  # s, when it was last advanced
        self._last: AttitudeSetpoint | None = None

    def retarget(self, target: AttitudeTarget) -> None:
        """A new target from the stream; a rate reference goes on from where it is."""
        if target.attitude is not None:
            self._q = None
        self.target = target
        self._last = None

    def restart(self) -> None:
        """Entering Offboard: a rate reference starts again from the vehicle."""
        self._q = None
        self._last = None

    def setpoint(self, t: float, attitude: Quaternion) -> AttitudeSetpoint:
        """The attitude setpoint at tick ``t`` for a vehicle at ``attitude`` (the same for
        every call within a tick)."""
        last = self._last
        if last is not None and t == self._t:
            return last
        target = self.target
        if target.attitude is not None:
            sp = AttitudeSetpoint(target.attitude, ZERO3, target.thrust)
        else:
            q = attitude if self._q is None else _normalised(
                multiply(self._q, _rotation(target.body_rates, max(0.0, t - self._t))))
            self._q = q = within_lead(q, attitude, MAX_LEAD)
            sp = AttitudeSetpoint(q, target.body_rates, target.thrust)
        self._t, self._last = t, sp
        return sp
