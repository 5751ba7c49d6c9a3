"""The conformance kits themselves (autopilot/control/conformance, and the estimator's,
autopilot/estimation/conformance.py): each accepts a correct implementation that is none of
ours, and each broken variant of it fails the one check its fault breaks, with a message that
says what and where. Run on the project's own: tests/unit/test_interfaces.py."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import pytest

from autopilot.control.conformance import (
    CHECKS,
    NonConformance,
    assert_conforms,
    check_controller,
    factory_of,
    load_factory,
    tilt_deg,
)
from autopilot.control.conformance.__main__ import main
from autopilot.control.interface import ControlOutput, Rotors
from autopilot.estimation.conformance import check_estimator
from autopilot.estimation.interface import ALL_GOOD, EstimatorStatus, VehicleEstimate
from sitl_common.airframe import VehicleParams
from sitl_common.config import ConfigError
from sitl_common.quaternions import Quaternion, quaternion_from_euler, wrap_pi
from sitl_common.samples import ImuSample, SensorFrame, TruthSample
from sitl_common.setpoints import AttitudeSetpoint, Setpoint
from tests.paths import ROOT

HERE = "tests.unit.test_conformance"
pytest_plugins = ["pytester"]  # runs pytest in process, for the --pyargs entry


class PdController:
    """A plain PD position loop with gravity compensation and an integrator on height, the
    thrust axis tilted at most ``tilt_max``, a PD attitude loop on ZYX Euler angles and its own
    mixing of the vehicle's Eq. 25 matrix, the rotor speeds clipped: correct, and written here
    without any of the project's control code."""

    name = "pd"
    signal_names: tuple[str, ...] = ("thrust", "roll_ref", "pitch_ref", "z_int")

    def __init__(self, vehicle: VehicleParams) -> None:
        self.vehicle = vehicle
        self.tilt_max = math.radians(45.0)
        self.period = 0.0
        self.reset()

    def reset(self) -> None:
        self.z_int = 0.0
        self.last_t: float | None = None
        self.reference: tuple[float, float, float] | None = None

    def attitude_reference(self) -> Quaternion:
        if self.reference is None:
            return (1.0, 0.0, 0.0, 0.0)
        return quaternion_from_euler(*self.reference)

    def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
        v = self.vehicle
        dt = 0.0 if self.last_t is None else t - self.last_t
        if self.period > 0.0:
            dt = min(dt, self.period)  # the step bound after a gap
        self.last_t = t
        e = [p - q for p, q in zip(sp.position, state.position, strict=True)]
        de = [p - q for p, q in zip(sp.velocity, state.velocity, strict=True)]
        self.z_int = max(-2.0, min(2.0, self.z_int + 0.5 * e[2] * dt))
        acc = [a + 1.0 * ei + 1.8 * di for a, ei, di in zip(sp.acceleration, e, de, strict=True)]
        up = max(acc[2] + self.z_int + v.gravity, 0.1 * v.gravity)
        roll_d, pitch_d = self.tilt(acc[0], acc[1], up, sp.yaw)
        self.reference = (roll_d, pitch_d, sp.yaw)
        thrust = v.mass * up / (math.cos(roll_d) * math.cos(pitch_d))
        roll, pitch, yaw = state.euler
        p, q, r = state.angular_rate
        torque = (v.jx * (-20.0 * (roll - roll_d) - 5.0 * p),
                  v.jy * (-20.0 * (pitch - pitch_d) - 5.0 * q),
                  v.jz * (-4.0 * wrap_pi(yaw - sp.yaw) - 2.0 * r))
        return ControlOutput(self.mix(thrust, torque), (thrust, roll_d, pitch_d, self.z_int))

    def tilt(self, ax: float, ay: float, up: float, yaw: float) -> tuple[float, float]:
        """(roll, pitch) putting the thrust along (ax, ay, up), the horizontal part shortened
        to keep ``tilt_max``."""
        horizontal = math.hypot(ax, ay)
        allowed = up * math.tan(self.tilt_max)
        if horizontal > allowed:
            ax, ay = ax * allowed / horizontal, ay * allowed / horizontal
        forward = math.cos(yaw) * ax + math.sin(yaw) * ay
        left = -math.sin(yaw) * ax + math.cos(yaw) * ay
        pitch = math.atan2(forward, up)
        roll = math.atan2(-left * math.cos(pitch), up)
        return roll, pitch

    def mix(self, thrust: float, torque: tuple[float, float, float]) -> Rotors:
        v = self.vehicle
        u = (thrust / v.lift_coefficient, torque[0] / (v.arm_length * v.lift_coefficient),
             torque[1] / (v.arm_length * v.lift_coefficient), torque[2] / v.yaw_coefficient)
        m = v.mixer_matrix
        squares = [sum(m[4 * i + j] * u[j] for j in range(4)) for i in range(4)]
        w1, w2, w3, w4 = (self.clip(math.copysign(math.sqrt(abs(s)), s)) for s in squares)
        return (w1, w2, w3, w4)

    def clip(self, w: float) -> float:
        return min(max(w, 0.0), self.vehicle.max_rotor_speed)


