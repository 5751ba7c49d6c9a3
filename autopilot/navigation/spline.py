"""The quintic spline of a trajectory file, computed by SciPy once and then read from a cache.

A trajectory file's spline (:class:`autopilot.navigation.trajectory.SampledTrajectory`) is
SciPy's: ``make_interp_spline(t, y, k=5)`` per channel, as piecewise polynomials
(``PPoly.from_spline``). Importing ``scipy.interpolate`` costs about 0.2 s of the autopilot's
0.5 s start-up budget (issue 8), yet its answer for a given file never changes. So the pieces
are cached, in the manner of Python's bytecode and numba's kernel cache: a file in
``__pycache__/splines`` next to this module, named by a hash of the rows (bytes), SciPy's version
and this cache's format. A hit reads the very floats SciPy computed (``.npz`` keeps float64
exactly), so a flight from the cache is the flight from SciPy bit for bit
(``tests/unit/test_spline_cache.py``). A cache that cannot be written (a read-only install) or a
file that cannot be read as the expected arrays is ignored: the spline is computed again.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

FORMAT = b"quintic-ppoly-1"
CACHE_DIR = Path(__file__).resolve().parent / "__pycache__" / "splines"

Pieces = tuple[list[float], list[list[list[float]]]]  # breaks; per interval, per channel


def quintic_pieces(t: np.ndarray, values: np.ndarray) -> Pieces:
    """The breaks and, per interval and channel, the polynomial coefficients in powers of
    (t - break), highest first, of a quintic interpolating spline through ``values[:, ch]`` at
    ``t`` (SciPy's, from the cache when it has them)."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    values = np.ascontiguousarray(values, dtype=np.float64)
    path = CACHE_DIR / f"{_key(t, values)}.npz"
    cached = _read(path, t, values.shape[1])
    breaks, coefficients = cached if cached is not None else _scipy_pieces(t, values)
    if cached is None:
        _write(path, breaks, coefficients)
    return breaks.tolist(), coefficients.transpose(1, 2, 0).tolist()


def _scipy_pieces(t: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SciPy's breaks (the spline's knots, repeated ones included: their intervals are empty
    and never sampled) and coefficients, shape (6, intervals, channels)."""
    from scipy.interpolate import PPoly, make_interp_spline  # 0.2 s to import: only here

    pieces = [PPoly.from_spline(make_interp_spline(t, values[:, ch], k=5))
              for ch in range(values.shape[1])]
    return pieces[0].x, np.stack([piece.c for piece in pieces], axis=2)


def _key(t: np.ndarray, values: np.ndarray) -> str:
    digest = hashlib.sha256(FORMAT)
    digest.update(_scipy_version().encode())
    digest.update(np.asarray(t.shape + values.shape, dtype=np.int64).tobytes())
    digest.update(t.tobytes())
    digest.update(values.tobytes())
    return digest.hexdigest()[:32]


def _scipy_version() -> str:
    """SciPy's version, from its package (a few ms, and numba imports it anyway when it
    starts), not from ``importlib.metadata`` (which scans every installed distribution: 17 ms
    of the autopilot's start-up); the same string either way."""
    try:
        import scipy
    except ImportError:
        return "unknown"
    return str(scipy.__version__)


def _read(path: Path, t: np.ndarray, channels: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The cached breaks and coefficients, or None (no file, or not what it should hold: the
    n + 6 knots of a quintic spline through n rows from the first row's time to the last's)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            breaks, coefficients = data["breaks"], data["coefficients"]
    except (OSError, ValueError, KeyError, EOFError):
        return None
    if (breaks.shape != (len(t) + 6,) or coefficients.shape != (6, len(t) + 5, channels)
            or breaks.dtype != np.float64 or coefficients.dtype != np.float64
            or breaks[0] != t[0] or breaks[-1] != t[-1]):
        return None
    return breaks, coefficients


def _write(path: Path, breaks: np.ndarray, coefficients: np.ndarray) -> None:
    """Write atomically (a temporary file renamed), so that a process reading at the same
    time sees the whole file or none; any failure leaves no cache."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, breaks=breaks, coefficients=coefficients)
            os.replace(temporary, path)
        except BaseException:
            os.unlink(temporary)
            raise
    except OSError:
        pass
