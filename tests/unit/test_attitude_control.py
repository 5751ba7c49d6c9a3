"""Attitude-loop kinematics and laws (Section 2.2, Eq. 15, 22-24) against a rigid body
simulated here with quaternions and Euler angles extracted from its rotation matrix."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.control import attitude as ac

INERTIA = (5.445e-3, 7.1e-3, 1.089e-2)  # deliberately not axisymmetric: gyro terms non-zero


# ---- an independent rigid-body toolbox (quaternions (w, x, y, z), body -> world, ZYX) ----


def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def q_axis_angle(axis, angle):
    axis = np.asarray(axis, dtype=float)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def q_from_euler(roll, pitch, yaw):
    return qmul(qmul(q_axis_angle((0, 0, 1), yaw), q_axis_angle((0, 1, 0), pitch)),
                q_axis_angle((1, 0, 0), roll))


def rot(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def euler(q):
    r = rot(q)
    return np.array([math.atan2(r[2, 1], r[2, 2]), -math.asin(r[2, 0]),
                     math.atan2(r[1, 0], r[0, 0])])


def q_after_body_rate(q, omega, dt):
    """Exact attitude after rotating at constant body rate omega for dt (right product)."""
    omega = np.asarray(omega, dtype=float)
    rate = np.linalg.norm(omega)
    return qmul(q, q_axis_angle(omega / rate, rate * dt))


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def mat(m):
    return np.array(m, dtype=float)


# ---------------------------------------------------------------------------- W and W^-1


def test_w_times_w_inverse_is_identity():
    rng = np.random.default_rng(30)
    for _ in range(200):
        roll, pitch = rng.uniform(-3.0, 3.0), rng.uniform(-1.5, 1.5)
        w = mat(ac.euler_rate_matrix(roll, pitch))
        w_inv = mat(ac.euler_rate_matrix_inverse(roll, pitch))
        np.testing.assert_allclose(w @ w_inv, np.eye(3), atol=1e-9)
        np.testing.assert_allclose(w_inv @ w, np.eye(3), atol=1e-9)


def test_w_is_not_the_printed_cot_version():
    # Section 2.2 prints cot(phi) in W; the standard ZYX matrix has cos(phi) (DESIGN.md).
    w = mat(ac.euler_rate_matrix(0.3, 0.2))
    assert w[1, 1] == pytest.approx(math.cos(0.3), rel=1e-14)
    assert w[0, 2] == pytest.approx(math.cos(0.3) * math.tan(0.2), rel=1e-14)


def test_w_matches_finite_differences_of_a_rotating_body():
    rng = np.random.default_rng(31)
    h = 1e-6
    for _ in range(100):
        roll, pitch, yaw = rng.uniform(-3.0, 3.0), rng.uniform(-1.3, 1.3), rng.uniform(-3, 3)
        omega = rng.uniform(-2.0, 2.0, 3)
        q0 = q_from_euler(roll, pitch, yaw)
        np.testing.assert_allclose(euler(q0), (roll, pitch, yaw), atol=1e-12)
        ahead = euler(q_after_body_rate(q0, omega, h))
        behind = euler(q_after_body_rate(q0, omega, -h))
        rates = np.array([wrap(d) for d in ahead - behind]) / (2 * h)
        expected = mat(ac.euler_rate_matrix(roll, pitch)) @ omega
        np.testing.assert_allclose(expected, rates, rtol=1e-6, atol=1e-6)
        # and the inverse maps Euler rates back to the body rate
        np.testing.assert_allclose(mat(ac.euler_rate_matrix_inverse(roll, pitch)) @ rates,
                                   omega, atol=1e-6)


def test_w_derivative_matches_numerical_derivative_along_a_trajectory():
    def roll(t):
        return 0.1 + 0.4 * math.sin(1.3 * t)

    def pitch(t):
        return -0.2 + 0.5 * math.cos(0.7 * t)

    def roll_rate(t):
        return 0.52 * math.cos(1.3 * t)

    def pitch_rate(t):
        return -0.35 * math.sin(0.7 * t)

    h = 1e-5
    for t in np.linspace(0.0, 6.0, 25):
        numeric = (mat(ac.euler_rate_matrix(roll(t + h), pitch(t + h)))
                   - mat(ac.euler_rate_matrix(roll(t - h), pitch(t - h)))) / (2 * h)
        got = mat(ac.euler_rate_matrix_derivative(roll(t), pitch(t), roll_rate(t),
                                                  pitch_rate(t)))
        np.testing.assert_allclose(got, numeric, atol=1e-8)
        assert np.abs(got).max() > 0.05  # non-trivial derivative


# ------------------------------------------------------- Eq. 15 against a simulated rigid body


def rigid_body_rhs(state, torque):
    q, omega = state[:4], state[4:]
    j = np.array(INERTIA)
    omega_dot = (torque - np.cross(omega, j * omega)) / j
    q_dot = 0.5 * qmul(q, np.concatenate([[0.0], omega]))
    return np.concatenate([q_dot, omega_dot])


def simulate(state, torque, duration, steps):
    dt = duration / steps
    for _ in range(steps):
        k1 = rigid_body_rhs(state, torque)
        k2 = rigid_body_rhs(state + dt / 2 * k1, torque)
        k3 = rigid_body_rhs(state + dt / 2 * k2, torque)
        k4 = rigid_body_rhs(state + dt * k3, torque)
        state = state + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return state


def test_known_dynamics_and_virtual_torque_give_euler_acceleration():
    # Theta'' = W J^-1 tau + f_A  (Eq. 9 / 15), checked by second differences of a simulation
    rng = np.random.default_rng(32)
    h = 1e-3
    for _ in range(10):
        roll, pitch, yaw = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3)
        omega = rng.uniform(-3.0, 3.0, 3)
        torque = rng.uniform(-2e-3, 2e-3, 3)
        state0 = np.concatenate([q_from_euler(roll, pitch, yaw), omega])
        ahead = simulate(state0, torque, h, 20)
        behind = simulate(state0, torque, -h, 20)
        d_plus = np.array([wrap(x) for x in euler(ahead[:4]) - (roll, pitch, yaw)])
        d_minus = np.array([wrap(x) for x in euler(behind[:4]) - (roll, pitch, yaw)])
        accel = (d_plus + d_minus) / (h * h)
        f_a = np.array(ac.known_dynamics(roll, pitch, omega, INERTIA))
        tau_v = np.array(ac.virtual_torque(torque, roll, pitch, INERTIA))
        np.testing.assert_allclose(tau_v + f_a, accel, atol=2e-4 * max(1.0, np.abs(accel).max()))


# ------------------------------------------------------------------------------- Eq. 24


def test_body_and_virtual_torque_are_inverses():
    rng = np.random.default_rng(33)
    j = np.diag(INERTIA)
    for _ in range(200):
        roll, pitch = rng.uniform(-3.0, 3.0), rng.uniform(-1.4, 1.4)
        v = rng.normal(size=3) * 10
        body = np.array(ac.body_torque(v, roll, pitch, INERTIA))
        # independent: tau = J W^-1 v with W built here and inverted numerically
        sf, cf, tt, ct = math.sin(roll), math.cos(roll), math.tan(pitch), math.cos(pitch)
        w = np.array([[1, sf * tt, cf * tt], [0, cf, -sf], [0, sf / ct, cf / ct]])
        np.testing.assert_allclose(body, j @ np.linalg.solve(w, v), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ac.virtual_torque(body, roll, pitch, INERTIA), v,
                                   rtol=1e-9, atol=1e-9)
        tau = rng.normal(size=3) * 1e-2
        np.testing.assert_allclose(
            ac.body_torque(ac.virtual_torque(tau, roll, pitch, INERTIA), roll, pitch, INERTIA),
            tau, rtol=1e-9, atol=1e-14)


# ------------------------------------------------------------------------------- Eq. 22-23


def test_signed_power_keeps_sign():
    assert ac.signed_power(-8.0, 1 / 3) == pytest.approx(-2.0, rel=1e-12)
    assert ac.signed_power(8.0, 1 / 3) == pytest.approx(2.0, rel=1e-12)
    assert ac.signed_power(-2.0, 2.0) == pytest.approx(-4.0, rel=1e-12)  # not +4
    assert ac.signed_power(-0.027, 5 / 3) == pytest.approx(-(0.3**5), rel=1e-12)
    assert ac.signed_power(0.0, 1 / 3) == 0.0
    assert ac.signed_power(0.0, 5 / 3) == 0.0


def test_sliding_variable():
    # n/m = 5/3 (odd, m < n < 2m)
    assert ac.sliding_variable(0.1, 0.027, 0.5, 3, 5) == pytest.approx(
        0.1 + 0.5 * 0.3**5, rel=1e-12)
    assert ac.sliding_variable(0.1, -0.027, 0.5, 3, 5) == pytest.approx(
        0.1 - 0.5 * 0.3**5, rel=1e-12)
    assert ac.sliding_variable(-0.2, 0.0, 2.0, 3, 5) == -0.2


@pytest.mark.parametrize(("f_a", "d_hat", "k"), [(0.3, -1.2, 4.0), (-2.0, 0.5, 0.7)])
def test_cntsm_with_zero_rate(f_a, d_hat, k):
    tau, sigma = ac.cntsm_virtual_torque(0.05, 0.0, f_a, d_hat, c=0.5, m=3, n=5, k=k)
    assert sigma == 0.05
    assert tau == pytest.approx(-f_a - d_hat - k, rel=1e-12)
    tau, sigma = ac.cntsm_virtual_torque(-0.05, 0.0, f_a, d_hat, c=0.5, m=3, n=5, k=k)
    assert sigma == -0.05
    assert tau == pytest.approx(-f_a - d_hat + k, rel=1e-12)


def test_cntsm_rate_term():
    # e' = -0.008: e'^(2 - n/m) = e'^(1/3) = -0.2; e'^(n/m) = -(0.2^5) = -3.2e-4
    c, m, n, k = 0.5, 3, 5, 1.5
    tau, sigma = ac.cntsm_virtual_torque(0.1, -0.008, 0.2, 0.1, c, m, n, k)
    assert sigma == pytest.approx(0.1 - 0.5 * 3.2e-4, rel=1e-12)
    assert tau == pytest.approx(-0.2 - 0.1 - m / (c * n) * (-0.2) - k, rel=1e-12)
    # a sliding variable of the other sign flips the switching term
    tau, sigma = ac.cntsm_virtual_torque(1e-4, -0.008, 0.2, 0.1, c, m, n, k)
    assert sigma < 0
    assert tau == pytest.approx(-0.2 - 0.1 - m / (c * n) * (-0.2) + k, rel=1e-12)


def test_cntsm_reaches_and_holds_the_origin():
    # Closed loop on e'' = tau + f_A + D with exact D_hat and e': sigma -> 0 and e -> 0.
    c, m, n, k = 0.3, 3, 5, 2.0
    e, e_dot, dt = 0.4, -0.5, 1e-4
    f_a, d = 0.7, -1.1
    for _ in range(round(4.0 / dt)):
        tau, _ = ac.cntsm_virtual_torque(e, e_dot, f_a, d, c, m, n, k)
        e_ddot = tau + f_a + d
        e, e_dot = e + dt * e_dot, e_dot + dt * e_ddot
    assert abs(e) < 1e-3
    assert abs(e_dot) < 1e-2
