"""The run's logs as columns: ``plant.csv`` and ``autopilot.csv`` read (a chunk at a time) and
joined on time, with the tracking errors derived (:func:`merge_logs`). A flight that kept its
logs in memory (:func:`sitl.simulate.fly_in_memory`) is joined by the same :func:`join_logs`,
so its metrics are those of its CSVs."""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Any

import numpy as np

from sitl_common.config import open_regular
from sitl_common.quaternions import wrap_pi_array

Timeseries = dict[str, np.ndarray]

AXES_XYZ = ("x", "y", "z")
ANGLES = ("phi", "theta", "psi")
ROTORS = ("w1", "w2", "w3", "w4")
TIME_KEY_SCALE = 1e6  # join key: t rounded to the microsecond
READ_CHUNK_ROWS = 100_000  # rows parsed at a time: reading costs the kept data, not the file


def _read_csv(path: Path, t_end: float | None = None) -> Timeseries:
    """Read a header-named, comma-separated numeric CSV into columns (order-independent),
    ``READ_CHUNK_ROWS`` at a time, keeping the rows with t <= ``t_end`` (all if None)."""
    path = Path(path)
    with os.fdopen(open_regular(path, "log"), encoding="utf-8") as fh:
        header = fh.readline()  # a FIFO or device in a run folder is refused, never read
        names = [n.strip() for n in header.strip().split(",")]
        if not header.strip() or any(not n for n in names):
            raise ValueError(f"{path}: missing or malformed header row")
        if "t" not in names:
            raise ValueError(f"{path}: no 't' column")
        try:
            data = _read_rows(fh, len(names), names.index("t"), t_end)
        except ValueError:  # blank fields or odd tokens: fall back to the tolerant parser
            data = np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float)
            data = np.atleast_2d(data) if data.size else np.empty((0, len(names)))
            if t_end is not None and data.shape[1] == len(names):
                data = data[data[:, names.index("t")] <= t_end + 1e-9]
    if data.size == 0:
        data = np.empty((0, len(names)))
    if data.shape[1] != len(names):
        raise ValueError(f"{path}: {data.shape[1]} data columns but {len(names)} header names")
    cols: Timeseries = {}
    for i, name in enumerate(names):
        cols.setdefault(name, data[:, i].copy())  # first occurrence wins on duplicate names
    return cols


def _read_rows(fh: Any, width: int, t_col: int, t_end: float | None) -> np.ndarray:
    """The remaining rows of an open CSV, parsed in chunks, up to t <= t_end (time-ordered)."""
    chunks = []
    while True:
        lines = list(itertools.islice(fh, READ_CHUNK_ROWS))
        if not lines:
            break
        chunk = np.loadtxt(lines, delimiter=",", ndmin=2, dtype=float)
        if t_end is not None:
            kept = chunk[chunk[:, t_col] <= t_end + 1e-9]
            chunks.append(kept)
            if len(kept) < len(chunk):
                break
        else:
            chunks.append(chunk)
    return np.concatenate(chunks) if chunks else np.empty((0, width))


def _write_csv(path: Path, cols: Timeseries) -> None:
    """Write columns as a header-named CSV with enough digits for microsecond time stamps,
    a chunk of rows at a time (no second copy of the whole table)."""
    names = list(cols)
    n = len(cols[names[0]]) if names else 0
    with Path(path).open("w") as fh:
        fh.write(",".join(names) + "\n")
        for start in range(0, n, READ_CHUNK_ROWS):
            block = np.column_stack([cols[k][start:start + READ_CHUNK_ROWS] for k in names])
            np.savetxt(fh, block, delimiter=",", fmt="%.12g")


def load_timeseries(path: Path) -> Timeseries:
    """Load a CSV written by :func:`merge_logs` (or any header-named log) as column arrays."""
    return _read_csv(Path(path))


def load_log(path: Path) -> Timeseries:
    """One log as columns: a CSV (:func:`_read_csv`) or an ``.npz`` of one array per column,
    as ``sitl sweep --keep-logs`` writes them (the values the CSV would hold)."""
    path = Path(path)
    if path.suffix != ".npz":
        return _read_csv(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            cols = {name: np.asarray(data[name], dtype=float) for name in data.files}
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a log of columns ({exc})") from exc
    if "t" not in cols:
        raise ValueError(f"{path}: no 't' column")
    return cols


def merge_logs(plant_csv: Path, autopilot_csv: Path, out_csv: Path,
               t_end: float | None = None) -> Timeseries:
    """Inner-join plant and autopilot logs on t (rounded to 1 us) and add tracking errors.

    Columns are plant columns, then autopilot columns not already present (t included), then
    the derived ``ex, ey, ez`` (position minus reference) and ``epsi`` (psi - psid wrapped to
    (-pi, pi]). Rows are sorted by time; with ``t_end`` (the end of the trajectory flown) only
    rows with t <= t_end are read and kept. The result is written to ``out_csv`` and returned.
    """
    merged = join_logs(_read_csv(Path(plant_csv), t_end), _read_csv(Path(autopilot_csv), t_end))
    out_csv = Path(out_csv)
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    _write_csv(out_csv, merged)
    return merged


def join_logs(plant: Timeseries, auto: Timeseries, t_end: float | None = None) -> Timeseries:
    """:func:`merge_logs`'s table from logs already in columns (read from CSV or kept in
    memory): the inner join on t (rounded to 1 us), then ``ex, ey, ez`` and ``epsi``; with
    ``t_end``, only the rows with t <= t_end."""
    if t_end is not None:
        plant = _until(plant, t_end)
        auto = _until(auto, t_end)
    kp = np.round(plant["t"] * TIME_KEY_SCALE).astype(np.int64)
    ka = np.round(auto["t"] * TIME_KEY_SCALE).astype(np.int64)
    ip: np.ndarray | slice
    ia: np.ndarray | slice
    if len(kp) == len(ka) and bool(np.all(kp[1:] > kp[:-1])) and np.array_equal(kp, ka):
        ip = ia = slice(None)  # the same rising times (a flight's two logs): the join is all
    else:
        _, ip, ia = np.intersect1d(kp, ka, assume_unique=False, return_indices=True)

    merged: Timeseries = {name: col[ip] for name, col in plant.items()}
    for name, col in auto.items():
        if name not in merged:
            merged[name] = col[ia]
    for axis in AXES_XYZ:
        if axis in merged and f"{axis}d" in merged:
            merged[f"e{axis}"] = merged[axis] - merged[f"{axis}d"]
    if "psi" in merged and "psid" in merged:
        merged["epsi"] = wrap_pi_array(merged["psi"] - merged["psid"])
    return merged


def _until(cols: Timeseries, t_end: float) -> Timeseries:
    """The rows with t <= t_end (as :func:`_read_csv` keeps them)."""
    kept = cols["t"] <= t_end + 1e-9
    return cols if kept.all() else {name: col[kept] for name, col in cols.items()}


def column(ts: Timeseries, name: str) -> np.ndarray | None:
    """Column if it exists and holds at least one finite value, else None (curve skipped)."""
    a = ts.get(name)
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    return a if np.isfinite(a).any() else None
