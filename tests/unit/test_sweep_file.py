"""A sweep file's [sweep] estimator and sensors are every variant's unless it names its own, so
a sweep of the paper's idealised loop says so once (missions/sweeps/paper_table.toml)."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl import sweep as sweeps
from sitl_common.config import ConfigError
from tests.paths import PAPER_GAINS, SCENARIO

HEAD = f"""
[sweep]
name = "s"
scenario = "{SCENARIO}"
runs = 2
estimator = "truth"
sensors = "ideal"

[[variant]]
label = "default"
gains = "{PAPER_GAINS}"

[[variant]]
label = "own"
gains = "{PAPER_GAINS}"
estimator = "ekf"
sensors = "typical"
observer_start = "zero"
"""


def test_the_sweep_head_names_every_variants_loop(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(HEAD)
    plan = sweeps.load_sweep(path)
    by = {v.label: v for v in plan.variants}
    assert (by["default"].estimator, by["default"].sensors) == ("truth", "ideal")
    assert (by["own"].estimator, by["own"].sensors) == ("ekf", "typical")
    assert by["own"].observer_start == "zero" and by["default"].observer_start is None


@pytest.mark.parametrize(("old", "new"), [('estimator = "truth"', "estimator = 3"),
                                          ('estimator = "ekf"', 'estimator = "eskf"'),
                                          ('observer_start = "zero"', 'observer_start = "x"')])
def test_a_bad_loop_name_is_a_clean_error(tmp_path: Path, old: str, new: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(HEAD.replace(old, new, 1))
    with pytest.raises(ConfigError, match=str(path)):
        sweeps.load_sweep(path)


FAMILIES = HEAD.replace('runs = 2\n', 'runs = 2\nfamily = "micrometre"\nresults = "out"\n') + """
[perturb]
initial_position_m = { uniform = [-1e-6, 1e-6] }

[families.nanometre]
initial_position_m = { uniform = [-6e-9, 6e-9] }

[families.attitude]
initial_euler_deg = { uniform = [-0.1, 0.1] }
runs = 1
"""


def test_a_sweep_names_its_perturbation_families(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(FAMILIES)
    plan = sweeps.load_sweep(path)
    assert plan.family == "micrometre" and list(plan.families) == ["nanometre", "attitude"]
    nano = sweeps.with_family(plan, "nanometre")
    assert (nano.family, nano.headline, nano.runs) == ("nanometre", "micrometre", 2)
    assert nano.results == tmp_path / "out" / "nanometre"
    assert sweeps.describe(nano.perturb) == "initial_position_m uniform [-6e-09, 6e-09]"
    # the same seed and run: draws scaled by the family's range, the same variants paired
    micro, = (j.draws for j in sweeps.jobs(plan) if j.key == "default#1")
    nanos, = (j.draws for j in sweeps.jobs(nano) if j.key == "default#1")
    assert micro["initial_position_m.x"] == pytest.approx(nanos["initial_position_m.x"] / 6e-3)
    attitude = sweeps.with_family(plan, "attitude")
    assert attitude.runs == 1 and set(sweeps.jobs(attitude)[0].draws) == {
        "initial_euler_deg.roll", "initial_euler_deg.pitch", "initial_euler_deg.yaw"}
    assert sweeps.with_family(plan, "micrometre") is plan
    with pytest.raises(ConfigError, match="no perturbation family 'pico'.*micrometre, nanometre"):
        sweeps.with_family(plan, "pico")


@pytest.mark.parametrize(("old", "new", "match"), [
    ('family = "micrometre"', 'family = "micro metre"', "family must be a name"),
    ("[families.nanometre]", "[families.micrometre]", "other than"),
    ("runs = 1\n", "runs = 0\n", r"\[families.attitude\] runs"),
    ("[families.nanometre]\n", "[families.nanometre]\nwobble = 1\n", "wobble"),
])
def test_a_bad_family_is_a_clean_error(tmp_path: Path, old: str, new: str, match: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(FAMILIES.replace(old, new, 1))
    with pytest.raises(ConfigError, match=match):
        sweeps.load_sweep(path)
