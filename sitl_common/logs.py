"""Per-step logs that survive the process and are never shared (DESIGN.md, "Logs").

* **Flushed every simulated second** (on the log's own time column) and on close, so a
  ``kill -9`` loses at most the last second of rows, and a caught signal none (the processes
  close their logs on SIGINT, SIGTERM and SIGHUP). A row is kept as numbers when it comes and
  formatted by :meth:`CsvLog.format_pending`, which the processes call while they wait for
  their peer (off the lockstep path; a flush formats whatever is left); the write itself is
  one ``write`` of at most a second of rows, done by a writer thread (:class:`Writer`), so a
  slow disk never stalls the loop.
* **One writer**: a log file is locked (``fcntl.flock``) when the process starts, so a second
  process given the same folder is refused with :class:`LogInUse` and the first one's log is
  untouched. The file is emptied only when its first row comes: a process that never flies
  (an autopilot refused by the plant, a restarted one) leaves an earlier log as it was.
* **Decimated on request**: ``keep_period_s`` keeps the first row of each period of simulated
  time (live flights; experiments keep every step).

A flight that needs its log only for numbers (a sweep's) keeps it in memory instead:
:class:`ColumnLog` takes the same rows and holds them as one numpy array per column, each value
rounded to the CSV's ``LOG_DIGITS`` significant digits (:func:`as_logged`), so its columns are
what reading its CSV back would give, bit for bit.
"""

from __future__ import annotations

import fcntl
import os
import queue
import struct
import threading
from collections.abc import Callable, Collection, Sequence
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

import numpy as np

from sitl_common.config import ConfigError, shown

FLUSH_PERIOD_S = 1.0  # of simulated time
LIVE_LOG_RATE_HZ = 50.0  # live (free-run) flights keep one step per 20 ms of simulated time
LOG_DIGITS = 10  # significant digits of a logged value (CsvLog's "%.10g")


class LogInUse(ConfigError):
    """Another process is writing this log file."""


_FAILURES: list[tuple[Path, OSError]] = []  # the first failed write of each log


def write_failures() -> list[tuple[Path, OSError]]:
    """The logs of this process whose writer failed (a full disk, ...), each with its first
    error: said once the process has closed its logs (:mod:`sitl_common.errors`, exit 3)."""
    return list(_FAILURES)


def csv_log_head(head: bytes) -> bool:
    """Whether a file's first bytes are those of a :class:`CsvLog` (its time column first)."""
    return head.startswith(b"t,")


