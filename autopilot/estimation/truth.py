"""State estimation behind one small interface, so a sensor-fusion estimator can replace the
ground-truth one without touching the controller.

An estimator is fed every message of the simulator link (``handle``) and asked for the state at
a step (``estimate``); it returns None until it has what that step needs, and the autopilot then
waits (in lockstep the plant re-sends the step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from pymavlink.dialects.v20 import common as mavlink

from mavlink_link.codec import TruthSample, decode_odometry
from sitl.common.frames import Quaternion, Vector3, euler_from_quaternion


@dataclass(frozen=True)
class VehicleEstimate:
    """The vehicle state the controller uses (paper frame)."""

    time_usec: int
    position: Vector3
    velocity: Vector3
    attitude: Quaternion
    euler: Vector3  # roll, pitch, yaw [rad]
    angular_rate: Vector3  # body FLU [rad/s]


class Estimator(Protocol):
    def handle(self, message: mavlink.MAVLink_message) -> None: ...

    def estimate(self, time_usec: int) -> VehicleEstimate | None: ...


class TruthEstimator:
    """Passes the plant's ground truth through (ODOMETRY, float32, the same step only)."""

    def __init__(self) -> None:
        self._last: TruthSample | None = None

    def handle(self, message: mavlink.MAVLink_message) -> None:
        if message.get_msgId() == mavlink.MAVLINK_MSG_ID_ODOMETRY:
            self._last = decode_odometry(message)

    def estimate(self, time_usec: int) -> VehicleEstimate | None:
        s = self._last
        if s is None or s.time_usec != time_usec:
            return None
        return VehicleEstimate(s.time_usec, s.position, s.velocity, s.attitude,
                               euler_from_quaternion(s.attitude), s.angular_rate)
