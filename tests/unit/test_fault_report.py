"""The README's fault table is the committed output of ``scripts/fault_report.py``
(docs/fault_report.md, with its figure): no figure in it is typed by hand. The script's
summary of a case is checked on flights made up here."""

from __future__ import annotations

import importlib.util
import sys
from types import ModuleType

import numpy as np

from tests.paths import ROOT


def _script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("fault_report",
                                                  ROOT / "scripts" / "fault_report.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fault_report", module)
    spec.loader.exec_module(module)
    return module


def test_readme_table_is_the_committed_output() -> None:
    report = _script()
    committed = (ROOT / "docs" / report.TABLE_FILE).read_text()
    readme = (ROOT / "README.md").read_text()
    assert report.readme_block(readme) == report.readme_block(committed)
    assert (ROOT / "docs" / report.FIGURE_FILE).stat().st_size > 10_000
    assert f"{report.SEEDS} seeds each" in committed  # flown with the script's settings
    for case in report.CASES:
        for controller in report.CONTROLLERS:
            assert f"| {case} | {controller} |" in committed


def test_summary_counts_crashes_and_skips_their_final_error() -> None:
    report = _script()
    t = np.linspace(0.0, 20.0, 201)
    calm = {"t": t, "error": np.full_like(t, 0.01), "crashed_at": None, "crash": ""}
    lost = {"t": t, "error": np.where(t > report.FAULT_T_S, np.where(t > 12.5, 99.0, 5.0),
                                      0.01), "crashed_at": 12.5, "crash": "flipped"}
    cells = report.summary([calm, lost, calm])
    assert cells["crashed"] == f"1 of 3 (1 flipped), at {12.5 - report.FAULT_T_S:.3g} s after it"
    assert cells["final"] == "0.01 [0.01, 0.01] m"
    assert cells["peak"] == "0.01 [0.01, 5] m"  # what came after the crash is not counted
