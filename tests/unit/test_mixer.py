"""Rotor allocation (Eq. 25) against the rotor model (Eq. 1) of Zhao et al. (2020).

Expected values are computed here from first principles: the rotor positions of the "+" frame
(Fig. 1), thrust k_L omega^2 along +z_b, reaction torque b omega^2 opposite to each rotor's spin,
and the matrix printed in Eq. 25.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from autopilot.control.mixer import allocate, rotor_speeds_squared
from sitl_common.airframe import load_vehicle, rotor_wrench

VEHICLE_FILE = Path(__file__).resolve().parents[2] / "missions/vehicles/zhao2020_table1.toml"


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle(VEHICLE_FILE)


def wrench_first_principles(vehicle, omega) -> np.ndarray:
    """(U_L, tau_x, tau_y, tau_z) from rotor positions and spin directions (FLU body frame)."""
    arm = vehicle.arm_length
    positions = [(arm, 0, 0), (0, arm, 0), (-arm, 0, 0), (0, -arm, 0)]  # rotors 1..4
    # Rotors 1, 3 spin counter-clockwise seen from above (+z), so their drag torque on the body
    # is clockwise (-z); rotors 2, 4 spin clockwise and push the body counter-clockwise (+z).
    spin_reaction = [-1.0, 1.0, -1.0, 1.0]
    force = np.zeros(3)
    torque = np.zeros(3)
    for r, s, w in zip(positions, spin_reaction, omega, strict=True):
        f = np.array([0.0, 0.0, vehicle.lift_coefficient * w * w])
        force += f
        torque += np.cross(np.array(r, dtype=float), f)
        torque[2] += s * vehicle.yaw_coefficient * w * w
    assert force[0] == 0.0 and force[1] == 0.0
    return np.array([force[2], *torque])


def test_table1_vehicle_loaded(vehicle):
    assert vehicle.mass == pytest.approx(0.8)
    assert vehicle.lift_coefficient == pytest.approx(2.98e-5)
    assert vehicle.yaw_coefficient == pytest.approx(2e-6)
    assert vehicle.arm_length == pytest.approx(0.165)
    # 6000 r/min in rad/s
    assert vehicle.max_rotor_speed == pytest.approx(6000.0 * 2 * math.pi / 60.0, rel=1e-12)


def test_rotor_wrench_matches_geometry(vehicle):
    rng = np.random.default_rng(1)
    for _ in range(50):
        omega = rng.uniform(0.0, vehicle.max_rotor_speed, 4)
        expected = wrench_first_principles(vehicle, omega)
        got = np.array(rotor_wrench(vehicle, tuple(omega)))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


def test_rotor_speeds_squared_is_the_printed_eq25_matrix(vehicle):
    m25 = np.array([
        [0.25, 0.0, -0.5, -0.25],
        [0.25, 0.5, 0.0, 0.25],
        [0.25, 0.0, 0.5, -0.25],
        [0.25, -0.5, 0.0, 0.25],
    ])
    k_l, arm, b = vehicle.lift_coefficient, vehicle.arm_length, vehicle.yaw_coefficient
    rng = np.random.default_rng(2)
    for _ in range(50):
        lift = rng.uniform(0.0, 30.0)
        tx, ty = rng.uniform(-0.5, 0.5, 2)
        tz = rng.uniform(-0.05, 0.05)
        expected = m25 @ np.array([lift / k_l, tx / (arm * k_l), ty / (arm * k_l), tz / b])
        got = np.array(rotor_speeds_squared(vehicle.mixer, lift, tx, ty, tz))
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-6)


def test_allocate_inverts_eq1_for_feasible_wrenches(vehicle):
    rng = np.random.default_rng(3)
    w_max = vehicle.max_rotor_speed
    for _ in range(200):
        omega = rng.uniform(0.05 * w_max, 0.95 * w_max, 4)
        wrench = wrench_first_principles(vehicle, omega)
        # speeds back
        got = np.array(allocate(vehicle, *wrench))
        np.testing.assert_allclose(got, omega, rtol=1e-9)
        # and the squared speeds, before limits
        sq = np.array(rotor_speeds_squared(vehicle.mixer, *wrench))
        np.testing.assert_allclose(sq, omega**2, rtol=1e-9)
        # wrench -> speeds -> wrench
        np.testing.assert_allclose(np.array(rotor_wrench(vehicle, tuple(got))), wrench,
                                   rtol=1e-9, atol=1e-12 * np.abs(wrench).max())


def _saturated(vehicle, omega) -> int:
    """How many rotors sit at a limit (0 or omega_max)."""
    return sum(w in (0.0, vehicle.max_rotor_speed) for w in omega)


def test_yaw_gives_way_first(vehicle):
    """A yaw torque the rotors cannot add to the tilt torques is cut to what fits; lift, roll
    and pitch torques stay exact."""
    weight = vehicle.mass * vehicle.gravity
    tx, ty = 0.05 * weight * vehicle.arm_length, -0.03 * weight * vehicle.arm_length
    tz = 2.0 * weight * vehicle.yaw_coefficient / vehicle.lift_coefficient  # far too much
    assert min(rotor_speeds_squared(vehicle.mixer, weight, tx, ty, tz)) < 0
    omega = allocate(vehicle, weight, tx, ty, tz)
    lift, *torque = rotor_wrench(vehicle, omega)
    assert lift == pytest.approx(weight, rel=1e-9)
    assert torque[:2] == pytest.approx([tx, ty], rel=1e-9)
    assert 0.0 < torque[2] < tz and _saturated(vehicle, omega) >= 1  # as much yaw as fits


def test_then_the_lift_moves_so_roll_and_pitch_fit(vehicle):
    """A roll torque that needs a negative squared speed at this lift is still produced in
    full: the lift rises as little as it must (the attitude before the height)."""
    hover_lift = vehicle.mass * vehicle.gravity
    tx = 0.8 * hover_lift * vehicle.arm_length  # rotor 4 would need U/k_L (0.25 - 0.4) < 0
    assert rotor_speeds_squared(vehicle.mixer, hover_lift, tx, 0.0, 0.0)[3] < 0
    omega = allocate(vehicle, hover_lift, tx, 0.0, 0.3)
    lift, *torque = rotor_wrench(vehicle, omega)
    assert torque[0] == pytest.approx(tx, rel=1e-9) and torque[1] == pytest.approx(0.0, abs=1e-9)
    assert torque[2] == pytest.approx(0.0, abs=1e-12)  # yaw went first
    assert omega[3] == 0.0 and lift > hover_lift  # raised just enough
    assert all(0.0 <= w <= vehicle.max_rotor_speed for w in omega)


def test_last_roll_and_pitch_shrink_together_and_lift_is_centred(vehicle):
    w_max = vehicle.max_rotor_speed
    k_l, arm = vehicle.lift_coefficient, vehicle.arm_length
    lift = 4 * k_l * (0.9 * w_max) ** 2
    # 0.5 tau / (l k_L) = 1.8 omega_max^2 on both axes: a spread the rotors cannot span
    tx = ty = 3.6 * arm * k_l * w_max**2
    omega = allocate(vehicle, lift, tx, ty, 0.0)
    _, *torque = rotor_wrench(vehicle, omega)
    assert torque[0] == pytest.approx(torque[1], rel=1e-9) and torque[0] > 0  # direction kept
    assert max(omega) == pytest.approx(w_max) and min(omega) == pytest.approx(0.0, abs=1e-4)
    # every rotor above the limit: all at the limit
    omega = allocate(vehicle, 4 * k_l * (1.5 * w_max) ** 2, 0.0, 0.0, 0.0)
    assert omega == (w_max, w_max, w_max, w_max)


def test_hover_gives_equal_speeds_at_hover_rotor_speed(vehicle):
    weight = vehicle.mass * vehicle.gravity
    expected = math.sqrt(weight / (4 * vehicle.lift_coefficient))
    assert vehicle.hover_rotor_speed == pytest.approx(expected, rel=1e-12)
    rpm = vehicle.hover_rotor_speed * 60.0 / (2 * math.pi)
    assert 2400.0 < rpm < 2500.0  # the paper's ~2450 r/min
    omega = allocate(vehicle, weight, 0.0, 0.0, 0.0)
    for w in omega:
        assert w == pytest.approx(vehicle.hover_rotor_speed, rel=1e-12)


@pytest.mark.parametrize(
    ("axis", "up", "down", "same"),
    [
        (1, (1,), (3,), (0, 2)),  # +tau_x: rotor 2 up, rotor 4 down
        (2, (2,), (0,), (1, 3)),  # +tau_y: rotor 3 up, rotor 1 down
        (3, (1, 3), (0, 2), ()),  # +tau_z: rotors 2 and 4 up, 1 and 3 down
    ],
)
def test_torque_sign_conventions(vehicle, axis, up, down, same):
    weight = vehicle.mass * vehicle.gravity
    hover = vehicle.hover_rotor_speed
    wrench = [weight, 0.0, 0.0, 0.0]
    wrench[axis] = 0.01
    omega = allocate(vehicle, *wrench)
    for i in up:
        assert omega[i] > hover * (1 + 1e-4)
    for i in down:
        assert omega[i] < hover * (1 - 1e-4)
    for i in same:
        assert omega[i] == pytest.approx(hover, rel=1e-12)
    # and the opposite torque reverses the roles
    wrench[axis] = -0.01
    omega = allocate(vehicle, *wrench)
    for i in up:
        assert omega[i] < hover
    for i in down:
        assert omega[i] > hover


@pytest.mark.parametrize("name", ["zhao2020_table1", "px4_quad_x", "jmavsim_quad"])
def test_the_hover_thrust_carries_the_weight_at_the_hover_rotor_speed(name: str) -> None:
    """One hover: the thrust fraction m g / max_thrust, in newtons the weight, is every rotor
    at ``hover_rotor_speed`` (a thrust fraction is the rotor speed's square)."""
    v = load_vehicle(Path(__file__).parents[2] / "missions" / "vehicles" / f"{name}.toml")
    assert v.thrust_newtons(v.hover_thrust) == pytest.approx(v.mass * v.gravity, rel=1e-12)
    assert v.hover_thrust == pytest.approx((v.hover_rotor_speed / v.max_rotor_speed) ** 2,
                                           rel=1e-12)
    assert v.thrust_newtons(1.5) == v.max_thrust and v.thrust_newtons(-0.1) == 0.0
