"""The failure detector: roll or pitch beyond its limit for longer than its trigger time.

PX4's attitude check (``FailureDetector::updateAttitudeStatus``, PX4 1.14): the roll and pitch
of the attitude estimate (ZYX Euler angles) are compared with FD_FAIL_R and FD_FAIL_P
(degrees, 0 disables one); each flag sets once its angle has been past the limit for
FD_FAIL_R_TTRI / FD_FAIL_P_TTRI seconds without a break, and clears at once when the angle is
back within it (PX4's hysteresis: time from false to true only). The detector only watches;
what the commander does when it fires is the commander's (``Commander._attitude_failure``).

A pure library: ``update`` takes the time and the angles, returns whether the status changed.
The paper frame's roll and pitch (FLU) are PX4's (FRD) with pitch negated, so their absolute
values, all the check reads, are the same.
"""

from __future__ import annotations

import math

DEG = math.pi / 180.0


def over_limit(angle: float, limit_deg: float) -> bool:
    """``angle`` [rad] beyond ``limit_deg`` (0 or less: the check is off). The compiled segments
    of the in-process loop (:mod:`sitl.segments`) run this very source: the detector is quiet
    while neither angle is over and no trigger time runs."""
    return limit_deg > 0.0 and abs(angle) > limit_deg * DEG


class _Hysteresis:
    """A flag that becomes true after its condition held for ``delay`` seconds and false as
    soon as the condition fails (PX4's ``systemlib::Hysteresis`` with a time from false only)."""

    __slots__ = ("since", "state")

    def __init__(self) -> None:
        self.state = False
        self.since: float | None = None  # when the condition last became true

    def update(self, condition: bool, t: float, delay: float) -> None:
        if not condition:
            self.state, self.since = False, None
            return
        if self.since is None:
            self.since = t
        if t - self.since >= delay:
            self.state = True


class FailureDetector:
    """Roll and pitch failure flags (FailureDetectorStatus.fd_roll / fd_pitch)."""

    def __init__(self) -> None:
        self._roll = _Hysteresis()
        self._pitch = _Hysteresis()

    @property
    def roll(self) -> bool:
        return self._roll.state

    @property
    def pitch(self) -> bool:
        return self._pitch.state

    @property
    def running(self) -> bool:
        """A trigger time runs (an angle was over at the last update)."""
        return self._roll.since is not None or self._pitch.since is not None

    @property
    def failed(self) -> bool:
        """Either flag: PX4's attitude failure (a critical failure of the failsafe framework)."""
        return self._roll.state or self._pitch.state

    def update(self, t: float, roll: float, pitch: float, max_roll_deg: float,
               max_pitch_deg: float, roll_time: float, pitch_time: float) -> bool:
        """Take the attitude at ``t`` [s] (``roll``, ``pitch`` in rad); the limits in degrees
        (0 or less: that check is off) and trigger times in seconds. True if a flag changed."""
        roll_over = over_limit(roll, max_roll_deg)
        pitch_over = over_limit(pitch, max_pitch_deg)
        r, p = self._roll, self._pitch
        if not (roll_over or pitch_over or r.since is not None or p.since is not None):
            return False  # within both limits and nothing running: every tick of a flight
        before = r.state, p.state
        r.update(roll_over, t, roll_time)
        p.update(pitch_over, t, pitch_time)
        return (r.state, p.state) != before

    def reset(self) -> None:
        """Both flags cleared, as PX4 clears them while attitude control is off (disarmed)."""
        self._roll = _Hysteresis()
        self._pitch = _Hysteresis()

    def describe(self) -> str:
        """Which axis failed, as PX4 names it ("roll", "pitch", "roll and pitch")."""
        axes = [name for name, flag in (("roll", self.roll), ("pitch", self.pitch)) if flag]
        return " and ".join(axes) or "none"
