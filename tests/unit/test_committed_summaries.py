"""Committed sweep results cannot drift unseen: every ``summary.json`` under
``missions/sweeps/results/`` carries the SHA-256 of its ``results.csv``, and here both are
recomputed from the committed rows (``results.jsonl``): the CSV the rows give must hash to the
summary's hash and to the committed file's, and the summary the rows give (every met share,
median and spread) must be the committed one. An edited row of either file fails this test;
``tests/sim/test_committed_sweeps.py`` flies rows again to hold the rows to the code."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

from sitl import sweep as sweeps
from tests.paths import MISSIONS

RESULTS = MISSIONS / "sweeps" / "results"


def _committed() -> list[tuple[sweeps.Sweep, Path]]:
    """(the sweep under one of its families, its folder) for every committed results folder."""
    out = []
    for path in sorted((MISSIONS / "sweeps").glob("*.toml")):
        plan = sweeps.load_sweep(path)
        for family in (plan.family, *plan.families):
            flown = sweeps.with_family(plan, family)
            if flown.results is not None and (flown.results / "summary.json").is_file():
                out.append((flown, flown.results))
    return out


CASES = _committed()


def _id(case: tuple[sweeps.Sweep, Path]) -> str:
    return f"{case[0].name}-{case[0].family}"


def test_every_committed_summary_belongs_to_a_sweep_family() -> None:
    found = {p.parent for p in RESULTS.rglob("summary.json")}
    assert found == {folder for _, folder in CASES}
    assert len(CASES) >= 2


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_results_csv_is_the_rows_and_its_hash_is_in_the_summary(
        case: tuple[sweeps.Sweep, Path]) -> None:
    plan, folder = case
    summary = json.loads((folder / "summary.json").read_text())
    committed = (folder / "results.csv").read_bytes()
    assert hashlib.sha256(committed).hexdigest() == summary["results_csv_sha256"]
    text = sweeps.csv_text(sweeps.committed_rows(plan))
    assert sweeps.sha256(text) == summary["results_csv_sha256"]
    assert text.encode() == committed


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_the_summary_is_what_the_rows_give(case: tuple[sweeps.Sweep, Path]) -> None:
    plan, folder = case
    summary = json.loads((folder / "summary.json").read_text())
    recomputed = json.loads(json.dumps(sweeps.full_summary(plan, sweeps.committed_rows(plan))))
    assert recomputed.keys() == summary.keys()
    for key in summary:
        assert recomputed[key] == summary[key], f"{folder}: summary.json {key!r} differs"
    shares = sweeps.family_markdown(summary)
    assert (folder / "summary.md").read_text() == (
        sweeps.markdown(summary) + "\n" + (f"\n{shares}\n" if shares else ""))


def test_an_edited_row_changes_the_hash() -> None:
    """The check can fail: one metric of one row moved by 0.05 % gives another hash."""
    plan, _ = CASES[0]
    rows = sweeps.committed_rows(plan)
    edited = json.loads(json.dumps(rows))
    edited[3]["metrics"]["max_abs_error_m"]["x"] *= 1.0005
    assert sweeps.sha256(sweeps.csv_text(edited)) != sweeps.sha256(sweeps.csv_text(rows))
