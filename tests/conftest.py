"""Test layout: ``tests/unit`` runs in one process (fast: ``pytest tests/unit``);
``tests/flight`` starts the plant and the autopilot as OS processes on free ports, and the real
ground-station tools against them. Every test in ``tests/flight`` is marked ``flight``."""

from __future__ import annotations

from pathlib import Path

import pytest

FLIGHT = Path(__file__).resolve().parent / "flight"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if FLIGHT in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.flight)
