"""The estimator interface: typed sensor frames in, the vehicle state the controller uses out.

Any estimator (ground truth, a Kalman filter, motion capture) plugs into the flight stack by
offering ``update``; the controller never sees where the state came from. Example, an estimator
that flies on the plant's truth but with a constant 1 cm position offset::

    class OffsetTruth:
        name = "offset_truth"

        def __init__(self) -> None:
            self.truth = TruthEstimator()

        def update(self, frame: SensorFrame) -> VehicleEstimate | None:
            s = self.truth.update(frame)
            if s is None:
                return None
            x, y, z = s.position
            return replace(s, position=(x + 0.01, y, z))
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from sitl.common.frames import Quaternion, Vector3
from sitl.common.samples import SensorFrame


@dataclass(frozen=True)
class VehicleEstimate:
    """The vehicle state the controller uses (paper frame: world NWU, body FLU)."""

    time_usec: int
    position: Vector3
    velocity: Vector3
    attitude: Quaternion  # body FLU -> world NWU
    euler: Vector3  # roll, pitch, yaw [rad], ZYX
    angular_rate: Vector3  # body FLU [rad/s]


class Estimator(Protocol):
    """Fed every step's :class:`SensorFrame`; returns the state at that step, or None while it
    cannot give one (the step is then not answered: in lockstep the plant sends it again)."""

    name: str

    def update(self, frame: SensorFrame) -> VehicleEstimate | None: ...
