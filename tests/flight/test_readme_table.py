"""The README's paper table is exactly what ``sitl paper-table`` prints: no figure in it is typed
by hand, and a change that moves a figure must update the README (``sitl paper-table --write
README.md``)."""

from __future__ import annotations

from sitl import paper_table
from tests.paths import ROOT


def test_readme_table_is_what_the_command_prints() -> None:
    printed = paper_table.render(paper_table.fly_columns())
    assert paper_table.readme_block(ROOT / "README.md") == printed
