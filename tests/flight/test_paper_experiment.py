"""The paper's experiment (Section 4) flown through both processes, checked against the
paper's claims (Section 4.2) that one flight can settle: the peaks, the rotor limit, the
disturbance estimates and the heading, each far from its bound. The millimetre-level steady
state is chaotic (a sign() flips on a difference of 1e-8 and runs part), so those claims are
tested on distributions of 50 perturbed runs instead (tests/unit/test_paper_claims.py)."""

from __future__ import annotations

import numpy as np
import pytest


def test_composite_paper_gains_position_claims(composite_paper: dict) -> None:
    m = composite_paper["metrics"]
    assert m["duration_s"] == pytest.approx(30.0)
    assert m["max_abs_error_m"]["x"] < 0.6
    assert m["max_abs_error_m"]["y"] < 0.3
    # The run starts 2 m below the reference (z(0) = 0, z_d(0) = 2) with the reference climbing at
    # 0.1 m/s, so |e_z| briefly exceeds 2 m by ~1 mm whatever the controller; the paper's
    # "< 2 m" is the initial offset. The bound: never more than 1 cm above that offset.
    ez0 = abs(composite_paper["ts"]["ez"][0])
    assert ez0 == pytest.approx(2.0)
    assert m["max_abs_error_m"]["z"] < ez0 + 0.01
    assert m["max_rotor_speed_rpm"] < 4000
    err = m["disturbance_estimate_max_error_N"]
    assert err["x"] < 5.0 and err["y"] < 3.0 and err["z"] < 6.0


def test_composite_paper_gains_miss_the_heading_claim(composite_paper: dict) -> None:
    """k_3 = 0.5 cannot settle the heading (README): Eq. 23's equivalent control balances
    k_3 sign(sigma) at |e'| = 5.8e-4 rad/s, so the 15 deg error stays for the whole run."""
    h = composite_paper["metrics"]["heading"]
    assert h["steady_state_abs_error_deg"] > 10.0
    assert h["settling_time_s"] is None


def test_composite_tuned_gains_meet_the_peak_claims(composite_tuned: dict) -> None:
    m = composite_tuned["metrics"]
    assert m["max_abs_error_m"]["x"] < 0.6
    assert m["max_abs_error_m"]["y"] < 0.3
    assert m["max_abs_error_m"]["z"] < abs(composite_tuned["ts"]["ez"][0]) + 0.01
    assert m["max_rotor_speed_rpm"] < 4000
    err = m["disturbance_estimate_max_error_N"]
    assert err["x"] < 5.0 and err["y"] < 3.0 and err["z"] < 6.0


def test_heading_with_tuned_gains(composite_tuned: dict) -> None:
    h = composite_tuned["metrics"]["heading"]
    assert h["steady_state_abs_error_deg"] < 0.1
    assert h["settling_time_s"] is not None and h["settling_time_s"] < 3.0


def test_traditional_baseline_is_worse(traditional_paper: dict, composite_paper: dict) -> None:
    ss = traditional_paper["metrics"]["steady_state_abs_error_m"]
    assert max(ss.values()) > 1.0
    composite_ss = composite_paper["metrics"]["steady_state_abs_error_m"]
    assert all(ss[a] > 100 * composite_ss[a] for a in "xyz")


def test_rotor_speeds_within_limits_and_lift_balances_newton(composite_paper: dict) -> None:
    """Once converged, the lift the rotors produce is what Newton's law needs to follow the
    reference against drag and the true disturbance: |m (a_d + g e_z) + k_t v - F_d|."""
    ts = composite_paper["ts"]
    rpm = np.stack([ts[f"w{i}"] for i in range(1, 5)]) * 60 / (2 * np.pi)
    assert rpm.min() >= 0.0 and rpm.max() < 6000.0
    late = ts["t"] >= 20.0
    mass, drag, g = 0.8, 0.09, 9.81  # Table 1
    need = np.stack([
        mass * ts["axd"] + drag * ts["vx"] - ts["Fdx"],
        mass * ts["ayd"] + drag * ts["vy"] - ts["Fdy"],
        mass * (ts["azd"] + g) + drag * ts["vz"] - ts["Fdz"],
    ])
    required = np.linalg.norm(need, axis=0)
    assert np.max(np.abs(ts["U_L"][late] - required[late]) / required[late]) < 0.01


def test_disturbance_estimates_converge_within_3s(composite_paper: dict) -> None:
    ts = composite_paper["ts"]
    early = (ts["t"] > 0.0) & (ts["t"] < 0.05)
    late = ts["t"] >= 3.0
    for axis in "xyz":
        err = np.abs(ts[f"Fd{axis}_hat"] - ts[f"Fd{axis}"])
        assert err[early].max() > 1.0  # starts wrong (estimates start at 0)...
        assert err[late].max() < 1.0  # ...and is right after 3 s
