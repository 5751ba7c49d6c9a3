"""HSMO (Eq. 11 and Eq. 17): Levant's second-order differentiator with a known input.

The plants are integrated in closed form, so the reference signals are exact.

Tolerances. For a differentiator sampled at step tau whose gain L bounds the third derivative
of the differentiated signal, Levant (2003) gives |z2 - f'| <= mu1 L tau^2 and
|z3 - f''| <= mu2 L tau with constants mu of order 1-10. Here L = 20, tau = 1e-3: the z2 bound is
of order 1e-4 to 1e-3 (tolerance 5e-3), and z3 chatters with one-step amplitude
1.1 L tau = 0.022, so its error stays a few times that (tolerance 0.1). Both tolerances are far
below the initial errors (|e'(0)| = 0.85, |D(0)| = 0.5) that the observer starts from.
"""

from __future__ import annotations

import math

import pytest

from autopilot.control.hsmo import Hsmo

DT = 1e-3


# Attitude channel: e'' = u + D, u = -sin t, D = 0.5 + 0.3 sin 2t, e(0) = 0, e'(0) = 0.85.
def att_u(t):
    return -math.sin(t)


def att_d(t):
    return 0.5 + 0.3 * math.sin(2 * t)


def att_e_dot(t):
    return math.cos(t) + 0.5 * t - 0.15 * math.cos(2 * t)


def att_e(t):
    return math.sin(t) + 0.25 * t * t - 0.075 * math.sin(2 * t)


def test_closed_form_attitude_plant_is_right():
    # e'' by central differences of the closed form equals u + D
    h = 1e-4
    for t in (0.3, 1.7, 3.1):
        e_ddot = (att_e(t + h) - 2 * att_e(t) + att_e(t - h)) / (h * h)
        assert e_ddot == pytest.approx(att_u(t) + att_d(t), abs=1e-5)
        e_dot = (att_e(t + h) - att_e(t - h)) / (2 * h)
        assert e_dot == pytest.approx(att_e_dot(t), abs=1e-7)


def run_attitude(gain, d, e, e_dot, u, t_end, dt=DT):
    """Returns the list of (t, z2 - e'(t), z3 - D(t)) after each step."""
    obs = Hsmo(gain, 2)
    obs.reset(e(0.0))
    out = []
    n = round(t_end / dt)
    for k in range(n):
        t = k * dt
        obs.update(e(t), u(t), dt)
        t_next = (k + 1) * dt
        out.append((t_next, obs.z2 - e_dot(t_next), obs.z3 - d(t_next), obs.z1 - e(t_next)))
    return out


def test_attitude_hsmo_tracks_rate_and_disturbance():
    gain = 20.0  # > max |D'| = 0.6
    history = run_attitude(gain, att_d, att_e, att_e_dot, att_u, t_end=5.0)
    late = [h for h in history if h[0] >= 2.0]
    assert max(abs(h[1]) for h in late) < 5e-3
    assert max(abs(h[2]) for h in late) < 0.1
    assert max(abs(h[3]) for h in late) < 1e-4
    # it really had something to converge from
    assert abs(history[0][1]) > 0.5 and abs(history[0][2]) > 0.3


def test_attitude_hsmo_reset_and_known_input_matter():
    obs = Hsmo(20.0, 2)
    obs.reset(1.25)
    assert (obs.z1, obs.z2, obs.z3) == (1.25, 0.0, 0.0)
    # same e(t), but the known input is not told to the observer: z3 then estimates u + D
    history = run_attitude(20.0, lambda t: att_u(t) + att_d(t), att_e, att_e_dot,
                           lambda t: 0.0, t_end=4.0)
    late = [h for h in history if h[0] >= 2.0]
    assert max(abs(h[2]) for h in late) < 0.1
    assert max(abs(h[1]) for h in late) < 5e-3


