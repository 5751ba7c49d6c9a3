"""MAVLink telemetry logs (.tlog): each message preceded by a big-endian uint64 timestamp in
microseconds, the format QGroundControl and MAVProxy write and pymavlink's mavlogdump reads.

The simulator link is logged with simulated time as the timestamp, so a lockstep run's log is
the same bit for bit every time.
"""

from __future__ import annotations

import struct
from pathlib import Path
from types import TracebackType

from pymavlink.dialects.v20 import common as mavlink


class TlogWriter:
    """Append MAVLink messages to a .tlog file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb", buffering=1 << 20)  # noqa: SIM115 - closed in close()

    def write(self, time_usec: int, message: mavlink.MAVLink_message) -> None:
        """Log one packed or received message (its wire bytes) at ``time_usec``."""
        self._file.write(struct.pack(">Q", time_usec))
        self._file.write(message.get_msgbuf())

    def close(self) -> None:
        if not self._file.closed:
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
