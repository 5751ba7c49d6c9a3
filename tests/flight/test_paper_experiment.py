"""The paper's experiment (Section 4) flown through both processes, checked against the
paper's claims (Section 4.2) that one flight can settle: the peaks, the rotor limit, the
disturbance estimates and the heading, each far from its bound. The millimetre-level steady
state is chaotic (a sign() flips on a difference of 1e-8 and runs part), so those claims are
tested on distributions of 50 perturbed runs instead (tests/unit/test_paper_claims.py)."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.report.metrics import (
    LIFT_MAX_RATE_N_S,
    SMOOTH_VARIATION_PER_S,
    convergence_time,
    similarity,
    smoothness,
    variation_per_swing,
)
from tests.paths import ROOT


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
    """Fig. 8: "estimated with high precision after a short interval (less than 3 s)". The
    measure: the time after which |F_hat - F_d| stays within 10 % of F_d's swing (0.8, 0.48,
    0.48 N), below 3 s on every axis; the estimates start at 0, so it is not 0."""
    ts = composite_paper["ts"]
    for axis in "xyz":
        true = ts[f"Fd{axis}"]
        err = ts[f"Fd{axis}_hat"] - true
        converged = convergence_time(ts["t"], err, 0.1 * float(np.ptp(true)))
        assert converged is not None and 0.3 < converged < 3.0, (axis, converged)


@pytest.mark.parametrize("flight", ["composite_paper", "traditional_paper"])
def test_the_lift_is_smooth_and_the_torques_are_not(flight: str,
                                                    request: pytest.FixtureRequest) -> None:
    """Fig. 6: "the response curve of lift force U_L ... is smooth", while tau_x, tau_y, tau_z
    are "nonsmooth due to ... the signal function in (23)". From 3 s (after the estimates
    converge): the lift's largest rate below twice the paper curve's and its total variation
    per second per swing within 25 % of a sinusoid's of the disturbance period (the bounds from
    Fig. 6a: sitl.report.metrics.LIFT_MAX_RATE_N_S, SMOOTH_VARIATION_PER_S); each torque's at
    least ten times the lift's."""
    ts = request.getfixturevalue(flight)["ts"]
    t = ts["t"]
    assert smoothness(t, ts["U_L"], 3.0)["max_rate"] < LIFT_MAX_RATE_N_S
    lift = variation_per_swing(t, ts["U_L"], 3.0)
    assert lift < SMOOTH_VARIATION_PER_S
    for torque in ("tau_x", "tau_y", "tau_z"):
        assert variation_per_swing(t, ts[torque], 3.0) > 10.0 * lift, torque


def test_the_two_controllers_control_curves_are_similar(composite_paper: dict,
                                                        traditional_paper: dict) -> None:
    """Fig. 6: "the traditional method has similar control response curves with the proposed
    method". The measure (sitl.report.metrics.similarity): the lifts' RMS difference within
    10 % of the lift and their 1 s means correlated by 0.95 or more; each torque's 1 s means
    correlated by 0.8 or more (their sign() chatter is not alike, its mean is)."""
    a, b = composite_paper["ts"], traditional_paper["ts"]
    assert a["t"].size == b["t"].size
    lift = similarity(a["t"], a["U_L"], b["U_L"])
    assert lift["rms_difference"] < 0.10 and lift["mean_correlation"] > 0.95
    for torque in ("tau_x", "tau_y", "tau_z"):
        assert similarity(a["t"], a[torque], b[torque])["mean_correlation"] > 0.8, torque


def traditional_peak(force: float, mass: float, k1: float, k2: float, omega: float) -> float:
    """The largest |e| of the traditional law's position error under F = force (1 + sin(omega
    t)) with a perfect attitude loop: Eq. 6 with the baseline's a_u (no F_hat) gives
    e'' + k2 e' + k1 e = F / m, whose steady response is |force| / m (1 / k1 + 1 / |k1 -
    omega^2 + j k2 omega|)."""
    return abs(force) / mass * (1.0 / k1 + 1.0 / abs(complex(k1 - omega ** 2, k2 * omega)))


def test_the_traditional_peaks_are_the_disturbance_over_the_printed_gains(
        traditional_paper: dict) -> None:
    """The paper says the baseline's peaks are 3 m and 3 m; with its printed gains (k1 = k2 = 4)
    and disturbance the closed form gives 2.27 m in x, which the flight meets to 0.1 %, and
    1.36 m for y's steady swing, which the attitude loop (no D_hat) raises to 1.5 m; the
    take-off transient makes y's peak 1.69 m. No term of the printed equations gives 3 m
    (docs/claims.md says so)."""
    ts = traditional_paper["ts"]
    late = ts["t"] >= 10.0
    omega = 0.3 * np.pi
    x = traditional_peak(-4.0, 0.8, 4.0, 4.0, omega)
    y = traditional_peak(2.4, 0.8, 4.0, 4.0, omega)
    assert f"{x:.2f} m" == "2.27 m" and f"{y:.2f} m" == "1.36 m"
    ex, ey = np.abs(ts["x"] - ts["xd"]), np.abs(ts["y"] - ts["yd"])
    assert np.max(ex[late]) == pytest.approx(x, rel=2e-3)
    assert y < np.max(ey[late]) < 1.2 * y
    assert np.max(ex) < 3.0 and np.max(ey) < 0.6 * 3.0
    text = (ROOT / "docs" / "claims.md").read_text()
    assert f"{x:.2f} m" in text and f"{y:.2f} m" in text