class NanAfterRepeat(PdController):
    """A height rate from a division by the tick's dt: NaN at a repeated time."""

    def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
        dt = 0.0 if self.last_t is None else t - self.last_t
        out = super().update(t, state, sp)
        rate = state.velocity[2] * dt / dt if dt > 0.0 else math.nan
        return out._replace(signals=out.signals[:3] + (rate,))


class Unclipped(PdController):
    def clip(self, w: float) -> float:
        return w


class NoTiltLimit(PdController):
    def tilt(self, ax: float, ay: float, up: float, yaw: float) -> tuple[float, float]:
        keep = self.tilt_max
        self.tilt_max = math.radians(89.9)
        try:
            return super().tilt(ax, ay, up, yaw)
        finally:
            self.tilt_max = keep


class TiltLimitAtConstruction(PdController):
    """Reads tilt_max once, when built: the limit the flight stack sets later is ignored."""

    def __init__(self, vehicle: VehicleParams) -> None:
        super().__init__(vehicle)
        self.built_with = self.tilt_max

    def tilt(self, ax: float, ay: float, up: float, yaw: float) -> tuple[float, float]:
        keep = self.tilt_max
        self.tilt_max = self.built_with
        try:
            return super().tilt(ax, ay, up, yaw)
        finally:
            self.tilt_max = keep


class ResetKeepsIntegrator(PdController):
    def reset(self) -> None:
        z_int = getattr(self, "z_int", 0.0)
        super().reset()
        self.z_int = z_int


class ResetKeepsClock(PdController):
    """Forgets the integrator but not the last tick's time: its first dt after a reset is the
    time since the last tick before it."""

    def reset(self) -> None:
        last_t = getattr(self, "last_t", None)
        super().reset()
        self.last_t = last_t


class ShortSignals(PdController):
    signal_names = ("thrust", "roll_ref", "pitch_ref", "z_int", "extra")


class TimeColumn(PdController):
    signal_names = ("t", "roll_ref", "pitch_ref", "z_int")


class RaisesOnGap(PdController):
    def update(self, t: float, state: VehicleEstimate, sp: Setpoint) -> ControlOutput:
        if self.last_t is not None and t - self.last_t > 0.1:
            raise ValueError("a gap")
        return super().update(t, state, sp)


def test_a_correct_controller_that_is_not_ours_conforms() -> None:
    assert check_controller(PdController) == []
    assert_conforms(PdController)


