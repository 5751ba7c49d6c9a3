"""Test layout:

* ``tests/unit``: no flights of seconds; the tests that open a socket or start a process are
  marked ``io`` (``tests/unit/conftest.py`` holds every other one to that), so the fast set,
  one process and nothing but the CPU, is ``pytest -m "not io" tests/unit``;
* ``tests/sim``: flights on the in-process loop (``sitl.simulate``), each some seconds, marked
  ``sim``;
* ``tests/flight``: the plant and the autopilot as OS processes on free ports, and the real
  ground-station tools against them, marked ``flight``."""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
MARKED = {HERE / "flight": pytest.mark.flight, HERE / "sim": pytest.mark.sim}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        parents = Path(str(item.fspath)).resolve().parents
        for folder, mark in MARKED.items():
            if folder in parents:
                item.add_marker(mark)


def pytest_configure(config: pytest.Config) -> None:
    """Choose the committed-row sample's seed once, in the main process (workers inherit it)."""
    import os

    from tests.recheck import SEED_ENV, recheck_seed

    if not hasattr(config, "workerinput"):
        os.environ[SEED_ENV] = str(recheck_seed())


def pytest_report_header() -> str:
    import os

    from tests.recheck import SEED_ENV

    return f"committed-row sample: {SEED_ENV}={os.environ.get(SEED_ENV)} (set it to fly it again)"