def open_exclusive(path: Path, ours: Callable[[bytes], bool] = csv_log_head) -> BinaryIO:
    """``path`` opened for appending and locked against every other writer (the caller empties
    it when it starts writing); a file another process holds is left alone (:class:`LogInUse`,
    judged first: a log being written is ours whatever its first bytes are yet). A log folder
    that is a file, read-only or otherwise unusable is a ConfigError naming it, and so is a file
    in the log's place that is not a log (``ours`` tells from its first bytes): the process
    never empties a file it did not write."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        special = path.is_symlink() or (path.exists() and not path.is_file())
        f = None if special else open(path, "ab", buffering=0)  # noqa: SIM115 - closed by caller
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise ConfigError(f"{shown(path.parent)}: cannot write the log {path.name} there: "
                          f"{reason}") from exc
    if f is None:
        raise ConfigError(f"{shown(path)}: the log is a symlink or not a regular file; the "
                          "logs are written only to files of their own")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise LogInUse(f"{path}: another process is writing this log; give each process its "
                       "own log folder") from None
    try:
        with open(path, "rb") as existing:
            head = existing.read(16)
    except OSError as exc:
        f.close()
        raise ConfigError(f"{shown(path)}: cannot read the log: {exc.strerror}") from exc
    if head and not ours(head):
        f.close()
        raise ConfigError(f"{shown(path)}: the file in the log's place is not a log of this "
                          "project; it is left as it is")
    return f


def write_all(f: BinaryIO, data: bytes) -> None:
    """Write every byte (a raw file may take a write in parts)."""
    view = memoryview(data)
    while view:
        view = view[f.write(view) or 0:]


class Writer:
    """The writes of one log file, in a thread: :meth:`submit` hands over bytes (written in
    order, whole) and returns at once, so the loop never waits for the disk. The first write
    after ``truncate`` empties the file first."""

    def __init__(self, f: BinaryIO) -> None:
        self.file = f
        self._queue: queue.SimpleQueue[tuple[bytes, bool] | None] = queue.SimpleQueue()
        self._done = threading.Condition()
        self._submitted = self._written = 0
        self.error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name=f"log {f.name}", daemon=True)
        self._thread.start()

    def submit(self, data: bytes, truncate: bool = False) -> None:
        self._submitted += 1
        self._queue.put((data, truncate))

    def drain(self) -> None:
        """Block until everything submitted is written (or failed)."""
        with self._done:
            self._done.wait_for(lambda: self._written >= self._submitted)

    def close(self) -> None:
        """Write what is left, stop the thread and close the file."""
        self._queue.put(None)
        self._thread.join()
        self.file.close()

    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            data, truncate = item
            try:
                if truncate:
                    self.file.truncate(0)
                write_all(self.file, data)
            except OSError as exc:  # a full disk loses rows, never the flight
                if self.error is None:
                    self.error = exc
                    _FAILURES.append((Path(self.file.name), exc))
            with self._done:
                self._written += 1
                self._done.notify_all()


class PeriodFilter:
    """Keeps the first time stamp of each ``period_usec`` (0: keeps everything), and every
    record that shares a kept time stamp."""

    def __init__(self, period_usec: int) -> None:
        self.period_usec = period_usec
        self._bin = -1
        self._kept = -1

    def keep(self, t_usec: int) -> bool:
        if self.period_usec <= 0 or t_usec == self._kept:
            return True
        b = t_usec // self.period_usec
        if b == self._bin:
            return False
        self._bin, self._kept = b, t_usec
        return True


class CsvLog:
    """Header line, then one row of floats per call to :meth:`append` ("%.10g",
    comma-separated). The first column is time in seconds (it paces flushing and decimation).
    """

    def __init__(self, path: str | Path, columns: Sequence[str], *,
                 keep_period_s: float = 0.0) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._writer = Writer(open_exclusive(self.path))
        self._row_format = ",".join([f"%.{LOG_DIGITS}g"] * len(self.columns)) + "\n"
        self._rows: list[Sequence[float]] = []  # kept, not yet formatted
        self._text: list[str] = []  # formatted, not yet flushed
        self._started = False
        self._closed = False
        self._next_flush_usec = 0
        self._filter = PeriodFilter(int(round(keep_period_s * 1e6)))
        self.rows_written = 0

    def append(self, row: Sequence[float]) -> None:
        t_usec = int(round(row[0] * 1e6))
        if not self._filter.keep(t_usec):
            return
        self._rows.append(row)
        if t_usec >= self._next_flush_usec:
            self.flush()
            self._next_flush_usec = t_usec + int(FLUSH_PERIOD_S * 1e6)

    def extend(self, rows: np.ndarray) -> None:
        """Rows as a block (a compiled segment's, :mod:`sitl.segments`), each :meth:`append`ed."""
        append = self.append
        for row in rows.tolist():
            append(row)

    def start(self) -> None:
        """The flight has begun (its first step) before any row: a CSV waits for its first row
        (its header comes with it); a log with a head of its own writes it here."""

    def format_pending(self) -> None:
        """Format the rows kept since the last call (cheap to call when there are none)."""
        if self._rows:
            fmt = self._row_format
            self._text.extend(fmt % tuple(row) for row in self._rows)
            self._rows.clear()

    def flush(self) -> None:
        """Hand the rows so far to the writer (they survive a kill of the process)."""
        self.format_pending()
        if self._text and not self._closed:
            data = "".join(self._text).encode()
            if not self._started:  # the first rows: this run's log replaces any earlier one
                data = (",".join(self.columns) + "\n").encode() + data
            self._writer.submit(data, truncate=not self._started)
            self._started = True
            self.rows_written += len(self._text)
            self._text.clear()

    def drain(self) -> None:
        """Block until every flushed row is in the file."""
        self._writer.drain()

    def close(self) -> None:
        """Flush and close; a log that got no row keeps what the file held before, or just
        its header if it was empty."""
        if not self._closed:
            self.flush()
            self._writer.drain()
            f = self._writer.file
            if not self._started and os.fstat(f.fileno()).st_size == 0:
                self._writer.submit((",".join(self.columns) + "\n").encode())
            self._closed = True
            self._writer.close()

    def __enter__(self) -> CsvLog:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


# --------------------------------------------------------------------------- logs in memory

_EXACT_POWERS = 10.0 ** np.arange(23)  # 1e0 .. 1e22: every one exact in a double
_HALF_MARGIN = 1e-5  # > the rounding error of |v| 10^k < 1e10 (half an ulp, <= 2^-20)


def as_logged(values: np.ndarray) -> np.ndarray:
    """``values`` as a :class:`CsvLog` row holds them and a reader parses them back:
    ``float("%.10g" % v)`` for each, bit for bit, computed for whole arrays.

    With k = LOG_DIGITS - 1 - floor(log10 |v|), v 10^k rounded to an integer m is the logged
    digits and m / 10^k (one correctly rounded division of exact doubles) is the double that
    the decimal m e-k parses to. Where that could go wrong - v 10^k within rounding error of a
    half, the decimal exponent misjudged by log10 near a power of ten, k outside 0..22 (|v| >=
    1e10 or < 1e-13: 10^k not exact) - the value is formatted and parsed as the CSV does;
    zeros, NaN and inf are kept."""
    v = np.asarray(values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        mag = np.abs(v)
        k = np.log10(mag)
        np.floor(k, out=k)
        np.subtract(LOG_DIGITS - 1, k, out=k)
        power = _EXACT_POWERS.take(k.astype(np.intp), mode="clip")  # NaN, inf: any, see below
        scaled = v * power
        m = np.rint(scaled)
        out: np.ndarray = m / power
        np.subtract(scaled, m, out=m)  # the part rounded away, in [-0.5, 0.5]
        np.abs(m, out=m)
        np.abs(scaled, out=scaled)
        fast = (scaled >= 10.0 ** (LOG_DIGITS - 1)) & (scaled < 10.0 ** LOG_DIGITS)
        fast &= m < 0.5 - _HALF_MARGIN
        slow = ~fast
    np.copyto(out, v, where=slow)  # zeros (their sign too), NaN and inf are logged as they are
    slow &= mag > 0.0
    slow &= mag < np.inf
    if slow.any():
        fmt = f"%.{LOG_DIGITS}g"
        out[slow] = [float(fmt % x) for x in v[slow].tolist()]
    return out


class ColumnLog:
    """A per-step log kept in memory, as columns: :meth:`append` takes :class:`CsvLog`'s rows
    (time first); :meth:`columns` gives one array per column of ``keep`` (None: every column),
    holding what the CSV log would (:func:`as_logged`).

    A row is packed as doubles into a block of ``BLOCK_ROWS`` rows as it comes (``struct``: no
    Python float outlives its step, so the log costs 8 bytes a value and leaves the CPU's
    caches to the loop); a full block becomes one array of the kept columns."""

    BLOCK_ROWS = 1024

    def __init__(self, columns: Sequence[str], keep: Collection[str] | None = None) -> None:
        self._index = [i for i, name in enumerate(columns) if keep is None or name in keep]
        self.names = tuple(columns[i] for i in self._index)
        self._width = len(columns)
        self._blocks: list[np.ndarray] = []
        self.append: Callable[[Sequence[float]], None]  # a row in (time first)
        self.extend: Callable[[np.ndarray], None]  # rows in, as an array (time first)
        # the block's free rows as an array to write rows into, and how many were written
        self.free_rows: Callable[[], np.ndarray]
        self.wrote: Callable[[int], None]
        self.append, self.extend, self.free_rows, self.wrote, self._flush = self._packer()

    def _packer(self) -> tuple[Callable[[Sequence[float]], None], Callable[[np.ndarray], None],
                               Callable[[], np.ndarray], Callable[[int], None],
                               Callable[[], None]]:
        """(append, extend, free_rows, wrote, flush): a row packed at the next place of the
        block (a closure: its state in cells, not attributes, for the per-step call); rows of
        an array copied there as they are, the same doubles; the block's free rows as an array
        (a compiled segment writes its rows there, :mod:`sitl.segments`), and that ``n`` of
        them were written; the block so far made an array."""
        row = struct.Struct(f"={self._width}d")
        pack, size, end = row.pack_into, row.size, row.size * self.BLOCK_ROWS
        buffer = bytearray(end)
        offset = 0

        def append(values: Sequence[float]) -> None:
            nonlocal offset
            pack(buffer, offset, *values)
            offset += size
            if offset == end:
                flush()

        def extend(rows: np.ndarray) -> None:
            nonlocal offset
            if rows.ndim != 2 or rows.shape[1] != self._width:
                raise ValueError(f"rows of {self._width} columns expected, got {rows.shape}")
            data = np.ascontiguousarray(rows, dtype=np.float64).data.cast("B")
            start = 0
            while start < len(data):
                n = min(end - offset, len(data) - start)
                buffer[offset:offset + n] = data[start:start + n]
                offset += n
                start += n
                if offset == end:
                    flush()

        def free_rows() -> np.ndarray:
            rows = (end - offset) // size
            return np.frombuffer(buffer, float, rows * self._width, offset).reshape(
                rows, self._width)

        def wrote(n: int) -> None:
            nonlocal offset
            offset += n * size
            if offset == end:
                flush()

        def flush() -> None:
            nonlocal offset
            rows = offset // size
            if rows:
                block = np.frombuffer(buffer, float, rows * self._width)
                # the kept columns, a column per row (a copy: the buffer is reused)
                kept = block.reshape(rows, self._width).T[self._index]
                self._blocks.append(as_logged(kept))
                offset = 0

        return append, extend, free_rows, wrote, flush

    def columns(self) -> dict[str, np.ndarray]:
        """The kept columns, one array each (the first occurrence of a repeated name)."""
        self._flush()
        data = (np.concatenate(self._blocks, axis=1) if self._blocks
                else np.empty((len(self.names), 0)))
        out: dict[str, np.ndarray] = {}
        for i, name in enumerate(self.names):
            out.setdefault(name, data[i])  # each a contiguous row of the one array
        return out
