"""The paper's claims (Section 4.2) tested on distributions, not on one draw: the committed
results of ``missions/sweeps/paper_table.toml`` (50 runs per column, the initial position moved
by up to 1 um: the micrometre family; the nanometre and attitude families beside it) and
``missions/sweeps/uncertain_dynamics.toml``. tests/sim/test_committed_sweeps.py
holds those results equal to what the code flies; here they are judged, and docs/claims.md's table
is held equal to what ``sitl sweep missions/sweeps/paper_table.toml --markdown`` prints."""

from __future__ import annotations

from typing import Any

import pytest

from sitl import claims
from sitl import sweep as sweeps
from tests.paths import MISSIONS, ROOT

BEGIN, END = "<!-- claims-table: begin -->", "<!-- claims-table: end -->"
PEAK_CLAIMS = ("max_ex", "max_ey", "max_ez_over_initial", "max_rotor", "dist_err_x", "dist_err_y",
               "dist_err_z")


def _load(name: str) -> tuple[sweeps.Sweep, list[dict[str, Any]], dict[str, Any]]:
    plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
    rows = sweeps.committed_rows(plan)
    return plan, rows, sweeps.summarize(plan, rows)


@pytest.fixture(scope="module")
def table() -> dict[str, Any]:
    return _load("paper_table")[2]


@pytest.fixture(scope="module")
def uncertain() -> tuple[sweeps.Sweep, list[dict[str, Any]], dict[str, Any]]:
    return _load("uncertain_dynamics")


def met(summary: dict[str, Any], variant: str, claim: str) -> float:
    fraction = summary["variants"][variant]["claims"][claim]["fraction_met"]
    assert fraction is not None, f"{variant}: {claim} not measured"
    return float(fraction)


def median(summary: dict[str, Any], variant: str, claim: str) -> float:
    value = summary["variants"][variant]["claims"][claim]["median"]
    assert value is not None, f"{variant}: {claim} has no value"
    return float(value)


def test_the_claims_page_table_is_what_the_sweep_prints(table: dict[str, Any]) -> None:
    text = (ROOT / "docs" / "claims.md").read_text()
    assert BEGIN in text and END in text
    block = text.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    assert block == sweeps.markdown(table)


def test_the_claims_page_shows_every_familys_met_shares() -> None:
    """docs/claims.md's families table is the headline summary's: the micrometre family's met
    shares beside the nanometre and the initial-attitude families', each flown to the end."""
    plan = sweeps.load_sweep(MISSIONS / "sweeps" / "paper_table.toml")
    summary = sweeps.full_summary(plan, sweeps.committed_rows(plan))
    assert list(summary["families"]) == ["micrometre", "nanometre", "attitude"]
    text = (ROOT / "docs" / "claims.md").read_text()
    begin, end = "<!-- families-table: begin -->", "<!-- families-table: end -->"
    block = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert block == sweeps.family_markdown(summary)


@pytest.mark.parametrize(("name", "families"), [("uncertain_dynamics", ["model_error", "attitude"]),
                                                ("chaos_y", ["nanometre", "micrometre"])])
def test_the_claims_page_shows_the_other_sweeps_families(name: str, families: list[str]) -> None:
    """docs/claims.md's families table of each other committed sweep is its headline summary's:
    two families flown to the end, met shares side by side (issue 23, deliverable 3)."""
    plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
    summary = sweeps.full_summary(plan, sweeps.committed_rows(plan))
    assert list(summary["families"]) == families
    text = (ROOT / "docs" / "claims.md").read_text()
    begin, end = f"<!-- families-table {name}: begin -->", f"<!-- families-table {name}: end -->"
    assert begin in text and end in text
    block = text.split(begin, 1)[1].split(end, 1)[0].strip()
    assert block == sweeps.family_markdown(summary)


def test_every_run_flew(table: dict[str, Any]) -> None:
    for label, variant in table["variants"].items():
        assert variant["runs"] == table["runs"] == 50, label
        assert variant["failed"] == 0, label


def test_beyond_the_paper_meets_every_claim_in_95_percent_of_runs(table: dict[str, Any]) -> None:
    """beyond_paper.toml meets every claim in 95 % of the perturbed runs, the rotor-rate claim
    at the control rate included, where the paper's gains meet it in no run; nominal recovery
    only against the traditional law with the same gains (the weaker baseline; against the
    paper's: the test below)."""
    for claim in table["variants"]["beyond the paper"]["claims"]:
        assert met(table, "beyond the paper", claim) >= 0.95, claim
    recovery = table["comparisons"]["nominal_recovery: beyond the paper, no disturbance vs "
                                    "traditional, beyond-the-paper gains, no disturbance"]
    assert recovery["fraction_met"] >= 0.95
    assert met(table, "paper gains", "rotor_rate_control") == 0.0


def test_against_the_papers_baseline_beyond_the_paper_misses_nominal_recovery(
        table: dict[str, Any]) -> None:
    """The fair comparison: against the paper's baseline as printed (the traditional law with
    the paper's gains) the beyond-the-paper set's steady error without disturbance exceeds the
    baseline's by more than the 0.1 mm bound in every run; its pass is against the traditional
    law flown with its own gains, a weaker baseline (README)."""
    fair = table["comparisons"]["nominal_recovery: beyond the paper, no disturbance vs "
                                "traditional, no disturbance"]
    assert fair["fraction_met"] == 0.0
    assert fair["p5"] > 1e-4
    weak = table["variants"]["traditional, beyond-the-paper gains, no disturbance"]["claims"]
    printed = table["variants"]["traditional, no disturbance"]["claims"]
    assert weak["steady_ex"]["median"] > 100 * printed["steady_ex"]["median"]


