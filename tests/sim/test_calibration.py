"""The gyro calibration and the IMU streams on the flight stack of the shared loop, fed IMU
samples with a known gyro bias: the offsets are the bias (FRD), motion or arming fails it with
PX4's messages, and HIGHRES_IMU / SCALED_IMU come at their interval in sample time, in FRD."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from autopilot.flight_stack import _board_rotation, _levelled
from autopilot.gcs.calibration import GYRO_SECONDS, LEVEL_SECONDS, GyroCalibration, LevelCalibration
from autopilot.gcs.imu_stream import ImuStream
from sitl_common.samples import ImuSample, SensorFrame
from tests.sim.inprocess import Flight

BIAS_FLU = (0.004, -0.003, 0.002)  # rad/s


def sample(t_usec: int, rate: tuple[float, float, float] = BIAS_FLU) -> ImuSample:
    return ImuSample(t_usec, (0.1, 0.2, 9.80665), rate, (0.2, 0.0, -0.4), 950.0, 500.0, 20.0)


def calibration(f: Flight) -> tuple[GyroCalibration, list[str], list[tuple[float, ...]]]:
    said: list[str] = []
    stored: list[tuple[float, ...]] = []

    def store(offsets: tuple[float, float, float]) -> None:
        stored.append(offsets)
        f.set_params(CAL_GYRO0_XOFF=offsets[0], CAL_GYRO0_YOFF=offsets[1],
                     CAL_GYRO0_ZOFF=offsets[2])

    cal = GyroCalibration(f.commander.status, store, lambda _, text: said.append(text),
                          lambda on: None)
    return cal, said, stored


def test_the_offsets_are_the_gyro_bias_in_frd_and_the_stack_takes_them_off() -> None:
    f = Flight()
    cal, said, stored = calibration(f)
    assert cal.start() == (M.MAV_RESULT_ACCEPTED, "[cal] calibration started: 2 gyro")
    period = 4000  # us: a 250 Hz gyro
    cal.feed([sample(k * period) for k in range(round(GYRO_SECONDS * 1e6 / period) + 1)])
    assert said[-1] == "[cal] calibration done: gyro" and "[cal] progress <50>" in said
    (x, y, z), = stored
    assert (round(x, 9), round(y, 9), round(z, 9)) == (0.004, 0.003, -0.002)  # FRD
    f.run(0.05)  # at rest on the ground: this scenario's ideal gyro reads 0
    imu = f.stack.imu
    assert imu is not None  # the sample the estimator got: the offsets (FLU) taken off
    assert all(abs(m + b) < 1e-12 for m, b in zip(imu.angular_rate, BIAS_FLU, strict=True))


def test_motion_or_arming_fails_the_calibration_with_pxs_messages() -> None:
    f = Flight()
    cal, said, stored = calibration(f)
    cal.start()
    cal.feed([sample(0), sample(4000, (0.5, 0.0, 0.0))])  # turned by hand
    assert said[-1] == "[cal] calibration failed: motion" and not stored and not cal.running
    assert f.commander.arm() is None
    result, text = cal.start()
    assert result == M.MAV_RESULT_TEMPORARILY_REJECTED and "armed" in text


def test_imu_streams_at_their_interval_in_sample_time_in_frd() -> None:
    stream = ImuStream()
    stream.set_interval(M.MAVLINK_MSG_ID_HIGHRES_IMU, 5000)  # 200 Hz
    stream.set_interval(M.MAVLINK_MSG_ID_SCALED_IMU, 1000)  # faster than the 250 Hz sensor
    assert stream.wanted
    for k in range(251):  # 1 s at 250 Hz
        stream.record(sample(k * 4000))
    out = stream.messages(stream.drain())
    highres = [m for m in out if m.get_type() == "HIGHRES_IMU"]
    scaled = [m for m in out if m.get_type() == "SCALED_IMU"]
    assert len(highres) == 201 and len(scaled) == 251  # 200 Hz; every sample, once
    h = highres[0]
    assert (h.xacc, h.yacc, h.zacc) == (0.1, -0.2, -9.80665)  # FLU -> FRD
    assert (h.xgyro, h.ygyro, h.zgyro) == (0.004, 0.003, -0.002)
    s = scaled[0]
    assert (s.xacc, s.zacc, s.xgyro, s.temperature) == (10, -1000, 4, 2000)  # mG, mrad/s, cdegC
    stream.set_interval(M.MAVLINK_MSG_ID_HIGHRES_IMU, -1)
    stream.set_interval(M.MAVLINK_MSG_ID_SCALED_IMU, -1)
    assert not stream.wanted


def level(f: Flight) -> tuple[LevelCalibration, list[str], list[tuple[float, ...]]]:
    said: list[str] = []
    stored: list[tuple[float, ...]] = []

    def store(offsets: tuple[float, float]) -> None:
        stored.append(offsets)
        f.set_params(SENS_BOARD_X_OFF=offsets[0], SENS_BOARD_Y_OFF=offsets[1])

    cal = LevelCalibration(f.commander.status, store, lambda _, text: said.append(text),
                           lambda on: None)
    return cal, said, stored


def tilted(t_usec: int, roll: float, pitch: float) -> ImuSample:
    """At rest with the IMU rolled and pitched in the body (FLU, rad): gravity's direction."""
    g = 9.80665
    force = (-g * math.sin(pitch), g * math.sin(roll) * math.cos(pitch),
             g * math.cos(roll) * math.cos(pitch))
    return ImuSample(t_usec, force, (0.0, 0.0, 0.0), (0.2, 0.0, -0.4), 950.0, 500.0, 20.0)