@pytest.mark.parametrize(("broken", "check", "says"), [
    (NanAfterRepeat, "outputs", "signal 3 is nan, not a finite number"),
    (RaisesOnGap, "outputs", "update raised ValueError: a gap"),
    (ShortSignals, "outputs", "4 signals for 5 signal names"),
    (TimeColumn, "names", "signal name 't' is the log's time column"),
    (Unclipped, "rotor limits", "rad/s, outside [0, "),
    (NoTiltLimit, "tilt limit", "beyond tilt_max 20.00 deg"),
    (TiltLimitAtConstruction, "tilt limit", "beyond tilt_max 20.00 deg"),
    (ResetKeepsIntegrator, "reset", "tick 0 (t = 100.000 s"),
    (ResetKeepsClock, "reset", "a fresh controller's"),
], ids=lambda x: x.__name__ if isinstance(x, type) else None)
def test_a_broken_controller_fails_the_check_its_fault_breaks(broken: type, check: str,
                                                              says: str) -> None:
    problems = check_controller(broken)
    assert [p.check for p in problems] == [check], problems
    assert says in problems[0].message
    assert "tick" in problems[0].message or check == "names"  # it says where
    with pytest.raises(NonConformance, match=f"{broken.__qualname__} breaks the Controller"):
        assert_conforms(broken)


def test_the_grid_drives_a_controller_to_its_tilt_and_rotor_limits() -> None:
    """The limits are really tested: the correct controller's attitude reference reaches each
    tilt limit of the kit, and its rotors both limits (else a law without them would pass)."""
    from autopilot.control.conformance import Run, default_vehicle

    run = Run(PdController, default_vehicle())
    for limit in (20.0, 45.0):
        tilts = [tilt_deg(r.attitude) for r in run.records
                 if math.isclose(r.tilt_max, math.radians(limit))]
        assert max(t for t in tilts if t is not None) == pytest.approx(limit, abs=1e-6)
    speeds = [w for r in run.records if isinstance(r.output, ControlOutput)
              for w in r.output.rotor_speeds]
    assert len(speeds) == 4 * len(run.records)
    assert min(speeds) == 0.0 and max(speeds) == run.vehicle.max_rotor_speed


def test_a_factory_that_raises_is_a_problem_not_a_crash() -> None:
    def broken(vehicle: VehicleParams) -> PdController:
        raise RuntimeError("no gains")

    problems = check_controller(broken, checks=("names",))
    assert [str(p) for p in problems] == ["names: RuntimeError: no gains"]
    assert set(CHECKS) == {"names", "outputs", "rotor limits", "tilt limit", "reset",
                           "attitude entry"}


class AttitudePd(PdController):
    """The PD controller with an attitude entry that flies level whatever it is asked."""

    def update_attitude(self, t: float, state: VehicleEstimate,
                        sp: AttitudeSetpoint) -> ControlOutput:
        level = Setpoint(state.position, state.velocity, (0.0, 0.0, 0.0), 0.0, 0.0)
        return self.update(t, state, level)


def test_the_attitude_entry_is_checked_when_a_controller_has_one() -> None:
    assert check_controller(PdController, checks=("attitude entry",)) == []  # none: nothing
    problems = check_controller(AttitudePd, checks=("attitude entry",))
    assert len(problems) == 1 and "the setpoint's" in problems[0].message, problems


