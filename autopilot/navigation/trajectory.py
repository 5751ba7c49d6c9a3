"""Trajectory files: sampled references flown from a scenario.

A trajectory file (CSV: ``t, x, y, z, yaw``; seconds, metres and radians in the paper frame,
x north, y west, z up, yaw counter-clockwise from north) is interpolated by a quintic spline,
so position, velocity and acceleration feed-forward are smooth (C^4), and the derivatives come
from the spline, not from the controller. Before the first row and after the last the setpoint
holds that row's position and yaw at rest.
"""

from __future__ import annotations

import bisect
from pathlib import Path

import numpy as np
from scipy.interpolate import PPoly, make_interp_spline

from autopilot.navigation.setpoint import Setpoint, hold
from sitl.common.config import ConfigError


class SampledTrajectory:
    """Quintic-spline interpolation of sampled (t, x, y, z, yaw) rows."""

    COLUMNS = ("t", "x", "y", "z", "yaw")

    def __init__(self, t: np.ndarray, xyz_yaw: np.ndarray) -> None:
        if len(t) < 6:
            raise ConfigError("a trajectory needs at least 6 rows for quintic interpolation")
        if not np.all(np.diff(t) > 0):
            raise ConfigError("trajectory times must be strictly increasing")
        if not np.all(np.isfinite(xyz_yaw)):
            raise ConfigError("trajectory values must be finite")
        values = np.array(xyz_yaw, dtype=float)
        values[:, 3] = np.unwrap(values[:, 3])
        pieces = [PPoly.from_spline(make_interp_spline(t, values[:, ch], k=5)) for ch in range(4)]
        self._breaks: list[float] = pieces[0].x.tolist()
        # per interval, per channel: polynomial coefficients in powers of (t - break), highest first
        self._coeffs = [
            [piece.c[:, i].tolist() for piece in pieces] for i in range(pieces[0].c.shape[1])
        ]
        self.start_time = float(t[0])
        self.duration = float(t[-1])
        self._first = values[0].tolist()
        self._last = values[-1].tolist()
        self._interval = 0

    @staticmethod
    def from_csv(path: str | Path) -> SampledTrajectory:
        """Load a trajectory file; comment lines start with '#'. Raises ConfigError."""
        path = Path(path)
        try:
            with open(path) as f:
                lines = [ln for ln in f if ln.strip() and not ln.lstrip().startswith("#")]
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read trajectory: {exc}") from exc
        header = [h.strip() for h in lines[0].split(",")] if lines else []
        if tuple(header) != SampledTrajectory.COLUMNS:
            raise ConfigError(f"{path}: header must be 't,x,y,z,yaw', got {','.join(header)!r}")
        try:
            data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]])
        except ValueError as exc:
            raise ConfigError(f"{path}: non-numeric value: {exc}") from exc
        if data.ndim != 2 or data.shape[1] != 5:
            raise ConfigError(f"{path}: every row needs 5 values")
        try:
            return SampledTrajectory(data[:, 0], data[:, 1:])
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from exc

    def _find_interval(self, t: float) -> int:
        i = self._interval  # sampling is nearly always monotonic: try the last interval first
        b = self._breaks
        if not (b[i] <= t < b[i + 1]):
            i = min(max(bisect.bisect_right(b, t) - 1, 0), len(b) - 2)
            self._interval = i
        return i

    def sample(self, t: float) -> Setpoint:
        if t <= self.start_time:
            p = self._first
            return hold((p[0], p[1], p[2]), p[3])
        if t > self.duration:
            p = self._last
            return hold((p[0], p[1], p[2]), p[3])
        i = self._find_interval(t)
        h = t - self._breaks[i]
        pos, vel, acc = [], [], []
        for coeffs in self._coeffs[i]:
            # Horner for the value and the first two derivatives at once
            p0 = p1 = p2 = 0.0
            for a in coeffs:
                p2 = p2 * h + 2.0 * p1
                p1 = p1 * h + p0
                p0 = p0 * h + a
            pos.append(p0)
            vel.append(p1)
            acc.append(p2)
        return Setpoint(
            (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2]), (acc[0], acc[1], acc[2]),
            pos[3], vel[3],
        )