def test_the_level_calibration_finds_the_imus_tilt_and_the_stack_takes_it_out() -> None:
    f = Flight()
    cal, said, stored = level(f)
    assert cal.start() == (M.MAV_RESULT_ACCEPTED, "[cal] calibration started: 2 level")
    period = 4000
    n = round(LEVEL_SECONDS * 1e6 / period) + 1
    cal.feed([tilted(k * period, math.radians(3.0), math.radians(-2.0)) for k in range(n)])
    assert said[-1] == "[cal] calibration done: level" and "[cal] progress <40>" in said
    (x, y), = stored
    assert (round(x, 6), round(y, 6)) == (3.0, 2.0)  # FRD degrees: roll 3, pitch +2 (nose up)
    # the same IMU, its samples now turned by the stack: level, so a second calibration
    # keeps the offsets (the new rotation is the measured one after the old)
    raw = tilted(0, math.radians(3.0), math.radians(-2.0))
    board = _board_rotation(f.commander.settings)
    assert board is not None
    frame = SensorFrame(raw)
    levelled = _levelled(frame, board).imu.specific_force
    assert abs(levelled[0]) < 1e-9 and abs(levelled[1]) < 1e-9
    cal.start()
    cal.feed([_levelled(SensorFrame(tilted(k * period, math.radians(3.0), math.radians(-2.0)),
                                    ), board).imu for k in range(n)])
    assert said[-1] == "[cal] calibration done: level"
    assert [round(v, 6) for v in stored[-1]] == [3.0, 2.0]


def test_the_estimator_flies_on_the_board_offsets() -> None:
    """A wrong SENS_BOARD_X_OFF tilts the estimate of a level vehicle (the IMU's samples are
    turned by it before the estimator); the level calibration on the stack's own samples takes
    it back out."""
    f = Flight()
    f.set_params(SENS_BOARD_X_OFF=4.0)
    f.run(5.0)
    assert f.stack.state is not None
    assert math.degrees(f.stack.state.euler[0]) == pytest.approx(-4.0, abs=0.5)
    cal, said, stored = level(f)
    cal.start()

    def fed() -> bool:
        """The step's IMU sample to the calibration, as the link tick hands it; done?"""
        imu = f.stack.imu
        assert imu is not None
        cal.feed([imu])
        return not cal.running

    f.run(1.0, until=fed)
    assert said[-1] == "[cal] calibration done: level", said
    assert all(abs(v) < 0.3 for v in stored[-1]), stored
    f.run(0.1)
    fx, fy, fz = f.stack.imu.specific_force  # type: ignore[union-attr]
    assert abs(math.degrees(math.atan2(fy, fz))) < 0.3  # the estimator's samples: level
    f.run(20.0)  # the filter follows (its gyro-bias state overshoots by a degree or two first)
    assert abs(math.degrees(f.stack.state.euler[0])) < 1.0


def test_motion_or_too_much_tilt_fails_the_level_calibration_as_px4_says_it() -> None:
    f = Flight()
    cal, said, stored = level(f)
    cal.start()
    moving = sample(4000, (0.5, 0.0, 0.0))
    cal.feed([tilted(0, 0.0, 0.0), moving])
    assert said[-2:] == ["[cal] motion during calibration", "[cal] calibration failed: level"]
    cal.start()
    cal.feed([tilted(k * 4000, 1.0, 0.0) for k in range(200)])  # 57 deg: on its side
    assert said[-2:] == ["[cal] excess roll angle", "[cal] calibration failed: level"]
    assert not stored and not cal.running
