"""MAVLink telemetry logs (.tlog): each message preceded by a big-endian uint64 timestamp in
microseconds, the format QGroundControl and MAVProxy write and pymavlink's mavlogdump reads.

The simulator link is logged with simulated time as the timestamp, so a lockstep run's log is
the same bit for bit every time. Like the CSV logs (:mod:`sitl.common.logs`) the file is locked
against a second writer, flushed once per simulated second in whole records (a killed process
leaves a log that ends on a record boundary) and may keep only one step per period.
"""

from __future__ import annotations

import struct
from pathlib import Path
from types import TracebackType

from pymavlink.dialects.v20 import common as mavlink

from sitl.common.logs import FLUSH_PERIOD_S, PeriodFilter, open_exclusive, write_all

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append MAVLink messages to a .tlog file."""

    def __init__(self, path: str | Path, *, keep_period_s: float = 0.0) -> None:
        self.path = Path(path)
        self._file = open_exclusive(self.path)
        self._pending: list[bytes] = []
        self._next_flush_usec = 0
        self._filter = PeriodFilter(int(round(keep_period_s * 1e6)))
        self._started = False

    def write(self, time_usec: int, message: mavlink.MAVLink_message) -> None:
        """Log one packed or received message (its wire bytes) at ``time_usec``."""
        if time_usec >= self._next_flush_usec:  # before this step's first record: whole steps
            self.flush()
            self._next_flush_usec = time_usec + int(FLUSH_PERIOD_S * 1e6)
        if self._filter.keep(time_usec):
            self._pending.append(_STAMP.pack(time_usec) + message.get_msgbuf())

    def flush(self) -> None:
        """Hand the records so far to the operating system."""
        if self._pending and not self._file.closed:
            if not self._started:  # the first records replace any earlier log
                self._file.truncate(0)
                self._started = True
            write_all(self._file, b"".join(self._pending))
            self._pending.clear()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
