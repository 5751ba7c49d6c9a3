"""The committed sweep results are what the code flies: one run of every variant of each shipped
sweep is flown again and must give the committed row's metrics exactly (the same floats), so
the distributions the README and tests/unit/test_paper_claims.py read cannot drift from the
code; and each test run flies a fresh random sample of every committed row (of every family),
its seed in pytest's header and the tests' ids (``tests/recheck.py``), so every row is checked
over time. A change that moves a flight must fly the sweep again (``sitl sweep FILE --fresh``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sitl import sweep as sweeps
from tests.paths import MISSIONS
from tests.recheck import SEED_ENV, recheck_seed

SHIPPED = ("paper_table", "uncertain_dynamics", "chaos_y")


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


# --------------------------------------------------------------------------- a random sample

SAMPLE = 3  # rows per test run: every committed row is flown again over time


def _pool() -> list[tuple[str, str | None, str]]:
    """(sweep, family or None for the headline, job key) of every committed row."""
    pool = []
    for name in SHIPPED:
        plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
        for family in (None, *plan.families):
            flown = plan if family is None else sweeps.with_family(plan, family)
            if flown.results is not None and (flown.results / "results.jsonl").is_file():
                pool += [(name, family, j.key) for j in sweeps.jobs(flown)]
    return pool


SEED = recheck_seed()
SAMPLED = [pool[i] for pool in [_pool()]
           for i in np.random.default_rng(SEED).choice(len(pool), SAMPLE, replace=False)]


@pytest.mark.parametrize(("name", "family", "key"), SAMPLED,
                         ids=[f"{SEED_ENV}={SEED}:{n}:{f or 'headline'}:{k}"
                              for n, f, k in SAMPLED])
def test_a_random_committed_row_is_what_the_code_flies(name: str, family: str | None,
                                                        key: str) -> None:
    """A fresh random sample of committed rows per run (its seed in the test's id: rerun with
    ``SITL_RECHECK_SEED=<seed>``), every metric compared exactly."""
    plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
    if family is not None:
        plan = sweeps.with_family(plan, family)
    committed = {r["key"]: r for r in sweeps.committed_rows(plan)}[key]
    row = sweeps.fly_job(next(j for j in sweeps.jobs(plan) if j.key == key))
    where = f"{name} ({plan.family}) {key}, {SEED_ENV}={SEED}"
    assert row["error"] is None, where
    flown = json.loads(json.dumps(row["metrics"]))
    differ = [k for k in committed["metrics"] if flown.get(k) != committed["metrics"][k]]
    assert not differ and flown.keys() == committed["metrics"].keys(), f"{where}: {differ}"
    assert row["claims"] == committed["claims"], where
