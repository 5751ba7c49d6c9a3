"""The committed sweep results are what the code flies: one run of every variant of each shipped
sweep is flown again and must give the committed row's metrics exactly (the same floats), so
the distributions the README and tests/unit/test_paper_claims.py read cannot drift from the
code. A change that moves a flight must fly the sweep again (``sitl sweep FILE --fresh``)."""

from __future__ import annotations

import json

import pytest

from sitl import sweep as sweeps
from tests.paths import MISSIONS

SHIPPED = ("paper_table", "uncertain_dynamics")


def _cases() -> list[tuple[str, str]]:
    """(sweep, job key): variant i re-flies run i (mod runs), so different draws are checked."""
    cases = []
    for name in SHIPPED:
        plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
        for i, variant in enumerate(plan.variants):
            cases.append((name, f"{variant.label}#{(7 * i) % plan.runs}"))
    return cases


@pytest.mark.parametrize(("name", "key"), _cases())
def test_a_committed_run_is_what_the_code_flies(name: str, key: str) -> None:
    plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
    committed = {r["key"]: r for r in sweeps.committed_rows(plan)}[key]
    job = next(j for j in sweeps.jobs(plan) if j.key == key)
    row = sweeps.fly_job(job)
    assert row["error"] is None
    assert json.loads(json.dumps(row["metrics"])) == committed["metrics"]
    assert row["claims"] == committed["claims"]
