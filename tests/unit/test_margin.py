"""The margin search (scripts/gain_family.py): the rotor rate read in every 2 s window after the
take-off transient, "met with 10 % margin", and docs/claims.md's and the README's margin
blocks equal to what the script renders from the committed margin sweeps (no flight)."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from sitl import claims
from sitl.report.metrics import TRANSIENT_END_S, rotor_rate_after_transient
from tests.paths import ROOT

sys.path.insert(0, str(ROOT / "scripts"))
import gain_family  # noqa: E402


def _rotors(t: np.ndarray, jump_at: float, jump: float) -> dict[str, np.ndarray]:
    """Four rotors at 300 rad/s with one step of ``jump`` rad/s in w3 at ``jump_at``, and a
    larger one (10x) at 1 s, inside the take-off transient."""
    ts = {"t": t, **{w: np.full(t.size, 300.0) for w in ("w1", "w2", "w3", "w4")}}
    ts["w3"] = ts["w3"] + jump * (t >= jump_at) + 10 * jump * ((t >= 1.0) & (t < 1.5))
    return ts


def test_the_worst_window_after_the_transient_is_found() -> None:
    t = np.round(np.arange(0.0, 30.0005, 0.001), 6)
    got = rotor_rate_after_transient(_rotors(t, 17.5, 0.6))
    assert got["control_rate"] == pytest.approx(600.0, rel=1e-6)  # 0.6 rad/s in 1 ms
    assert got["worst_window_s"] == pytest.approx(17.0)  # the 17-19 s window
    assert got["plotted_100hz"] == pytest.approx(60.0, rel=1e-6)  # 0.6 rad/s in 10 ms


def test_the_take_off_transient_is_not_judged() -> None:
    t = np.round(np.arange(0.0, 30.0005, 0.001), 6)
    got = rotor_rate_after_transient(_rotors(t, 40.0, 0.6))  # no step after 3 s
    assert TRANSIENT_END_S == 3.0
    assert got["control_rate"] == pytest.approx(0.0, abs=1e-9)


def test_met_with_margin_is_within_ninety_percent_of_the_bound() -> None:
    claim = claims.BY_KEY["max_ex"]
    assert gain_family.margin_met(claim, {"max_abs_error_m": {"x": 0.539}})
    assert not gain_family.margin_met(claim, {"max_abs_error_m": {"x": 0.541}})
    assert claim.met({"max_abs_error_m": {"x": 0.541}})
    assert gain_family.margin_met(claim, {}) is None


def test_the_claims_page_margin_block_is_what_the_script_renders() -> None:
    text = (ROOT / "docs" / "claims.md").read_text()
    start = text.index(gain_family.DOCS_BEGIN)
    end = text.index(gain_family.DOCS_END) + len(gain_family.DOCS_END)
    assert text[start:end] == gain_family.docs_block()


def test_the_readme_margin_headline_is_what_the_script_renders() -> None:
    text = (ROOT / "README.md").read_text()
    start = text.index(gain_family.README_BEGIN)
    end = text.index(gain_family.README_END) + len(gain_family.README_END)
    assert text[start:end] == gain_family.readme_block()
