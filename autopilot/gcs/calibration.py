"""MAV_CMD_PREFLIGHT_CALIBRATION for the gyro, run on the simulated sensors and reported as
PX4's commander reports it (calibration_messages.h, gyro_calibration.cpp), so QGroundControl
and MAVSDK's calibration plugin follow it: COMMAND_ACK ACCEPTED, then STATUSTEXTs
"[cal] calibration started: 2 gyro", "[cal] progress <N>", ..., and "[cal] calibration done:
gyro" or "[cal] calibration failed: <why>".

The gyro is averaged over ``GYRO_SECONDS`` of samples at rest (the samples' own time); a
sample turning faster than ``MOTION_RATE`` or whose specific force is more than
``MOTION_ACCEL`` from g is motion, and the calibration fails ("motion"), as PX4's does when
the vehicle is moved. The mean rate becomes the offsets CAL_GYRO0_XOFF/YOFF/ZOFF (body FRD,
as PX4 stores them), parameters the flight stack subtracts from every gyro sample before the
estimator sees it (``FlightStack`` ``_calibrated``). The samples it averages already have the
old offsets taken off, so the new offsets are the old plus the mean. A calibration is refused
armed or in the air (PX4's commander refuses while armed).

The level-horizon calibration (param5 = 2, PX4's do_level_calibration, "[cal] calibration
started: 2 level") averages the accelerometer over ``LEVEL_SECONDS`` at rest: the gravity
direction it reads is the IMU's tilt in the body when the vehicle stands level (PX4 averages
its estimator's attitude, which levels on the same accelerometer). That roll and pitch become
SENS_BOARD_X_OFF / _Y_OFF (FRD degrees, as PX4 stores them), which the flight stack turns every
IMU sample by before the estimator (``FlightStack`` ``_levelled``); the samples it averages are
already turned by the old offsets, so the new rotation is the measured tilt after the old one.
It fails on motion (as the gyro's) or a tilt over PX4's 0.8 rad, saying why ("[cal] motion
during calibration", "[cal] excess roll angle") and then "[cal] calibration failed: level".
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as M

from autopilot.commander.interface import VehicleStatus
from autopilot.commander.land_detector import LandedState
from autopilot.control.quaternion import multiply
from sitl_common.frames import flip_euler
from sitl_common.quaternions import euler_from_quaternion, quaternion_from_euler
from sitl_common.samples import ImuSample

GYRO_SECONDS = 2.0  # s of samples averaged
MOTION_RATE = 0.2  # rad/s: a sample turning faster is motion
MOTION_ACCEL = 1.5  # m/s^2: a specific force this far from g is motion
G = 9.80665
OFFSET_NAMES = ("CAL_GYRO0_XOFF", "CAL_GYRO0_YOFF", "CAL_GYRO0_ZOFF")
LEVEL_SECONDS = 0.5  # s of samples averaged (PX4's calibration_duration)
LEVEL_MAX_TILT = 0.8  # rad: a larger roll or pitch fails (PX4's "excess roll angle")
BOARD_NAMES = ("SENS_BOARD_X_OFF", "SENS_BOARD_Y_OFF")
PROTOCOL = 2  # the "2" of "[cal] calibration started: 2 gyro" (QGC's calibration protocol)


class _Calibration:
    """What both calibrations share: one at a time, on the ground only, fed the IMU samples of
    each link tick, summing one vector per sample over ``SECONDS`` of sample time at rest,
    progress every ``STEP`` percent, then the result stored (``store``: None, or why not)."""

    NAME = ""  # "[cal] calibration started: 2 <NAME>"
    SECONDS = 0.0
    STEP = 10  # percent between two progress reports
    MOTION = "motion"  # why a moving sample fails it

    def __init__(self, status: VehicleStatus,
                 store: Callable[[tuple[float, ...]], str | None],
                 say: Callable[[int, str], None],
                 collect: Callable[[bool], None]) -> None:
        """``status``: the vehicle's (its settings hold the old values); ``store`` sets the
        new ones (None, or why not); ``say`` sends a STATUSTEXT; ``collect`` turns the IMU
        sample feed on and off."""
        self._status, self._store = status, store
        self._say, self._collect = say, collect
        self.running = False
        self._sum = [0.0, 0.0, 0.0]
        self._count = 0
        self._start_usec = -1
        self._progress = 0

    def start(self) -> tuple[int, str]:
        """The COMMAND_ACK result and the STATUSTEXT that follows it."""
        if self.running:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, "[cal] calibration refused: already running"
        if not self._on_ground():
            return (M.MAV_RESULT_TEMPORARILY_REJECTED,
                    "[cal] calibration refused: vehicle is armed or in the air")
        self.running, self._sum, self._count = True, [0.0, 0.0, 0.0], 0
        self._start_usec, self._progress = -1, 0
        self._collect(True)
        return M.MAV_RESULT_ACCEPTED, f"[cal] calibration started: {PROTOCOL} {self.NAME}"

    def feed(self, samples: list[ImuSample]) -> None:
        """Add the samples of one link tick; finish when ``SECONDS`` are in."""
        if not self.running:
            return
        if not self._on_ground():
            self._fail("vehicle armed or in the air")
            return
        for s in samples:
            if self._start_usec < 0:
                self._start_usec = s.time_usec
            if _moving(s):
                self._fail(self.MOTION)
                return
            x, y, z = self._measured(s)
            self._sum[0] += x
            self._sum[1] += y
            self._sum[2] += z
            self._count += 1
            elapsed = (s.time_usec - self._start_usec) * 1e-6
            if elapsed >= self.SECONDS:
                self._finish()
                return
            self._report_progress(elapsed)

    def _measured(self, s: ImuSample) -> tuple[float, float, float]:
        """The vector of a sample that is summed."""
        raise NotImplementedError

    def _result(self) -> tuple[float, ...] | str:
        """The values to store from the sum, or why the calibration fails."""
        raise NotImplementedError

    def _on_ground(self) -> bool:
        status = self._status
        return not status.armed and status.landed_state is LandedState.ON_GROUND

    def _report_progress(self, elapsed: float) -> None:
        percent = int(elapsed / self.SECONDS * (100 // self.STEP)) * self.STEP  # as PX4's
        if percent > self._progress:
            self._progress = percent
            self._say(M.MAV_SEVERITY_INFO, f"[cal] progress <{percent}>")

    def _finish(self) -> None:
        result = self._result()
        reason = result if isinstance(result, str) else self._store(result)
        if reason is not None:
            self._fail(reason)
            return
        self._say(M.MAV_SEVERITY_INFO, "[cal] progress <100>")
        self._stop()
        self._say(M.MAV_SEVERITY_INFO, f"[cal] calibration done: {self.NAME}")

    def _fail(self, why: str) -> None:
        """As PX4's gyro calibration says it: one text."""
        self._stop()
        self._say(M.MAV_SEVERITY_CRITICAL, f"[cal] calibration failed: {why}")

    def _stop(self) -> None:
        self.running = False
        self._collect(False)


