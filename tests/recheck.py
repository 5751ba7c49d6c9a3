"""The seed of the random sample of committed sweep rows each test run flies again
(tests/sim/test_committed_sweeps.py): chosen once per run, printed in pytest's header and in
the tests' ids, and given back with ``SITL_RECHECK_SEED=<seed>`` to fly the same sample."""

from __future__ import annotations

import hashlib
import os
import time

SEED_ENV = "SITL_RECHECK_SEED"


def recheck_seed() -> int:
    """``SITL_RECHECK_SEED`` if set, else one from the CI run (GitHub's run id and attempt),
    else the clock. pytest's main process sets the variable (``tests/conftest.py``), so every
    pytest-xdist worker, which inherits it, collects the same sample."""
    given = os.environ.get(SEED_ENV)
    if given:
        return int(given)
    run = os.environ.get("GITHUB_RUN_ID", "") + os.environ.get("GITHUB_RUN_ATTEMPT", "")
    if run:
        return int(hashlib.sha256(run.encode()).hexdigest()[:8], 16)
    return time.time_ns() % 2**32
