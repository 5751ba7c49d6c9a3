"""The speed figures of the docs are what ``scripts/benchmark.py --write`` printed: docs/speed.md's
benchmark block is docs/benchmark/latest.txt, as written, and no speed table stands outside it
(docs/speed.md, the README's Speed section), so a figure is never typed by hand; a change that
moves the figures reruns the benchmark (``python scripts/benchmark.py --write``)."""

from __future__ import annotations

import importlib.util
import re
import sys
from types import ModuleType

from tests.paths import ROOT


def benchmark() -> ModuleType:
    """scripts/benchmark.py as a module (scripts/ is no package)."""
    spec = importlib.util.spec_from_file_location("benchmark", ROOT / "scripts" / "benchmark.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("benchmark", module)
    spec.loader.exec_module(module)
    return module


def table_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def test_the_speed_docs_block_is_the_committed_benchmark_output() -> None:
    b = benchmark()
    output = b.LATEST.read_text()
    assert b.documented_block() == b.speed_block(output)
    # the output says how it was made, on what machine, when, and under what load
    assert output.startswith("command: python scripts/benchmark.py")
    assert re.search(r"^machine: .+load average [0-9.]+, \d{4}-\d\d-\d\d \d\d:\d\d", output,
                     re.MULTILINE)
    assert table_rows(output), "the output has its tables"


def test_no_speed_table_outside_the_block() -> None:
    b = benchmark()
    doc = b.SPEED_DOC.read_text()
    block = b.documented_block()
    assert table_rows(doc.replace(block, "")) == []
    readme = (ROOT / "README.md").read_text()
    speed = readme[readme.index("\n## Speed\n"):]
    speed = speed[:speed.index("\n## ", 1)]
    assert table_rows(speed) == []
