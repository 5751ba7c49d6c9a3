"""The ground-truth estimator: the plant's true state, as the paper's idealised loop assumes."""

from __future__ import annotations

from math import asin, atan2

from autopilot.estimation.interface import ALL_GOOD, EstimatorStatus, VehicleEstimate
from sitl.common.frames import Quaternion, Vector3
from sitl.common.samples import SensorFrame

TRUTH_OK = EstimatorStatus(True, ALL_GOOD)
NO_TRUTH = EstimatorStatus(False, 0, "no ground truth: the simulator sends no ODOMETRY (fly "
                           "with the 'ekf' estimator on its sensors)")


def euler_of(q: Quaternion) -> Vector3:
    """:func:`sitl.common.frames.euler_from_quaternion`, operation for operation (run every
    step here): the clamp of asin's argument, ``max(-1.0, min(1.0, s))``, written as the builtins
    decide it (the first argument unless the second is smaller / greater) without their calls."""
    w, x, y, z = q
    roll = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    s = s if s < 1.0 else 1.0
    pitch = asin(s if s > -1.0 else -1.0)
    yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


class TruthEstimator:
    """Passes the plant's ground truth through (ODOMETRY on the wire, the same step only): the
    paper's idealised loop. A step without truth has no estimate."""

    name = "truth"
    signal_names: tuple[str, ...] = ()

    def __init__(self) -> None:
        self._status = NO_TRUTH

    @property
    def status(self) -> EstimatorStatus:
        return self._status

    def signals(self) -> tuple[float, ...]:
        return ()

    def update(self, frame: SensorFrame) -> VehicleEstimate | None:
        s = frame.truth
        if s is None:
            self._status = NO_TRUTH
            return None
        self._status = TRUTH_OK
        time_usec, position, velocity, attitude, angular_rate, _ = s
        # VehicleEstimate(...) built as the tuple it is (a named tuple's __new__ costs as much)
        return tuple.__new__(VehicleEstimate, (time_usec, position, velocity, attitude,
                                               euler_of(attitude), angular_rate))
