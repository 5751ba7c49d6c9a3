"""The in-process loop flies exactly what the two-process pair flies.

Both are ``sitl.simulate.simulate`` with the same plant model and the same flight stack; the
pair puts the MAVLink link between them, the in-process loop rounds the frame and the command
as the link does (``mavlink_link.codec.as_received``). So the paper experiment's logs must be
equal byte for byte: a sweep run in one process reports the pair's numbers.
"""

from __future__ import annotations

import pytest

from sitl.simulate import fly_in_process
from tests.paths import PAPER_GAINS, SCENARIO


@pytest.mark.parametrize("flight", ["composite_paper", "traditional_paper"])
def test_in_process_logs_equal_the_pairs_bit_for_bit(flight, request, tmp_path) -> None:
    pair = request.getfixturevalue(flight)
    controller = flight.split("_")[0]
    fly_in_process(SCENARIO, tmp_path, controller, PAPER_GAINS, estimator="truth",
                   sensors="ideal")
    for name in ("plant.csv", "autopilot.csv"):
        in_process = (tmp_path / name).read_bytes()
        assert in_process == (pair["dir"] / name).read_bytes(), name
