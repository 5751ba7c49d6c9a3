"""Gain sets and gain files (autopilot.control.gains): ranges from the fields' declarations."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from autopilot.control.gains import (
    _SECTIONS,
    Gains,
    load_gains,
    theorem_conditions,
    warn_theorem_conditions,
)
from autopilot.parameters import declared
from sitl_common.config import ConfigError
from tests.paths import MISSIONS, PAPER_GAINS


@pytest.mark.parametrize("path", sorted((MISSIONS / "gains").glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_gain_files_load_with_their_names(path: Path) -> None:
    gains = load_gains(path)
    assert gains.name == path.stem


def test_paper_file_is_the_default_gain_set() -> None:
    assert load_gains(PAPER_GAINS) == Gains()


def test_the_file_layout_covers_every_declared_gain() -> None:
    in_file = sorted(attr for keys in _SECTIONS.values() for attr in keys.values())
    assert in_file == sorted(f.name for f, _ in declared(Gains))


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    """The paper's gain file with one line changed (``new`` empty: the line removed)."""
    text = PAPER_GAINS.read_text()
    assert old in text
    path = tmp_path / "edited.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(("old", "new", "message"), [
    ("l_po = [20, 20, 40]", "l_po = [20, 1e9, 40]",
     "[position_observer] l_po (HSMO_LPO_Y): 1e+09 is outside [0.001, 10000]"),
    ("k2 = [4, 4, 4]", "k2 = [4, 4, 0]",
     "[position_controller] k2 (CNDI_K2_Z): 0 is outside [0.001, 10000]"),
    ("m = [3, 3, 3]", "m = [3, 4, 3]", "[attitude_controller] m (NTSM_M_P): 4 must be odd"),
    ("n = [5, 5, 5]", "n = [5, 5, 5.5]",
     "[attitude_controller] n (NTSM_N_Y): 5.5 is not an integer"),
    ("c = [0.1, 0.1, 0.1]", "c = [0.1, 0.1]", "[attitude_controller] c needs 3 values"),
    ("k = [2, 2, 0.5]", 'k = [2, "2", 0.5]', "[attitude_controller] k (NTSM_K_P): '2' is not"),
    ("l_ao = [200, 500, 50]", "l_ao = 200", "[attitude_observer] l_ao must be a list"),
    ("n = [5, 5, 5]", "n = [5, 5, 3]", "need m < n < 2m, got m=3 n=3"),
    ('observer_input = "commanded"', 'observer_input = "guessed"', "observer_input must be"),
])
def test_a_bad_value_names_the_file_and_the_key(tmp_path: Path, old: str, new: str,
                                                message: str) -> None:
    path = _edited(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        load_gains(path)
    assert str(info.value).startswith(f"{path}: ")
    assert message in str(info.value)


@pytest.mark.parametrize(("old", "message"), [
    ("l_po = [20, 20, 40]", "[position_observer] missing key 'l_po'"),
    ("k = [2, 2, 0.5]", "[attitude_controller] missing key 'k'"),
    ('observer_input = "commanded"', "missing key 'observer_input'"),
])
def test_a_missing_gain_is_an_error_not_a_default(tmp_path: Path, old: str, message: str) -> None:
    path = _edited(tmp_path, old, "")
    with pytest.raises(ConfigError) as info:
        load_gains(path)
    assert str(info.value).startswith(f"{path}: ") and message in str(info.value)


def test_a_truncated_file_is_refused(tmp_path: Path) -> None:
    text = PAPER_GAINS.read_text()
    path = tmp_path / "truncated.toml"
    path.write_text(text[: text.index("[attitude_observer]")])
    with pytest.raises(ConfigError, match=r"truncated.toml: missing section \[attitude_observer\]"):
        load_gains(path)
    with pytest.raises(ConfigError, match="cannot read gain file"):
        load_gains(tmp_path / "absent.toml")


def test_gains_check_their_declarations_and_the_ntsm_pairs() -> None:
    with pytest.raises(ConfigError, match=r"'l_po' \(HSMO_LPO_X\): -1 is outside"):
        replace(Gains(), l_po=(-1.0, 20.0, 40.0))
    with pytest.raises(ConfigError, match="'k' needs 3 values"):
        replace(Gains(), k=(1.0, 1.0))
    with pytest.raises(ConfigError, match="need m < n < 2m, got m=3 n=7"):
        replace(Gains(), n=(5.0, 7.0, 5.0))
    assert replace(Gains(), m=(7.0, 3.0, 3.0), n=(9.0, 5.0, 5.0)).m[0] == 7.0


# Section 4.1's disturbances: F_d = (-4, 2.4, -2.4)[1 + sin(0.3 pi t)] N, so |dF_d/dt| is at most
# (4, 2.4, 2.4) 0.3 pi N/s; tau_d enters Eq. 4 as (-1, 1, -2)[1 + sin(0.2 pi t)] rad/s^2 (the
# torques over J), at most (1, 1, 2) 0.2 pi rad/s^3 fast.
SEC41_FORCE_RATE = tuple(a * 0.3 * math.pi for a in (4.0, 2.4, 2.4))
SEC41_TORQUE_RATE = tuple(a * 0.2 * math.pi for a in (1.0, 1.0, 2.0))


def test_the_paper_gains_meet_the_papers_conditions_for_its_disturbance() -> None:
    gains = load_gains(PAPER_GAINS)
    assert theorem_conditions(gains, 0.8, SEC41_FORCE_RATE, SEC41_TORQUE_RATE) == []


def test_a_broken_condition_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A boundary layer breaks Theorem 2 as stated (a warning naming it, once per file, when a
    flight's inputs are checked); observer gains below the disturbance's rate break Eq. 10 and
    Eq. 16."""
    path = tmp_path / "layer.toml"
    path.write_text(PAPER_GAINS.read_text().replace("phi = [0, 0, 0]", "phi = [0.05, 0, 0]"))
    gains = load_gains(path)
    assert capsys.readouterr().err == ""  # loading alone says nothing: an error stays one line
    assert warn_theorem_conditions(path, gains) == theorem_conditions(gains)
    err = capsys.readouterr().err
    assert err.startswith(f"warning: {path}: Theorem 2") and "phi = [0.05, 0, 0] > 0" in err
    warn_theorem_conditions(path, gains)
    assert capsys.readouterr().err == ""  # once per file
    weak = replace(gains, l_po=(2.0, 20.0, 40.0), l_ao=(200.0, 0.5, 50.0))
    broken = theorem_conditions(weak, 0.8, SEC41_FORCE_RATE, SEC41_TORQUE_RATE)
    assert [b.split(" ", 2)[:2] for b in broken] == [["Theorem", "2"], ["Eq.", "10"],
                                                     ["Eq.", "16"]]
    assert "l_po = [2, 20, 40] below [4.71, 2.83, 2.83] m/s^3" in broken[1]
    assert warn_theorem_conditions(PAPER_GAINS, load_gains(PAPER_GAINS)) == []
    assert capsys.readouterr().err == ""