def test_the_paper_gains_do_not_recover_the_nominal_performance(table: dict[str, Any]) -> None:
    """Without any disturbance the composite controller with the printed gains keeps a steady
    error of millimetres where the baseline's is micrometres: the lumped observers estimate the
    attitude loop's own lag (README)."""
    recovery = table["comparisons"]["nominal_recovery: paper gains, no disturbance vs "
                                    "traditional, no disturbance"]
    assert recovery["fraction_met"] == 0.0
    assert recovery["p5"] > 1e-3


@pytest.mark.parametrize("variant", ["paper gains", "paper gains, observers from 0",
                                     "tuned (k3 = 5)", "tuned, observers from 0"])
def test_the_peaks_the_rotor_limit_and_the_estimates_hold_in_every_run(
        table: dict[str, Any], variant: str) -> None:
    for claim in PEAK_CLAIMS:
        assert met(table, variant, claim) == 1.0, claim


@pytest.mark.parametrize("variant", ["paper gains", "paper gains, observers from 0"])
def test_the_paper_gains_never_settle_the_heading(table: dict[str, Any], variant: str) -> None:
    """k_3 = 0.5: Eq. 23's equivalent control balances k_3 sign(sigma) at |e'| = 5.8e-4 rad/s,
    so the initial 15 deg heading error stays (README), from either observer start."""
    assert met(table, variant, "heading_steady_from5") == 0.0
    assert met(table, variant, "heading_settling") == 0.0


def test_starting_the_observers_at_zero_moves_the_heading_result(table: dict[str, Any]) -> None:
    """The observers' initial state is a choice the paper does not make; it decides the paper
    gains' 5 s heading error and the tuned set's settling time."""
    assert (median(table, "paper gains, observers from 0", "heading_steady_from5")
            < 0.8 * median(table, "paper gains", "heading_steady_from5"))
    assert (median(table, "tuned, observers from 0", "heading_settling")
            < 0.8 * median(table, "tuned (k3 = 5)", "heading_settling"))


def test_the_tuned_set_settles_the_heading_in_every_run(table: dict[str, Any]) -> None:
    for variant in ("tuned (k3 = 5)", "tuned, observers from 0"):
        assert met(table, variant, "heading_steady_from5") == 1.0
        assert met(table, variant, "heading_settling") == 1.0


def test_the_printed_law_misses_the_rotor_rate_claim_in_every_run(table: dict[str, Any]) -> None:
    """sign(sigma) in Eq. 23 switches the torque every millisecond: at the control rate the
    rotors' rate of change is far above 500 rad/s^2 in every run."""
    for variant in ("paper gains", "tuned (k3 = 5)", "applied inputs"):
        assert met(table, variant, "rotor_rate_control") == 0.0
        assert median(table, variant, "rotor_rate_control") > 4 * 500.0


def test_the_traditional_baseline_is_as_bad_as_the_paper_says(table: dict[str, Any]) -> None:
    assert met(table, "traditional", "traditional_steady") == 1.0
    assert met(table, "traditional", "heading_steady_from5") == 0.0


def test_every_claim_is_in_the_table(table: dict[str, Any]) -> None:
    printed = sweeps.markdown(table)
    for claim in claims.CLAIMS:
        assert claim.title.replace("|", "\\|") in printed, claim.key
    assert claims.COMPARISONS["nominal_recovery"].title.replace("|", "\\|") in printed


def test_composite_against_traditional_under_model_error(uncertain: tuple[Any, Any, Any]) -> None:
    """Uncertain dynamics (the paper's title): with the controller's mass, inertia and lift off
    by up to 20, 30 and 10 %, the composite controller flies every run to the end and keeps its
    steady state (t >= 20 s, worst axis) below 5 % of the traditional baseline's in every paired
    run the baseline survives (beyond the paper: below 0.1 %); the baseline diverges in some."""
    plan, rows, _ = uncertain
    by = {(r["variant"], r["run"]): r["metrics"] for r in rows}
    steady = claims.BY_KEY["traditional_steady"].value  # largest axis, t >= 20 s
    survived = [n for n in range(plan.runs) if steady(by[("traditional", n)]) is not None]
    assert 0 < len(survived) < plan.runs  # the baseline is lost in some runs, not all
    for composite, ratio in (("composite, paper gains", 0.05),
                             ("composite, beyond the paper", 1e-3)):
        for run in range(plan.runs):
            assert by[(composite, run)]["duration_s"] == 30.0, (composite, run)
            assert steady(by[(composite, run)]) is not None, (composite, run)
        for run in survived:
            a, b = steady(by[(composite, run)]), steady(by[("traditional", run)])
            assert a is not None and b is not None and a < ratio * b, (composite, run)
    assert plan.results is not None
    for factor in ("mass", "inertia", "lift_coefficient"):
        assert (plan.results / f"against_model_{factor}.png").is_file()
