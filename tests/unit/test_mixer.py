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
from sitl.common.airframe import load_vehicle, rotor_wrench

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
        got = np.array(rotor_speeds_squared(vehicle, lift, tx, ty, tz))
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
        sq = np.array(rotor_speeds_squared(vehicle, *wrench))
        np.testing.assert_allclose(sq, omega**2, rtol=1e-9)
        # wrench -> speeds -> wrench
        np.testing.assert_allclose(np.array(rotor_wrench(vehicle, tuple(got))), wrench,
                                   rtol=1e-9, atol=1e-12 * np.abs(wrench).max())


def test_negative_squared_speed_is_clipped_to_zero(vehicle):
    hover_lift = vehicle.mass * vehicle.gravity
    k_l, arm = vehicle.lift_coefficient, vehicle.arm_length
    # tau_x so large that rotor 4 would need omega^2 < 0: w4^2 = U/(4 k_L) - tau_x/(2 l k_L)
    tx = 0.8 * hover_lift * arm  # w4^2 = U/k_L (0.25 - 0.4) < 0
    sq = rotor_speeds_squared(vehicle, hover_lift, tx, 0.0, 0.0)
    assert sq[3] == pytest.approx(hover_lift / k_l * (0.25 - 0.4), rel=1e-12)
    assert sq[3] < 0
    omega = allocate(vehicle, hover_lift, tx, 0.0, 0.0)
    assert omega[3] == 0.0
    expected_w2 = math.sqrt(hover_lift / (4 * k_l) + tx / (2 * arm * k_l))
    assert omega[1] == pytest.approx(expected_w2, rel=1e-12)
    assert omega[0] == pytest.approx(math.sqrt(hover_lift / (4 * k_l)), rel=1e-12)
    assert omega[2] == pytest.approx(math.sqrt(hover_lift / (4 * k_l)), rel=1e-12)
    assert all(0.0 <= w <= vehicle.max_rotor_speed for w in omega)


def test_squared_speed_above_limit_is_clipped_to_max(vehicle):
    w_max = vehicle.max_rotor_speed
    k_l = vehicle.lift_coefficient
    lift = 4 * k_l * (1.5 * w_max) ** 2  # every rotor would need 1.5 omega_max
    omega = allocate(vehicle, lift, 0.0, 0.0, 0.0)
    assert omega == (w_max, w_max, w_max, w_max)
    # mixed: one rotor above the limit, one below zero, two in range
    lift = 4 * k_l * (0.9 * w_max) ** 2
    arm = vehicle.arm_length
    # 0.5 tau_y / (l k_L) = 1.8 omega_max^2: w1^2 = (0.81 - 1.8) omega_max^2 < 0 and
    # w3^2 = (0.81 + 1.8) omega_max^2 > omega_max^2
    ty = 3.6 * arm * k_l * w_max**2
    omega = allocate(vehicle, lift, 0.0, ty, 0.0)
    assert omega[0] == 0.0
    assert omega[2] == w_max
    assert omega[1] == pytest.approx(0.9 * w_max, rel=1e-12)
    assert omega[3] == pytest.approx(0.9 * w_max, rel=1e-12)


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