class GyroCalibration(_Calibration):
    """One gyro calibration at a time (the module docstring): the mean rate at rest, added to
    CAL_GYRO0_*OFF."""

    NAME, SECONDS, STEP = "gyro", GYRO_SECONDS, 10

    def _measured(self, s: ImuSample) -> tuple[float, float, float]:
        return s.angular_rate

    def _result(self) -> tuple[float, ...] | str:
        n = self._count
        p, q, r = (v / n for v in self._sum)  # the mean rate at rest (FLU), old offsets off
        ox, oy, oz = self._status.settings.gyro_offset  # FRD
        return (ox + p, oy - q, oz - r)


def _moving(s: ImuSample) -> bool:
    p, q, r = s.angular_rate
    fx, fy, fz = s.specific_force
    return (math.sqrt(p * p + q * q + r * r) > MOTION_RATE
            or abs(math.sqrt(fx * fx + fy * fy + fz * fz) - G) > MOTION_ACCEL)



class LevelCalibration(_Calibration):
    """One level-horizon calibration at a time (the module docstring): the gravity direction's
    roll and pitch, turned into SENS_BOARD_X_OFF / _Y_OFF."""

    NAME, SECONDS, STEP = "level", LEVEL_SECONDS, 20
    MOTION = "motion during calibration"

    def _measured(self, s: ImuSample) -> tuple[float, float, float]:
        return s.specific_force

    def _result(self) -> tuple[float, ...] | str:
        """The mean gravity direction's roll and pitch (body FLU, Zhao et al. Eq. 2-3's ZYX
        angles: f = g (-sin theta, sin phi cos theta, cos phi cos theta) at rest), after the
        old board rotation: the new one in FRD degrees."""
        fx, fy, fz = self._sum
        roll, pitch = math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz))
        if abs(roll) > LEVEL_MAX_TILT:
            return "excess roll angle"
        if abs(pitch) > LEVEL_MAX_TILT:
            return "excess pitch angle"
        old_x, old_y = self._status.settings.board_offset
        old_roll, old_pitch, _ = flip_euler(math.radians(old_x), math.radians(old_y), 0.0)
        new = multiply(quaternion_from_euler(roll, pitch, 0.0),  # the old rotation, then this
                       quaternion_from_euler(old_roll, old_pitch, 0.0))
        new_roll, new_pitch, _ = flip_euler(*euler_from_quaternion(new))  # FLU -> FRD
        return (math.degrees(new_roll), math.degrees(new_pitch))

    def _fail(self, why: str) -> None:
        """As PX4's level calibration says it: why, then that it failed."""
        self._stop()
        self._say(M.MAV_SEVERITY_CRITICAL, f"[cal] {why}")
        self._say(M.MAV_SEVERITY_CRITICAL, "[cal] calibration failed: level")