def test_module_class_strings_load_with_importlib_or_say_why(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "kit_broken_module.py").write_text("x = 1 / 0\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ConfigError, match="importing kit_broken_module failed: ZeroDivision"):
        load_factory("kit_broken_module:X")
    assert load_factory(f"{HERE}:PdController") is PdController
    assert load_factory(f"{HERE}:NoTiltLimit.tilt") is NoTiltLimit.tilt
    for spec, says in [("PdController", "expected module:Class"),
                       ("tests.unit.no_such_module:X", "cannot import tests.unit.no_such_module"),
                       (f"{HERE}:Nope", "has no Nope"), (f"{HERE}:HERE", "not a class")]:
        with pytest.raises(ConfigError, match=says):
            load_factory(spec)


def test_the_command_line_prints_the_problems_and_exits_by_them(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main([f"{HERE}:PdController"]) == 0
    assert ("conforms (names, outputs, rotor limits, tilt limit, reset, attitude entry)"
            in capsys.readouterr().out)
    assert main([f"{HERE}:PdController", f"{HERE}:Unclipped"]) == 1
    out = capsys.readouterr().out
    assert f"{HERE}:Unclipped: breaks the Controller contract\n  rotor limits: '" in out
    assert main([f"{HERE}:Missing"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --controller") and err.count("\n") == 1  # one line


def test_pytest_runs_the_kit_on_a_class_named_on_its_command_line(
        pytester: pytest.Pytester) -> None:
    """``pytest --pyargs autopilot.control.conformance --controller module:Class``, in process:
    one test per check, failing the broken check only, with the kit's message."""
    result = pytester.runpytest("-p", "autopilot.control.conformance_plugin",  # installed or not
                                "--pyargs", "autopilot.control.conformance",
                                "--controller", f"{HERE}:PdController",
                                "--controller", f"{HERE}:ResetKeepsIntegrator")
    result.assert_outcomes(passed=2 * len(CHECKS) - 1, failed=1)
    result.stdout.fnmatch_lines(["*reset: after reset(), *"])
    assert "ResetKeepsIntegrator-reset" in result.stdout.str()


def test_the_pytest_option_is_an_installed_plugin() -> None:
    """``--controller`` needs no ``-p``: the package declares the plugin (pytest11 entry point
    in pyproject.toml; an editable install made before it was added needs ``pip install -e .``
    again)."""
    from importlib.metadata import entry_points

    plugins = {ep.name: ep.value for ep in entry_points(group="pytest11")}
    assert plugins.get("autopilot.control.conformance_plugin") == (
        "autopilot.control.conformance_plugin")


# --------------------------------------------------------------------------- estimators


def turning_frames(n: int = 50) -> list[SensorFrame]:
    """A bare IMU sample, then ``n`` frames with the truth of a vehicle turning and rolling."""
    frames = [SensorFrame(imu_at(0))]
    for k in range(1, n + 1):
        q = quaternion_from_euler(0.3 * math.sin(0.1 * k), 0.2, wrap_pi(3.0 + 0.05 * k))
        truth = TruthSample(k * 1000, (0.01 * k, 0.0, 2.0), (10.0, 0.0, 0.0), q, (0.1, 0.0, 0.5))
        frames.append(SensorFrame(imu_at(k * 1000), truth=truth))
    return frames


def imu_at(time_usec: int) -> ImuSample:
    return ImuSample(time_usec, (0.0, 0.0, 9.81), (0.1, 0.0, 0.5), (0.2, 0.0, 0.4), 1013.25,
                     0.0, 15.0)


class MocapEstimator:
    """The truth as a motion-capture system would give it, with ZYX angles of its own, and a
    step count logged: a correct estimator that is not one of ours."""

    name = "mocap"
    signal_names: tuple[str, ...] = ("steps",)

    def __init__(self) -> None:
        self.steps = 0
        self._status = EstimatorStatus(False, 0, "no pose yet")

    @property
    def status(self) -> EstimatorStatus:
        return self._status

    def signals(self) -> tuple[float, ...]:
        return (float(self.steps),)

    def update(self, frame: SensorFrame) -> VehicleEstimate | None:
        self.steps += 1
        s = frame.truth
        if s is None:
            self._status = EstimatorStatus(False, 0, "no pose yet")
            return None
        self._status = EstimatorStatus(True, ALL_GOOD)
        w, x, y, z = s.attitude
        euler = (math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                 math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
                 math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        return VehicleEstimate(s.time_usec, s.position, s.velocity, s.attitude, euler,
                               s.angular_rate)


class NedEuler(MocapEstimator):
    """Angles in the NED/FRD convention beside an NWU/FLU quaternion."""

    def update(self, frame: SensorFrame) -> VehicleEstimate | None:
        s = super().update(frame)
        return None if s is None else s._replace(euler=(s.euler[0], -s.euler[1], -s.euler[2]))


class StaleTime(MocapEstimator):
    def update(self, frame: SensorFrame) -> VehicleEstimate | None:
        s = super().update(frame)
        return None if s is None else s._replace(time_usec=s.time_usec - 1000)


class HealthyWithoutEstimate(MocapEstimator):
    @property
    def status(self) -> EstimatorStatus:
        return EstimatorStatus(True, ALL_GOOD)


class HealthyWithReason(MocapEstimator):
    @property
    def status(self) -> EstimatorStatus:
        return EstimatorStatus(True, ALL_GOOD, "all fine")


class NanSignal(MocapEstimator):
    def signals(self) -> tuple[float, ...]:
        return (math.nan,)


class NeverEstimates(MocapEstimator):
    def update(self, frame: SensorFrame) -> VehicleEstimate | None:
        super().update(frame)
        self._status = EstimatorStatus(False, 0, "never")
        return None


def test_a_correct_estimator_that_is_not_ours_conforms() -> None:
    assert check_estimator(MocapEstimator, turning_frames()) == []


@pytest.mark.parametrize(("broken", "check", "says"), [
    (NedEuler, "estimates", "frame 1 (time_usec 1000): euler ("),
    (StaleTime, "estimates", "the estimate is at time_usec 0, the frame at 1000"),
    (NeverEstimates, "estimates", "no estimate in 51 frames"),
    (HealthyWithoutEstimate, "status", "frame 0 (time_usec 0): healthy after an update that"),
    (HealthyWithReason, "status", "healthy with a reason: 'all fine'"),
    (NanSignal, "signals", "frame 1 (time_usec 1000): signals() (nan,) has a value"),
], ids=lambda x: x.__name__ if isinstance(x, type) else None)
def test_a_broken_estimator_fails_the_check_its_fault_breaks(broken: type, check: str,
                                                             says: str) -> None:
    problems = check_estimator(broken, turning_frames())
    assert [p.check for p in problems] == [check], problems
    assert says in problems[0].message


# --------------------------------------------------------------------------- the docs' examples


def docstring_example(doc: str | None) -> str:
    """The indented code block after the ``::`` of a module docstring, dedented."""
    assert doc is not None
    block = doc.split("::\n\n", 1)[1]
    lines = block.splitlines()
    return "\n".join(line[4:] for line in lines if line.startswith("    ") or not line.strip())


def test_the_interfaces_docstring_examples_conform() -> None:
    """The examples a researcher copies from autopilot/control/interface.py and
    autopilot/estimation/interface.py pass the kits as written."""
    import autopilot.control.interface as control
    import autopilot.estimation.interface as estimation
    from autopilot.control.mixer import allocate
    from autopilot.estimation.truth import TruthEstimator
    from autopilot.parameters import param

    names = {"math": math, "dataclass": dataclass, "param": param,
             "VehicleParams": VehicleParams, "VehicleEstimate": VehicleEstimate,
             "Setpoint": Setpoint, "ControlOutput": ControlOutput, "Quaternion": Quaternion,
             "allocate": allocate, "TruthEstimator": TruthEstimator,
             "EstimatorStatus": EstimatorStatus, "SensorFrame": SensorFrame}
    exec(docstring_example(control.__doc__), names)
    exec(docstring_example(estimation.__doc__), names)
    assert check_controller(names["HoverThrust"]) == []
    assert check_estimator(names["OffsetTruth"], turning_frames()) == []


def test_the_worked_example_of_examples_conforms() -> None:
    """The SE(3) controller of examples/ (README, "Your own controller"), loaded by file as
    ``sitl run`` loads it, built as the flight stack builds it (its own default gains)."""
    spec = f"{ROOT / 'examples' / 'se3_controller.py'}:Se3Controller"
    assert check_controller(factory_of(spec)) == []
