"""The reference filter that hold and offboard targets fly: smooth, critically damped, and
the same setpoint however often one tick reads it."""

from __future__ import annotations

import math

import pytest

from autopilot.navigation.reference import ReferenceFilter

DT = 0.001


def test_reaches_the_target_without_overshoot_and_turns_the_short_way() -> None:
    f = ReferenceFilter((0.0, 0.0, 2.0), (1.0, 0.0, 0.0), math.radians(170))
    f.set_target((3.0, -1.0, 2.0), math.radians(-170))
    xs = [f.sample(k * DT) for k in range(20_000)]
    assert xs[-1].position == pytest.approx((3.0, -1.0, 2.0), abs=1e-4)
    assert max(s.position[0] for s in xs) <= 3.0 + 1e-9  # critically damped: no overshoot
    assert xs[-1].yaw == pytest.approx(math.radians(190), abs=1e-4)  # through 180, not 0


def test_sampling_twice_at_one_time_returns_the_same_setpoint() -> None:
    f = ReferenceFilter((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), 0.0)
    f.set_target((1.0, 0.0, 2.0), 1.0)
    f.sample(0.0)
    first = f.sample(DT)
    assert f.sample(DT) == first
    assert f.sample(2 * DT) != first
