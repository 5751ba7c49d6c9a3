"""Eq. 7 (attitude reference and total lift) and Eq. 5 (thrust acceleration), checked against a
ZYX rotation matrix built here: U_L R(phi, theta, psi) e_z / m - g e_z must be the commanded
virtual acceleration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control.position import attitude_reference, thrust_acceleration

MASS = 0.8
G = 9.81


def rot_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-world rotation R = Rz(yaw) Ry(pitch) Rx(roll) (paper frame, z up)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def produced_acceleration(roll, pitch, yaw, lift, mass=MASS, g=G) -> np.ndarray:
    return lift * rot_zyx(roll, pitch, yaw) @ np.array([0.0, 0.0, 1.0]) / mass - np.array(
        [0.0, 0.0, g]
    )


def random_accelerations(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        a = direction * rng.uniform(0.0, 8.0)
        yaw = math.pi - rng.uniform(0.0, 2 * math.pi)  # in (-pi, pi]
        yield a, yaw


def test_reference_reproduces_commanded_acceleration():
    for a, yaw in random_accelerations(500, seed=10):
        assert a[2] + G > 0
        roll, pitch, lift = attitude_reference(tuple(a), yaw, MASS, G)
        assert -math.pi / 2 < roll < math.pi / 2
        assert -math.pi / 2 < pitch < math.pi / 2
        assert lift > 0
        np.testing.assert_allclose(produced_acceleration(roll, pitch, yaw, lift), a,
                                   rtol=0, atol=1e-9)


def test_reference_edge_yaws_and_hover():
    for yaw in (math.pi, -math.pi + 1e-12, 0.0, math.pi / 2, -math.pi / 2):
        a = np.array([3.0, -4.0, 1.5])
        roll, pitch, lift = attitude_reference(tuple(a), yaw, MASS, G)
        np.testing.assert_allclose(produced_acceleration(roll, pitch, yaw, lift), a, atol=1e-9)
    roll, pitch, lift = attitude_reference((0.0, 0.0, 0.0), 0.7, MASS, G)
    assert roll == pytest.approx(0.0, abs=1e-15)
    assert pitch == pytest.approx(0.0, abs=1e-15)
    assert lift == pytest.approx(MASS * G, rel=1e-15)


def test_reference_directions():
    # facing north, accelerate north: pitch forward (theta > 0 tilts thrust to +x)
    roll, pitch, _ = attitude_reference((2.0, 0.0, 0.0), 0.0, MASS, G)
    assert pitch == pytest.approx(math.atan(2.0 / G), rel=1e-12)
    assert roll == pytest.approx(0.0, abs=1e-15)
    # facing north, accelerate west (+y, to the left): roll left, phi < 0 in Eq. 5
    roll, pitch, lift = attitude_reference((0.0, 2.0, 0.0), 0.0, MASS, G)
    assert roll == pytest.approx(-math.asin(2.0 / math.hypot(2.0, G)), rel=1e-12)
    assert pitch == pytest.approx(0.0, abs=1e-15)
    assert lift == pytest.approx(MASS * math.hypot(2.0, G), rel=1e-12)
    # facing west (yaw +90 deg), accelerate west: that is forward now, so pitch not roll
    roll, pitch, _ = attitude_reference((0.0, 2.0, 0.0), math.pi / 2, MASS, G)
    assert pitch == pytest.approx(math.atan(2.0 / G), rel=1e-12)
    assert roll == pytest.approx(0.0, abs=1e-12)


def test_thrust_acceleration_matches_rotation_matrix():
    rng = np.random.default_rng(11)
    for _ in range(300):
        roll, pitch = rng.uniform(-1.3, 1.3, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        lift = rng.uniform(0.0, 40.0)
        got = np.array(thrust_acceleration(roll, pitch, yaw, lift, MASS, G))
        np.testing.assert_allclose(got, produced_acceleration(roll, pitch, yaw, lift),
                                   rtol=0, atol=1e-12)


def test_thrust_acceleration_inverts_reference():
    for a, yaw in random_accelerations(200, seed=12):
        roll, pitch, lift = attitude_reference(tuple(a), yaw, MASS, G)
        got = np.array(thrust_acceleration(roll, pitch, yaw, lift, MASS, G))
        np.testing.assert_allclose(got, a, atol=1e-9)


@pytest.mark.parametrize("az", [-G, -G - 1e-9, -12.0, -50.0])
@pytest.mark.parametrize("min_vertical", [0.05, 0.2])
def test_min_vertical_clamp(az, min_vertical):
    ax, ay, yaw = 1.5, -0.7, 0.4
    roll, pitch, lift = attitude_reference((ax, ay, az), yaw, MASS, G, min_vertical=min_vertical)
    vertical = min_vertical * G
    assert lift == pytest.approx(MASS * math.sqrt(ax * ax + ay * ay + vertical**2), rel=1e-12)
    assert math.isfinite(roll) and math.isfinite(pitch)
    assert abs(pitch) < math.pi / 2 and abs(roll) < math.pi / 2
    # the clamped command: horizontal part kept, vertical part a_z = (min_vertical - 1) g
    np.testing.assert_allclose(produced_acceleration(roll, pitch, yaw, lift),
                               [ax, ay, vertical - G], atol=1e-9)


def test_no_clamp_just_above_min_vertical():
    az = -G + 0.06 * G  # a_z + g = 0.06 g > 0.05 g
    a = np.array([0.3, 0.2, az])
    roll, pitch, lift = attitude_reference(tuple(a), -2.0, MASS, G)
    np.testing.assert_allclose(produced_acceleration(roll, pitch, -2.0, lift), a, atol=1e-9)
