"""The compiled kernels (numba) and the same source run by CPython (``SITL_JIT=0``) give the same
bits (sitl_common/jit.py): the plant's physics and its IMU truth (both vehicles, motor lag
included; the paper's disturbance, and a gusty wind with a sum of the paper's, a constant and a
sinusoidal disturbance, each evaluated inside the physics step by its compiled form) and the HSMO
controller's tick (composite and traditional, every gain file's settings and the sub-steps, the
boundary layer and the slew limit) and the trajectory spline are driven through random inputs,
saturation included, once in a process with the JIT and once in one without, and every output is
compared as hex floats."""

from __future__ import annotations

import math
import os
import random
import subprocess
import sys
from dataclasses import replace

import pytest

from autopilot.control.gains import Gains, load_gains
from autopilot.control.hsmo_controller import HsmoController
from autopilot.estimation.interface import VehicleEstimate
from autopilot.navigation.trajectory import SampledTrajectory
from plant.build import build_plant
from plant.disturbances import (
    ConstantDisturbance,
    NoDisturbance,
    SinusoidalDisturbance,
    SumDisturbance,
    Zhao2020Disturbance,
)
from sitl_common import aot
from sitl_common.airframe import load_vehicle
from sitl_common.jit import hypot
from sitl_common.quaternions import (
    euler_from_quaternion,
    euler_kernel,
    quaternion_from_euler,
    rotate_inverse,
    rotate_inverse_kernel,
)
from sitl_common.samples import ActuatorCommand
from sitl_common.scenario import load_scenario
from sitl_common.setpoints import Setpoint
from tests.paths import ROOT

SCENARIO = ROOT / "missions" / "scenarios" / "zhao2020_sec4.toml"
VEHICLES = ("zhao2020_table1.toml", "px4_quad_x.toml")
GAINS = ("paper_sec41.toml", "tuned_heading.toml", "applied_inputs.toml", "beyond_paper.toml")
STEPS = 400


def _plant_trace(vehicle: str, rng: random.Random, windy: bool = False) -> list[float]:
    """The plant's log rows and IMU samples under random rotor commands (held for a few steps,
    often at the limits), through the paper's disturbance (``windy``: a gusty wind, which the
    physics step takes as arguments, and a sum of disturbances)."""
    scenario = load_scenario(SCENARIO)
    if windy:
        scenario = replace(scenario, plant=dict(scenario.plant, disturbance={
            "model": "sum", "terms": [{"model": "zhao2020_sec41", "scale": 0.5},
                                      {"model": "constant", "force": [0.5, 0.0, 1.0]},
                                      {"model": "sinusoid", "frequency_hz": 0.7,
                                       "force_amplitude": [1.0, -2.0, 0.5],
                                       "torque_offset": [0.01, 0.0, -0.02],
                                       "torque_amplitude": [0.01, 0.02, 0.0]}]}))
    plant = build_plant(scenario, vehicle=ROOT / "missions" / "vehicles" / vehicle,
                        wind=ROOT / "missions" / "wind" / "gusty.toml" if windy else None)
    out: list[float] = []
    fractions = (0.0, 0.0, 0.0, 0.0)
    for k in range(STEPS):
        frame = plant.sense(k)
        imu = frame.imu
        out.extend((*imu.specific_force, *imu.magnetic_field, imu.pressure_hpa))
        if k % 7 == 0:
            fractions = tuple(min(1.0, max(0.0, rng.uniform(-0.2, 1.2))) for _ in range(4))
        plant.apply(ActuatorCommand(frame.time_usec, fractions, True))  # type: ignore[arg-type]
        out.extend(plant.log_row())
        plant.advance()
    return out


def _controller_trace(gains: Gains, composite: bool, rng: random.Random) -> list[float]:
    """The controller's rotor speeds and signals for a random walk of estimates and setpoints
    (large enough errors to saturate the rotors and the tilt limit)."""
    controller = HsmoController(load_vehicle(ROOT / "missions" / "vehicles" / VEHICLES[0]),
                                gains, composite=composite, tilt_max=math.radians(60.0))
    state = [rng.gauss(0.0, 1.0) for _ in range(12)]
    out: list[float] = []
    for k in range(STEPS):
        state = [s + rng.gauss(0.0, 0.05) for s in state]
        euler = (state[6] * 0.3, state[7] * 0.3, state[8] * 3.0)
        estimate = VehicleEstimate(k * 1000, tuple(state[0:3]), tuple(state[3:6]),  # type: ignore
                                   quaternion_from_euler(*euler), euler, tuple(state[9:12]))
        sp = Setpoint((rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(0, 5)),
                      (rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1)),
                      (rng.gauss(0, 2), rng.gauss(0, 2), rng.gauss(0, 2)),
                      rng.uniform(-4.0, 4.0), 0.0)
        if k == STEPS // 2:
            controller.reset()  # a landing and a new take-off: the memory starts afresh
        result = controller.update(k * 1e-3, estimate, sp)
        out.extend(result.rotor_speeds)
        out.extend(result.signals)
    return out


