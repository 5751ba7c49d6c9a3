"""The PX4-style X vehicle (thrust fractions in PX4's motor order, 5 ms motor) through both
processes: the pair flies the spiral as the in-process loop does, byte for byte, so the plant
and the autopilot read the wire's controls alike."""

from __future__ import annotations

import pytest

from sitl.cli import FlightOptions, fly
from sitl.simulate import fly_in_process
from tests.paths import QUAD_X_SPIRAL

pytestmark = pytest.mark.flight
SECONDS = 5.0  # through the saturated climb and onto the spiral


def test_the_pair_flies_the_x_vehicle_as_the_in_process_loop_does(tmp_path) -> None:
    pair, alone = tmp_path / "pair", tmp_path / "alone"
    pair.mkdir()
    alone.mkdir()
    code = fly(QUAD_X_SPIRAL, pair, "composite", quiet=True, duration=SECONDS,
               flight=FlightOptions(estimator="truth"))
    assert code == 0
    fly_in_process(QUAD_X_SPIRAL, alone, "composite", estimator="truth", duration=SECONDS)
    for name in ("plant.csv", "autopilot.csv"):
        assert (pair / name).read_bytes() == (alone / name).read_bytes(), name
    rows = (pair / "plant.csv").read_text().splitlines()
    assert len(rows) == 1 + round(SECONDS * 1000) + 1
    z = float(rows[-1].split(",")[3])
    assert z > 1.5  # climbed to the spiral (it starts on the ground, 2 m below it)
