"""Optional imports that a library makes at its own import for a feature the project never uses,
kept out of a flying process's start-up (DESIGN.md, "Speed": start-up).

:func:`without` makes one module unimportable for the moment of that library's import: the
library treats it as not installed, as it is written to (each use names the feature it then
lacks). The block is lifted at once, so the module imports as usual afterwards, for anyone."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def without(name: str, skip: bool = True) -> Iterator[None]:
    """While the block runs, ``import name`` fails with ImportError (``None`` in
    ``sys.modules`` stops an import, as the import system documents); nothing if ``name`` is
    imported already or ``skip`` is false."""
    if not skip or name in sys.modules:
        yield
        return
    sys.modules[name] = None  # type: ignore[assignment]
    try:
        yield
    finally:
        if sys.modules.get(name, 0) is None:
            del sys.modules[name]