def _spline_trace(rng: random.Random) -> list[float]:
    """The paper's spiral sampled (its kernel, ``spline_sample``) forwards as flown, then at
    random times, before its start and past its end included."""
    traj = SampledTrajectory.from_csv(ROOT / "missions" / "trajectories" / "zhao2020_spiral.csv")
    times = [k * 1e-3 for k in range(0, 30_001, 7)]
    times += [rng.uniform(-1.0, traj.duration + 1.0) for _ in range(STEPS * 5)]
    out: list[float] = []
    for t in times:
        sp = traj.sample(t)
        out.extend((*sp.position, *sp.velocity, *sp.acceleration, sp.yaw, sp.yaw_rate))
    return out


def trace() -> list[str]:
    """Every kernel output of the drives above, as hex floats."""
    rng = random.Random(20201103)
    values: list[float] = []
    for vehicle in VEHICLES:
        values += _plant_trace(vehicle, rng)
        values += _plant_trace(vehicle, rng, windy=True)
    gain_sets = [load_gains(ROOT / "missions" / "gains" / g) for g in GAINS]
    gain_sets.append(replace(Gains(), observer_substeps=3.0, rotor_slew=2000.0,
                             observer_start="zero", phi=(0.01, 0.02, 0.001)))
    for gains in gain_sets:
        for composite in (True, False):
            values += _controller_trace(gains, composite, rng)  # type: ignore[arg-type]
    values += [hypot(x, y) for x, y in _hypot_inputs(rng)]
    values += _spline_trace(rng)
    return [float(v).hex() for v in values]


def _hypot_inputs(rng: random.Random, n: int = 20_000) -> list[tuple[float, float]]:
    out = []
    for _ in range(n):
        e = rng.choice((0, 0, 1, 3, -3, 10, -10, 100, -100, 300, -300))
        out.append((rng.uniform(-1, 1) * 10.0**e,
                    rng.uniform(-1, 1) * 10.0 ** (e + rng.choice((0, 0, 1, -1, 5)))))
    return out + [(0.0, 0.0), (3.0, 4.0), (math.inf, math.nan), (math.nan, 1.0), (-0.0, 2.0)]


def test_hypot_is_cpythons() -> None:
    """The kernels' hypot (the tilt limit's) is CPython's math.hypot bit for bit: libm's,
    which numba would call, is not (it changed the traditional controller's flight with
    beyond_paper.toml at t = 0.573 s, where the tilt limit binds)."""
    for x, y in _hypot_inputs(random.Random(7)):
        got, want = hypot(x, y), math.hypot(x, y)
        assert got == want or (math.isnan(got) and math.isnan(want)), (x, y, got, want)


def _bits(values: tuple[float, ...]) -> list[str]:
    return [float(v).hex() for v in values]


def test_the_kernel_rotate_inverse_is_rotate_inverse() -> None:
    """The IMU truth kernel's rotation is :func:`rotate_inverse` bit for bit (the plant sensed
    through rotate_inverse before its physics step returned the IMU truth)."""
    rng = random.Random(3)
    for _ in range(20_000):
        q = quaternion_from_euler(rng.uniform(-4, 4), rng.uniform(-2, 2), rng.uniform(-4, 4))
        v = (rng.gauss(0, 10), rng.gauss(0, 10), rng.gauss(0, 10))
        assert _bits(rotate_inverse_kernel(q, v)) == _bits(rotate_inverse(q, v)), (q, v)


def test_the_log_row_euler_angles_are_euler_from_quaternion() -> None:
    """The log row kernel's Euler angles are :func:`euler_from_quaternion` bit for bit (level,
    upside down and at +-90 deg of pitch among them)."""
    rng = random.Random(4)
    special = [(1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0),
               quaternion_from_euler(0.3, math.pi / 2, -1.0), (-1.0, 0.0, -0.0, 0.0)]
    for i in range(20_000):
        q = special[i] if i < len(special) else quaternion_from_euler(
            rng.uniform(-4, 4), rng.uniform(-2, 2), rng.uniform(-4, 4))
        assert _bits(euler_kernel(q)) == _bits(euler_from_quaternion(q)), q


