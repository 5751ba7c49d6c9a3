"""A second trajectory of the paper's family: the Section 4 experiment on a wider, faster-turning
cylindrical spiral (``missions/scenarios/zhao2020_sec4_wide.toml``,
``missions/trajectories/zhao2020_spiral_wide.csv``: radius 1.5 m, 0.4 rad/s, climbing
0.05 m/s, heading 20 deg cos(0.4 t)), flown with the paper's gains in its idealised loop. The
claims one flight can settle hold there too: the peaks, the rotor limit, the disturbance
estimates and their convergence within 3 s, the lift's smoothness."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import autopilot.control.gains as gains_module
from sitl.report.metrics import (
    LIFT_MAX_RATE_N_S,
    SMOOTH_VARIATION_PER_S,
    compute_metrics,
    convergence_time,
    smoothness,
    variation_per_swing,
)
from sitl.report.timeseries import Timeseries, merge_logs
from sitl.simulate import fly_in_process
from tests.paths import MISSIONS, PAPER_GAINS

WIDE = MISSIONS / "scenarios" / "zhao2020_sec4_wide.toml"
CSV = MISSIONS / "trajectories" / "zhao2020_spiral_wide.csv"


def test_the_rows_are_the_formula() -> None:
    rows = np.loadtxt(CSV, delimiter=",", comments="#", skiprows=6)
    t = rows[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(30.0) and len(t) == 1501
    np.testing.assert_allclose(rows[:, 1], 1.5 * np.sin(0.4 * t), atol=1e-11)
    np.testing.assert_allclose(rows[:, 2], 1.5 * np.cos(0.4 * t), atol=1e-11)
    np.testing.assert_allclose(rows[:, 3], 2.0 + 0.05 * t, atol=1e-11)
    np.testing.assert_allclose(rows[:, 4], math.radians(20.0) * np.cos(0.4 * t), atol=1e-11)


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> Timeseries:
    out: Path = tmp_path_factory.mktemp("wide")
    fly_in_process(WIDE, out, "composite", PAPER_GAINS, estimator="truth", sensors="ideal")
    return merge_logs(out / "plant.csv", out / "autopilot.csv", out / "timeseries.csv")


def test_the_paper_gains_meet_the_peak_claims_on_a_second_spiral(flown: Timeseries) -> None:
    m = compute_metrics(flown)
    assert m["duration_s"] == pytest.approx(30.0)
    assert m["max_abs_error_m"]["x"] < 0.6 and m["max_abs_error_m"]["y"] < 0.3
    assert m["max_abs_error_m"]["z"] < abs(flown["ez"][0]) + 0.01  # the 2 m start below it
    assert m["max_rotor_speed_rpm"] < 4000
    err = m["disturbance_estimate_max_error_N"]
    assert err["x"] < 5.0 and err["y"] < 3.0 and err["z"] < 6.0
    assert max(m["steady_state_abs_error_m"].values()) < 0.02  # it tracks this spiral too


def test_its_estimates_converge_within_3s_and_its_lift_is_smooth(flown: Timeseries) -> None:
    t = flown["t"]
    for axis in "xyz":
        true = flown[f"Fd{axis}"]
        converged = convergence_time(t, flown[f"Fd{axis}_hat"] - true, 0.1 * float(np.ptp(true)))
        assert converged is not None and converged < 3.0, (axis, converged)
    assert smoothness(t, flown["U_L"], 3.0)["max_rate"] < LIFT_MAX_RATE_N_S
    assert variation_per_swing(t, flown["U_L"], 3.0) < SMOOTH_VARIATION_PER_S


def test_a_flight_with_a_boundary_layer_warns_of_theorem_2(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """The paper's stability conditions on the gains (autopilot.control.gains.
    theorem_conditions) are said when a flight starts: beyond_paper.toml's boundary layer.
    (Said once per file and process: another test of this worker may have flown the file.)"""
    monkeypatch.setattr(gains_module, "_WARNED", set())
    beyond = MISSIONS / "gains" / "beyond_paper.toml"
    fly_in_process(MISSIONS / "scenarios" / "zhao2020_sec4.toml", None, "composite", beyond,
                   duration=0.01)
    assert f"warning: {beyond}: Theorem 2" in capsys.readouterr().err
