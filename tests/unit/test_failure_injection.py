"""The failure injector alone (``autopilot.failure_injection``): what each failure does to a
sensor frame and to the rotor commands, what is refused, and a scenario's
``[[autopilot.faults]]`` checked at the door."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from autopilot.failure_injection import (
    ACCEL,
    BARO,
    GPS,
    GPS_WRONG_OFFSET_M,
    GYRO,
    LINK,
    MAG,
    METRES_PER_DEG_LAT,
    MOTOR,
    NEVER,
    OFF,
    OK,
    STUCK,
    WRONG,
    FailureInjector,
    Fault,
    load_faults,
    problem,
)
from sitl.cli import main
from sitl_common.config import ConfigError
from sitl_common.samples import (
    SENSOR_ACCEL,
    SENSOR_ALL,
    SENSOR_BARO,
    SENSOR_GYRO,
    SENSOR_MAG,
    GpsSample,
    ImuSample,
    SensorFrame,
)

ROOT = Path(__file__).resolve().parents[2]


def imu(k: int) -> ImuSample:
    """A sample whose every value differs from step to step."""
    return ImuSample(k * 1000, (0.1 * k, 0.2, 9.8), (0.01 * k, 0.0, 0.0), (0.2, 0.0, 0.4 + k),
                     1000.0 - k, 100.0 + k, 15.0)


def frame(k: int, gps: bool = True) -> SensorFrame:
    fix = GpsSample(k * 1000, 47.0 + 1e-6 * k, 8.0, 500.0, (1.0 * k, 0.0, 0.0)) if gps else None
    return SensorFrame(imu(k), fix)


def test_nothing_in_force_touches_nothing() -> None:
    f = FailureInjector(4)
    assert f.due_usec == NEVER and not f.sensors_failed and not f.motor_failed
    one = frame(1)
    assert f.sensed(one) is one
    assert f.actuated((0.1, 0.2, 0.3, 0.4)) == (0.1, 0.2, 0.3, 0.4)


@pytest.mark.parametrize(("unit", "bits"), [(ACCEL, SENSOR_ACCEL), (GYRO, SENSOR_GYRO),
                                            (MAG, SENSOR_MAG), (BARO, SENSOR_BARO)])
def test_imu_sensor_off_clears_its_bits_and_stuck_holds_its_value(unit: int, bits: int) -> None:
    f = FailureInjector(4)
    f.inject(Fault(0.0, unit, OFF))
    assert f.due_usec == -1
    out = f.sensed(frame(1)).imu
    assert out.fields_updated == SENSOR_ALL & ~bits
    f.inject(Fault(0.0, unit, STUCK))
    first, later = f.sensed(frame(2)).imu, f.sensed(frame(7)).imu
    assert later.fields_updated == SENSOR_ALL
    fields = {ACCEL: ("specific_force",), GYRO: ("angular_rate",), MAG: ("magnetic_field",),
              BARO: ("pressure_hpa", "pressure_altitude", "temperature")}[unit]
    for name in fields:
        assert getattr(later, name) == getattr(first, name) == getattr(imu(2), name)
    others = [n for n in ("specific_force", "angular_rate", "magnetic_field", "pressure_hpa")
              if n not in fields]
    assert any(getattr(later, n) == getattr(imu(7), n) for n in others)
    f.inject(Fault(0.0, unit, OK))
    assert f.due_usec == NEVER
    again = frame(9)
    assert f.sensed(again) is again


def test_gps_off_stuck_wrong() -> None:
    f = FailureInjector(4)
    f.inject(Fault(0.0, GPS, OFF))
    assert f.sensed(frame(1)).gps is None
    f.inject(Fault(0.0, GPS, STUCK))
    held = f.sensed(frame(2)).gps
    later = f.sensed(frame(5)).gps
    assert held is not None and later is not None
    assert (later.lat_deg, later.velocity) == (held.lat_deg, held.velocity)
    assert later.time_usec == 5000  # still arriving at the receiver's rate
    assert f.sensed(frame(6, gps=False)).gps is None  # no fix due: none made up
    f.inject(Fault(0.0, GPS, WRONG))
    shifted = f.sensed(frame(3)).gps
    assert shifted is not None
    north = (shifted.lat_deg - frame(3).gps.lat_deg) * METRES_PER_DEG_LAT  # type: ignore[union-attr]
    assert north == pytest.approx(GPS_WRONG_OFFSET_M)
    f.inject(Fault(0.0, GPS, WRONG, value=-3.0))
    shifted = f.sensed(frame(3)).gps
    assert shifted is not None
    assert (shifted.lat_deg - 47.000003) * METRES_PER_DEG_LAT == pytest.approx(-3.0)


@pytest.mark.parametrize("thrust_command", [False, True])
def test_motor_off_stuck_and_weak(thrust_command: bool) -> None:
    f = FailureInjector(4, thrust_command)
    f.inject(Fault(0.0, MOTOR, OFF, 2))
    assert f.actuated((0.5, 0.5, 0.5, 0.5)) == (0.5, 0.0, 0.5, 0.5)
    f.inject(Fault(0.0, MOTOR, STUCK, 3))
    assert f.actuated((0.6, 0.6, 0.6, 0.6)) == (0.6, 0.0, 0.6, 0.6)
    assert f.actuated((0.9, 0.9, 0.9, 0.9)) == (0.9, 0.0, 0.6, 0.9)
    f.inject(Fault(0.0, MOTOR, WRONG, 4, 0.5))
    out = f.actuated((0.8, 0.8, 0.8, 0.8))
    # thrust halved: a thrust command by 0.5, a rotor-speed command by sqrt(0.5) (T ~ omega^2)
    assert out[3] == pytest.approx(0.4 if thrust_command else 0.8 * math.sqrt(0.5))
    f.inject(Fault(0.0, MOTOR, OK, 0))  # instance 0: every motor
    assert not f.motor_failed and f.actuated((0.8,) * 4) == (0.8,) * 4
    f.inject(Fault(0.0, MOTOR, WRONG, 0))  # no value: 50 % thrust
    assert f.actuated((1.0,) * 4)[0] == pytest.approx(0.5 if thrust_command else math.sqrt(0.5))


def test_link_and_schedule() -> None:
    f = FailureInjector(4, schedule=[Fault(2.0, LINK, OK), Fault(1.0, LINK, OFF)])
    assert f.due_usec == 1_000_000
    assert f.run_schedule(999_999) == [] and not f.link_off
    assert [x.type for x in f.run_schedule(1_000_000)] == [OFF] and f.link_off
    assert f.due_usec == 2_000_000
    f.run_schedule(5_000_000)
    assert not f.link_off and f.due_usec == NEVER


@pytest.mark.parametrize(("unit", "kind", "instance", "value"), [
    (5, OFF, 0, math.nan),  # optical flow: not simulated
    (MOTOR, 3, 1, math.nan),  # garbage
    (MOTOR, OFF, 5, math.nan),  # four motors
    (GPS, OFF, 2, math.nan),  # one receiver
    (MOTOR, WRONG, 1, 1.5),  # a thrust fraction
    (LINK, STUCK, 0, math.nan),
])
def test_unsupported(unit: int, kind: int, instance: int, value: float) -> None:
    assert problem(unit, kind, instance, value, 4) is not None


def test_supported_ones_pass() -> None:
    assert problem(MOTOR, WRONG, 1, 0.5, 4) is None
    assert problem(GPS, OK, 0, math.nan, 4) is None
    assert problem(BARO, STUCK, 1, math.nan, 4) is None


def test_the_motor_count_is_the_vehicles() -> None:
    assert problem(MOTOR, OFF, 6, math.nan, 6) is None
    assert "1-4" in str(problem(MOTOR, OFF, 6, math.nan, 4))
    f = FailureInjector(6)
    f.inject(Fault(0.0, MOTOR, OFF, 0))
    assert len(f.motors) == 6 and all(kind == OFF for kind, _ in f.motors)


def test_load_faults_names_the_key() -> None:
    faults = load_faults([{"t": 3, "unit": "motor", "type": "wrong", "instance": 1,
                           "value": 0.5}], "s.toml: [autopilot] faults", 4)
    assert faults == (Fault(3.0, MOTOR, WRONG, 1, 0.5),)
    for item, key in (({"t": 1, "unit": "motor", "type": "off", "when": 2}, "when"),
                      ({"t": 1, "unit": "rotor", "type": "off"}, "unit"),
                      ({"t": 1, "unit": "gps", "type": "broken"}, "type"),
                      ({"t": -1, "unit": "gps", "type": "off"}, "t"),
                      ({"unit": "gps", "type": "off"}, "t"),
                      ({"t": 1, "unit": "motor", "type": "off", "instance": 7}, "instance"),
                      ({"t": 1, "unit": "motor", "type": "off", "value": 0.5}, "value"),
                      ({"t": 1, "unit": "battery", "type": "wrong", "value": 0.5}, "value")):
        with pytest.raises(ConfigError, match="s.toml") as err:
            load_faults([item], "s.toml: [autopilot] faults", 4)
        assert key in str(err.value)
    with pytest.raises(ConfigError, match="list of tables"):
        load_faults({"t": 1}, "s.toml: [autopilot] faults", 4)


def test_a_bad_fault_in_a_scenario_exits_2_naming_file_and_key(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "bad.toml"
    text = (ROOT / "missions/scenarios/zhao2020_sec4.toml").read_text()
    text = text.replace('"../', f'"{ROOT}/missions/')
    scenario.write_text(text + '\n[[autopilot.faults]]\nt = 5.0\nunit = "motor"\n'
                        'type = "off"\nwhen = 2\n')
    assert main(["run", str(scenario), "--in-process", "--no-plots",
                 "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(scenario) in err[0] and "when" in err[0], err