def test_attitude_hsmo_with_too_small_gain_does_not_track():
    # D = 0.5 + 3 sin 5t has |D'| up to 15; with L = 0.5, z3 moves at most 1.1 L = 0.55 per
    # second, while D swings by 6 every 0.63 s: the estimate must miss by more than 2.
    def d(t):
        return 0.5 + 3.0 * math.sin(5 * t)

    def e_dot(t):
        return math.cos(t) + 0.5 * t - 0.6 * math.cos(5 * t) + 0.6

    def e(t):
        return math.sin(t) + 0.25 * t * t - 0.12 * math.sin(5 * t) + 0.6 * t

    history = run_attitude(0.5, d, e, e_dot, att_u, t_end=5.0)
    late = [h for h in history if h[0] >= 2.0]
    assert max(abs(h[2]) for h in late) > 2.0
    # while the properly tuned observer does track the same signal
    history = run_attitude(40.0, d, e, e_dot, att_u, t_end=5.0)
    late = [h for h in history if h[0] >= 2.0]
    assert max(abs(h[2]) for h in late) < 0.25  # 0.25 ~ 5 x 1.1 L tau for L = 40


def test_position_hsmo_estimates_disturbance_acceleration():
    # v' = u + d, u = cos t (known: a_u - k_t/m v), d = 0.4 + 0.2 sin 1.5t (F_d / m).
    # |d'| <= 0.3 and |d''| <= 0.45, both well below L = 5.
    def u(t):
        return math.cos(t)

    def d(t):
        return 0.4 + 0.2 * math.sin(1.5 * t)

    def d_dot(t):
        return 0.3 * math.cos(1.5 * t)

    def v(t):
        return 1.0 + math.sin(t) + 0.4 * t - (0.2 / 1.5) * math.cos(1.5 * t)

    obs = Hsmo(5.0, 1)
    obs.reset(v(0.0))
    err_d, err_dd, err_v = [], [], []
    for k in range(round(5.0 / DT)):
        t = k * DT
        obs.update(v(t), u(t), DT)
        tn = (k + 1) * DT
        if tn >= 2.0:
            err_v.append(abs(obs.z1 - v(tn)))
            err_d.append(abs(obs.z2 - d(tn)))
            err_dd.append(abs(obs.z3 - d_dot(tn)))
    # Same scaling as above with L = 5: 1.1 L tau = 5.5e-3.
    assert max(err_v) < 1e-4
    assert max(err_d) < 5e-3
    assert max(err_dd) < 0.05


def test_position_hsmo_input_level_changes_the_model():
    # Feeding a level-1 plant to a level-2 observer gives a wrong disturbance estimate:
    # the levels are really different (u enters z1' vs z2').
    def v(t):
        return math.sin(t) + 0.4 * t

    obs1, obs2 = Hsmo(5.0, 1), Hsmo(5.0, 2)
    obs1.reset(v(0.0))
    obs2.reset(v(0.0))
    for k in range(round(3.0 / DT)):
        t = k * DT
        obs1.update(v(t), math.cos(t), DT)  # v' = cos t + 0.4: d = 0.4
        obs2.update(v(t), math.cos(t), DT)
    assert obs1.z2 == pytest.approx(0.4, abs=5e-3)
    assert abs(obs2.z2 - 0.4) > 0.1


def test_update_before_reset_starts_at_measurement():
    obs = Hsmo(10.0, 2)
    obs.update(2.0, 0.0, DT)
    # started at z1 = y with zero estimates: one Euler step of v1 = z2 = 0 leaves z1 = 2
    assert obs.z1 == pytest.approx(2.0, abs=1e-12)
    assert obs.z2 == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("gain", [0.0, -1.0, math.nan])
def test_invalid_gain_raises(gain):
    with pytest.raises(ValueError):
        Hsmo(gain, 2)
    obs = Hsmo(1.0, 1)
    with pytest.raises(ValueError):
        obs.set_gain(gain)
    assert obs.gain == 1.0


@pytest.mark.parametrize("level", [0, 3, -1])
def test_invalid_input_level_raises(level):
    with pytest.raises(ValueError):
        Hsmo(1.0, level)
