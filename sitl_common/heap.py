"""The garbage collector and a process that flies in real time (DESIGN.md, "Processes").

A full (oldest-generation) collection walks every object the process holds: the imports,
numba's compiled kernels, the scenario. Measured in a free-run plant: one took 63 ms in the
middle of a hover, 63 physics steps that the autopilot could not answer. The objects made at
start-up live as long as the process, so :func:`freeze_start_up` moves them out of the
collector's reach once, after the warm-up (numba and the kernels in) and before the first step;
later collections walk only what the flight made (cycles are still collected).

Before that, during start-up, the collector is off (:func:`pause_collection`, the first thing
the plant and the autopilot process do): what start-up makes (modules, numba's compiler, the
kernels loaded from the cache) is kept for good, so collecting while it is made only walks it
again and again: on the 2-core machine beside other work (load average 18), importing, building
and flying the first step of the paper experiment in one process took 5.0 s with the collector
and 3.9 s without (medians of 5). Only cyclic garbage waits for
:func:`freeze_start_up`: reference counting frees the rest as always.
"""

from __future__ import annotations

import gc


def pause_collection() -> None:
    """The collector off for start-up (the module docstring), until :func:`freeze_start_up`."""
    gc.disable()


def freeze_start_up(collect: bool = True) -> None:
    """Freeze what start-up made (``gc.freeze``) and collect again from then on (after
    :func:`pause_collection`): called once, by the plant and the autopilot process, just before
    their first step. ``collect``: collect what start-up left over first.

    The plant collects (while the autopilot it waits for warms up). The autopilot collects
    only if its warm-up compiled kernels (:func:`sitl_common.jit.compiled_any`): numba's
    compiler leaves its work behind as cyclic garbage, some 217,000 objects in the autopilot of
    the paper experiment with an empty kernel cache, not to be kept for good. Loading them from
    the cache leaves about 1,300 (the same autopilot), frozen with the rest instead: collecting
    them walks all the 82,000 objects start-up made, 34 ms of its 0.24 s start-up."""
    if collect:
        gc.collect()
    gc.freeze()
    gc.enable()
