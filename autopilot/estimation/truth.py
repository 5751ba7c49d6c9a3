"""The ground-truth estimator: the plant's true state, as the paper's idealised loop assumes."""

from __future__ import annotations

from autopilot.estimation.interface import VehicleEstimate
from sitl.common.frames import euler_from_quaternion
from sitl.common.samples import SensorFrame


class TruthEstimator:
    """Passes the plant's ground truth through (ODOMETRY on the wire, the same step only)."""

    name = "truth"

    def update(self, frame: SensorFrame) -> VehicleEstimate | None:
        s = frame.truth
        if s is None:
            return None
        return VehicleEstimate(s.time_usec, s.position, s.velocity, s.attitude,
                               euler_from_quaternion(s.attitude), s.angular_rate)
