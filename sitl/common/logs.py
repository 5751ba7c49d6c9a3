"""Per-step CSV logs with bounded memory: rows are collected in chunks and appended to the file
as each chunk fills, so an hour-long live flight costs the same memory as a 30 s experiment."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np

CHUNK_ROWS = 10_000


class CsvLog:
    """Header line, then one row of floats per call to :meth:`append` ("%.10g", comma-separated)."""

    def __init__(self, path: str | Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.columns = tuple(columns)
        self._file = open(self.path, "w")  # noqa: SIM115 - closed in close()
        self._file.write(",".join(self.columns) + "\n")
        self._rows: list[Sequence[float]] = []
        self.rows_written = 0

    def append(self, row: Sequence[float]) -> None:
        self._rows.append(row)
        if len(self._rows) >= CHUNK_ROWS:
            self.flush()

    def flush(self) -> None:
        if self._rows:
            data = np.asarray(self._rows, dtype=float).reshape(-1, len(self.columns))
            np.savetxt(self._file, data, fmt="%.10g", delimiter=",")
            self.rows_written += len(self._rows)
            self._rows.clear()
        self._file.flush()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
