"""Trajectory files: sampled references flown from a scenario.

A trajectory file (CSV: ``t, x, y, z, yaw``; seconds, metres and radians in the paper frame,
x north, y west, z up, yaw counter-clockwise from north) is interpolated by a quintic spline,
so position, velocity and acceleration feed-forward are smooth (C^4), and the derivatives come
from the spline, not from the controller. From the first row on the setpoint is the spline's, its
derivatives included (the paper's reference is defined from t = 0: a setpoint held at rest at
t = 0 would step to the spline's motion a millisecond later, the 6 deg pitch-reference spike of
Fig. 9); before the first row and after the last it holds that row's position and yaw at rest.

Wherever a trajectory file is named, a setpoint source class from outside may be named instead
(``pkg.module:Class`` or ``file.py:Class``, built with no arguments; :func:`load_trajectory`):
anything that keeps the :class:`sitl_common.setpoints.Trajectory` protocol.
"""

from __future__ import annotations

import bisect
import math
from array import array
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.navigation.spline import quintic_pieces
from autopilot.plugins import is_spec, load_class, missing_members
from sitl_common.config import ConfigError, read_text, referred_by
from sitl_common.jit import CompiledStep, kernel
from sitl_common.setpoints import Setpoint, Trajectory, hold

MAX_ROWS = 1_000_000
# Bound of each column's magnitude: t [s] (a week), x, y, z [m] from home, yaw [rad] unwrapped.
BOUNDS = (7 * 24 * 3600.0, 10_000.0, 10_000.0, 10_000.0, 1_000.0)


def _row(path: Path, number: int, line: str) -> list[float]:
    """One data row: five finite numbers within :data:`BOUNDS`, t not negative."""
    fields = line.split(",")
    if len(fields) != 5:
        raise ConfigError(f"{path}: line {number}: expected 5 values, got {len(fields)}")
    row = []
    for name, text, bound in zip(SampledTrajectory.COLUMNS, fields, BOUNDS, strict=True):
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"{path}: line {number}: {name} is not a number: "
                              f"{text.strip()!r}") from None
        low = 0.0 if name == "t" else -bound
        if not (math.isfinite(value) and low <= value <= bound):
            raise ConfigError(f"{path}: line {number}: {name} = {text.strip()} is outside "
                              f"[{low:g}, {bound:g}]")
        row.append(value)
    return row


class SampledTrajectory:
    """Quintic-spline interpolation of sampled (t, x, y, z, yaw) rows."""

    COLUMNS = ("t", "x", "y", "z", "yaw")
    pure = True  # sample(t) depends on t alone: it may be sampled ahead (FlightModeManager.prepare)

    def __init__(self, t: np.ndarray, xyz_yaw: np.ndarray) -> None:
        if len(t) < 6:
            raise ConfigError("a trajectory needs at least 6 rows for quintic interpolation")
        if not np.all(np.diff(t) > 0):
            raise ConfigError("trajectory times must be strictly increasing")
        if not np.all(np.isfinite(xyz_yaw)):
            raise ConfigError("trajectory values must be finite")
        values = np.array(xyz_yaw, dtype=float)
        values[:, 3] = np.unwrap(values[:, 3])
        self._breaks, self._coeffs = quintic_pieces(np.asarray(t, dtype=float), values)
        self.start_time = float(t[0])
        self.duration = float(t[-1])
        self._first = values[0].tolist()
        self._last = values[-1].tolist()
        self._interval = 0

    @staticmethod
    def from_csv(path: str | Path) -> SampledTrajectory:
        """Load a trajectory file; comment lines start with '#'. Every value must be a finite
        number within :data:`BOUNDS`. Raises ConfigError naming the file and line."""
        path = Path(path)
        lines = [(n, ln) for n, ln in enumerate(read_text(path, "trajectory").splitlines(), 1)
                 if ln.strip() and not ln.lstrip().startswith("#")]
        header = [h.strip() for h in lines[0][1].split(",")] if lines else []
        if tuple(header) != SampledTrajectory.COLUMNS:
            raise ConfigError(f"{path}: header must be 't,x,y,z,yaw', got {','.join(header)!r}")
        if len(lines) - 1 > MAX_ROWS:
            raise ConfigError(f"{path}: more than {MAX_ROWS} rows")
        data = np.array([_row(path, n, ln) for n, ln in lines[1:]]).reshape(-1, 5)
        try:
            return SampledTrajectory(data[:, 0], data[:, 1:])
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from exc

    def warm_up(self) -> None:
        """Sample once, so that loading or compiling the spline kernel (sitl_common/jit.py)
        happens before the first step (:meth:`autopilot.flight_stack.FlightStack.warm_up`)."""
        self.sample(self.start_time)

    def _find_interval(self, t: float) -> int:
        i = self._interval  # sampling is nearly always monotonic: try the last interval first
        b = self._breaks
        if not (b[i] <= t < b[i + 1]):
            i = min(max(bisect.bisect_right(b, t) - 1, 0), len(b) - 2)
            self._interval = i
        return i

    @cached_property
    def _flat_coeffs(self) -> tuple[array[float], int, CompiledStep]:
        """``_coeffs`` as one flat buffer for :func:`spline_sample` (interval by interval,
        channel by channel, highest power first), the number of coefficients per channel, and
        the kernel as a :class:`sitl_common.jit.CompiledStep` (compiled or loaded here, at the
        first sample)."""
        order = len(self._coeffs[0][0])
        flat = array("d", [a for interval in self._coeffs for channel in interval
                           for a in channel])
        if len(flat) != len(self._coeffs) * 4 * order:
            raise ValueError("every interval needs 4 channels of equally many coefficients")
        spline = CompiledStep(spline_sample, result=Setpoint)
        spline.warm_up(flat, 0, order, 0.0)
        return flat, order, spline

    def compiled_form(self) -> tuple[float, float, Any, Any, int, Any, Any]:
        """The trajectory as :func:`sample_kernel` takes it after ``t``: (start time, duration,
        breaks, the flat coefficients, coefficients per channel, the first and the last row's
        x, y, z, yaw), for compiled loops that sample it (:mod:`sitl.segments`,
        :mod:`sitl.floor`)."""
        flat, order, _ = self._flat_coeffs
        return (self.start_time, self.duration, np.asarray(self._breaks, dtype=np.float64),
                np.frombuffer(flat), order, np.asarray(self._first), np.asarray(self._last))

    def sample(self, t: float) -> Setpoint:
        if t < self.start_time:
            p = self._first
            return hold((p[0], p[1], p[2]), p[3])
        if t > self.duration:
            p = self._last
            return hold((p[0], p[1], p[2]), p[3])
        b, i = self._breaks, self._interval
        if not (b[i] <= t < b[i + 1]):  # _find_interval's first test, without its call
            i = self._find_interval(t)
        coeffs, order, spline = self._flat_coeffs
        start, h = i * 4 * order, t - b[i]
        return spline(coeffs, start, order, h)  # type: ignore[no-any-return]


