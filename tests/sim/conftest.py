"""Fixtures the in-process ground-station tests share (test_gcs_commands, test_orbit,
test_follow): a vehicle hovering in Hold, flown once per module, a fresh copy of it per test,
and a ground station talking to that copy."""

from __future__ import annotations

import copy
from collections.abc import Iterator

import pytest

from autopilot.commander.interface import Mode
from tests.sim.inprocess import Flight


@pytest.fixture(scope="module")
def hovering() -> Flight:
    """Hovering 10 m above home in Hold (flown once per module; each test gets its own copy)."""
    f = Flight()
    c = f.commander
    assert c.arm() is None and c.takeoff(10.0) is None
    assert f.run(20, until=lambda: c.mode is Mode.HOLD)
    f.run(1)
    return f


@pytest.fixture
def flying(hovering: Flight) -> Flight:
    return copy.deepcopy(hovering)


@pytest.fixture
def station(flying: Flight) -> Iterator[object]:
    from tests.sim.test_gcs_commands import Station  # the ground station those tests drive

    s = Station(flying)
    yield s
    s.close()
