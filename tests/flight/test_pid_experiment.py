"""The paper's experiment (Section 4) flown by the PX4-style cascaded PID through both processes
(``--controller pid`` with missions/gains/px4_pid.toml), held to the bounds measured for it."""

from __future__ import annotations

import pytest


def test_pid_flies_the_spiral_within_its_measured_bounds(pid_px4: dict) -> None:
    """Measured (README): max |e| 0.125 / 0.079 m in x / y, steady-state (t >= 20 s)
    45.5 / 27.8 / 134 mm, heading 0.45 deg, rotors at most 5439 r/min. The loop is
    deterministic (the in-process loop flies the same numbers); the bounds leave about 50 % for
    harmless numerical changes. The rotor bound says the mixer never clips (6000 r/min), so the
    allocation of Eq. 25 is exact throughout."""
    m = pid_px4["metrics"]
    assert m["duration_s"] == pytest.approx(30.0)
    assert m["max_abs_error_m"]["x"] < 0.2 and m["max_abs_error_m"]["y"] < 0.12
    assert m["max_abs_error_m"]["z"] < abs(pid_px4["ts"]["ez"][0]) + 0.01  # the 2 m start
    ss = m["steady_state_abs_error_m"]
    assert ss["x"] < 0.07 and ss["y"] < 0.045 and ss["z"] < 0.2
    assert m["heading"]["steady_state_abs_error_deg"] < 0.7
    assert m["max_rotor_speed_rpm"] < 6000.0


def test_pid_keeps_the_steady_state_error_an_observer_removes(pid_px4: dict) -> None:
    """Without a disturbance estimate the integrators remove only the disturbance's mean; its
    0.15 Hz part leaves centimetres (without the disturbance the same flight ends within
    0.6 mm). The composite controller's steady state is 2-5 mm (test_paper_experiment)."""
    ss = pid_px4["metrics"]["steady_state_abs_error_m"]
    assert min(ss.values()) > 0.01


def test_pid_logs_the_columns_the_report_reads(pid_px4: dict) -> None:
    ts = pid_px4["ts"]
    for name in ("xd", "yd", "zd", "psid", "phid", "thetad", "a_xu", "U_L_cmd", "w1_cmd",
                 "ex", "epsi"):
        assert name in ts