def test_zhao2020_kernel_is_the_section_41_formula() -> None:
    """The disturbance kernel is the formula Zhao2020Disturbance evaluated before it had one,
    operation for operation, at the times the physics step takes (t, t + dt/2, t + dt)."""
    rng = random.Random(5)
    for _ in range(2_000):
        d = Zhao2020Disturbance(rng.uniform(0, 0.1), rng.uniform(0, 0.1), rng.uniform(0, 0.1),
                                rng.uniform(0, 3), rng.uniform(-3, 3))
        t_usec = rng.randrange(0, 10**9)
        for t in (t_usec * 1e-6, t_usec * 1e-6 + 0.001 / 2, t_usec * 1e-6 + 0.001):
            sf = d.scale * (1.0 + math.sin(0.3 * math.pi * t + d.phase_rad))
            st = d.scale * (1.0 + math.sin(0.2 * math.pi * t + d.phase_rad))
            force, torque = d.evaluate(t)
            assert _bits(force + torque) == _bits((-4.0 * sf, 2.4 * sf, -2.4 * sf, -d.jx * st,
                                                   d.jy * st, -2 * d.jz * st))


def test_the_other_disturbance_kernels_are_their_formulas() -> None:
    """A sinusoid is offset + amplitude sin(2 pi f t + phase) per axis, a constant its values,
    a sum its terms added from zero in order (a sum within a sum added flat), none zero."""
    rng = random.Random(6)
    for _ in range(500):
        v = [tuple(rng.uniform(-5, 5) for _ in range(3)) for _ in range(4)]
        f, phase, t = rng.uniform(0, 20), rng.uniform(-3, 3), rng.uniform(0, 1000)
        sine = SinusoidalDisturbance(f, v[0], v[1], v[2], v[3], phase)
        s = math.sin(2 * math.pi * f * t + phase)
        want = tuple(o + a * s for o, a in zip(v[0] + v[2], v[1] + v[3], strict=True))
        assert _bits(sum(sine.evaluate(t), ())) == _bits(want)
        constant = ConstantDisturbance(v[0], v[1])
        assert sum(constant.evaluate(t), ()) == v[0] + v[1]
        paper = Zhao2020Disturbance(0.01, 0.02, 0.03)
        total = SumDisturbance((constant, SumDisturbance((sine, paper))))
        parts = [sum(d.evaluate(t), ()) for d in (constant, sine, paper)]
        added = tuple(0.0 + a + b + c for a, b, c in zip(*parts, strict=True))
        assert _bits(sum(total.evaluate(t), ())) == _bits(added)
    assert NoDisturbance().evaluate(1.0) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def _trace_in(jit: str, ahead_of_time: str = "1") -> tuple[list[str], str]:
    """The trace's values in a fresh process, and which code ran its kernels there."""
    env = dict(os.environ, SITL_JIT=jit, SITL_AOT=ahead_of_time)
    done = subprocess.run(
        [sys.executable, "-c", "from tests.unit.test_jit_equal import trace; "
         "from sitl_common.jit import compiled_by; "
         "print('\\n'.join(trace())); print(compiled_by())"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=True)
    *values, said = done.stdout.strip().split("\n")
    return values, said


@pytest.mark.io
@pytest.mark.parametrize("ahead_of_time", ["1", "0"], ids=["ahead-of-time-if-built", "jit"])
def test_compiled_kernels_equal_python_bit_for_bit(ahead_of_time: str) -> None:
    """numba's JIT (SITL_AOT=0) and, where it is built, the ahead-of-time module
    (sitl_common/aot.py) against CPython."""
    (compiled, said), (python, _) = _trace_in("1", ahead_of_time), _trace_in("0")
    expected = ("ahead of time" if ahead_of_time == "1" and aot.built() else "numba's JIT")
    assert said == expected  # no call of the ahead-of-time trace went to numba
    assert len(compiled) == len(python) > 10_000
    first = next((i for i, (a, b) in enumerate(zip(compiled, python, strict=True)) if a != b),
                 None)
    assert first is None, f"value {first}: compiled {compiled[first]} != python {python[first]}"


@pytest.mark.io
def test_the_two_modes_are_really_two() -> None:
    """The switch works: once a kernel has been called, it is a numba dispatcher with the JIT
    and the plain function without, numba not even imported (else the test above would compare
    one mode with itself)."""
    probe = ("import sys, autopilot.control.hsmo_controller as hc; "
             "from tests.unit.test_jit_equal import _controller_trace; import random; "
             "from autopilot.control.gains import Gains; "
             "_controller_trace(Gains(), True, random.Random(1)); "
             "print(type(hc.hsmo_step).__module__, 'numba' in sys.modules)")
    kinds = {}
    for jit, ahead_of_time in (("1", "0"), ("0", "1")):
        done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, check=True,
                              env=dict(os.environ, SITL_JIT=jit, SITL_AOT=ahead_of_time),
                              capture_output=True, text=True)
        kinds[jit] = done.stdout.strip()
    assert kinds["1"].startswith("numba") and kinds["1"].endswith("True")
    assert kinds["0"] == "builtins False"