@kernel
def sample_kernel(t: float, start_time: float, duration: float, breaks: Any, coeffs: Any,
                  order: int, first: Any, last: Any) -> tuple[Any, Any, Any, float, float]:
    """:meth:`SampledTrajectory.sample` at ``t`` in compiled code (its :meth:`compiled_form`):
    the first row held before the start, the last after the end, else the spline in the
    interval whose break is the last at or before ``t`` (the one ``sample``'s bisection finds;
    it keeps the last interval only to find it sooner)."""
    zero = (0.0, 0.0, 0.0)
    if t < start_time:
        return (first[0], first[1], first[2]), zero, zero, first[3], 0.0
    if t > duration:
        return (last[0], last[1], last[2]), zero, zero, last[3], 0.0
    i = int(np.searchsorted(breaks, t, side="right")) - 1
    i = min(max(i, 0), len(breaks) - 2)
    return spline_sample(coeffs, i * 4 * order, order, t - breaks[i])


def load_trajectory(value: str | Path | object, where: str,
                    base: Path | None = None) -> Trajectory:
    """The trajectory ``value`` names: a trajectory file (CSV), or a setpoint source class
    (``module:Class`` or ``file.py:Class``, a relative file from ``base``) built with no
    arguments; or a setpoint source object, as it is. A class or object is checked against the
    protocol (:func:`check_trajectory`). ConfigError naming ``where``."""
    if not isinstance(value, str | Path):
        return check_trajectory(value, where)
    if not is_spec(str(value)):
        with referred_by(where):
            return SampledTrajectory.from_csv(value)
    cls = load_class(str(value), where, base)
    try:
        source = cls()
    except Exception as exc:  # noqa: BLE001 - the user's class: any failure is an input error
        raise ConfigError(f"{where}: {cls.__name__}() fails: {type(exc).__name__}: "
                          f"{exc}") from None
    return check_trajectory(source, where)


def check_trajectory(source: object, where: str) -> Trajectory:
    """``source`` if it keeps the protocol: a ``duration`` > 0 (``math.inf``: no end) and a
    ``sample(t)`` whose setpoint at its start is finite; a ConfigError naming ``where``."""
    what = type(source).__name__
    if missing_members(type(source), ("sample",)):
        raise ConfigError(f"{where}: {what} is not a trajectory: it lacks sample "
                          "(sitl_common.setpoints.Trajectory)")
    try:
        duration = source.duration  # type: ignore[attr-defined]
        first = Setpoint(*source.sample(0.0))  # type: ignore[attr-defined]
    except Exception as exc:  # noqa: BLE001 - the user's class: any failure is an input error
        raise ConfigError(f"{where}: {what}.sample(0.0) fails: {type(exc).__name__}: "
                          f"{exc}") from None
    if isinstance(duration, bool) or not isinstance(duration, int | float) or not duration > 0:
        raise ConfigError(f"{where}: {what}.duration must be a number > 0 (math.inf: no "
                          f"end), got {duration!r}")
    numbers = [*first.position, *first.velocity, *first.acceleration, first.yaw, first.yaw_rate]
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in numbers):
        raise ConfigError(f"{where}: {what}.sample(0.0) must be a Setpoint of finite "
                          f"numbers, got {first!r}")
    return source  # type: ignore[return-value]


@kernel
def spline_sample(coeffs: Any, start: int, order: int,
                  h: float) -> tuple[Any, Any, Any, float, float]:
    """The spline at ``h`` past its interval's break: ``order`` coefficients per channel (x, y,
    z, yaw; highest power first) from ``coeffs[start]`` on. Horner for the value and the first
    two derivatives at once -> (position, velocity, acceleration, yaw, yaw rate), the fields of
    a :class:`Setpoint`."""
    p0x = p1x = p2x = p0y = p1y = p2y = p0z = p1z = p2z = p0w = p1w = 0.0
    for ch in range(4):
        p0 = p1 = p2 = 0.0
        first = start + ch * order
        for j in range(order):
            p2 = p2 * h + 2.0 * p1
            p1 = p1 * h + p0
            p0 = p0 * h + coeffs[first + j]
        if ch == 0:
            p0x, p1x, p2x = p0, p1, p2
        elif ch == 1:
            p0y, p1y, p2y = p0, p1, p2
        elif ch == 2:
            p0z, p1z, p2z = p0, p1, p2
        else:
            p0w, p1w = p0, p1
    return (p0x, p0y, p0z), (p1x, p1y, p1z), (p2x, p2y, p2z), p0w, p1w

