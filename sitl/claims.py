"""The paper's claims (Zhao et al. 2020, Section 4.2), each a bound on one metric of
:func:`sitl.report.metrics.compute_metrics`. The README's table, the sweeps and the tests
read them here.

Each claim says its window. The paper's zoomed insets (Figs. 4 and 5) start at 5 s, so its
steady-state claims are read there (``_from5``); this project's earlier reports read them from
20 s, which is kept beside them. The rotor-rate claim was read off Fig. 7's 4-6 s zoom: it is
checked at the control rate and at the 100 Hz a plotted curve shows. "Nominal performance
recovery" compares two flights and lives in :data:`COMPARISONS`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

Metrics = Mapping[str, Any]


def _at(*path: str) -> Callable[[Metrics], float | None]:
    def get(m: Metrics) -> float | None:
        cur: Any = m
        for key in path:
            if not isinstance(cur, Mapping) or cur.get(key) is None:
                return None
            cur = cur[key]
        return float(cur)
    return get


def _above_initial(axis: str) -> Callable[[Metrics], float | None]:
    """How far the largest error rises above the initial one: the paper's "max |e_z| < 2 m"
    is the initial offset (the run starts 2 m below a climbing reference)."""
    def get(m: Metrics) -> float | None:
        peak, first = _at("max_abs_error_m", axis)(m), _at("initial_abs_error_m", axis)(m)
        return None if peak is None or first is None else peak - first
    return get


def _largest(*paths: tuple[str, ...]) -> Callable[[Metrics], float | None]:
    def get(m: Metrics) -> float | None:
        values = [_at(*p)(m) for p in paths]
        return None if any(v is None for v in values) else max(v for v in values if v is not None)
    return get


@dataclass(frozen=True)
class Claim:
    key: str
    title: str
    value: Callable[[Metrics], float | None]
    bound: float
    unit: str  # of value * scale
    scale: float = 1.0  # for display
    above: bool = False  # the claim is value > bound (the baseline's failures)
    # whose claim it is: None for every controller's flight (the paper states them for the
    # composite one; the others are measured against the same bound); the disturbance
    # estimates exist only where a controller uses them
    controllers: tuple[str, ...] | None = None
    never_means_missed: bool = False  # a settling time that never comes misses the claim

    def applies(self, controller: str) -> bool:
        return self.controllers is None or controller in self.controllers

    def met(self, metrics: Metrics) -> bool | None:
        v = self.value(metrics)
        if v is None:
            return False if self.never_means_missed else None
        return v > self.bound if self.above else v < self.bound

    @property
    def bound_text(self) -> str:
        return f"{'>' if self.above else '<'} {fmt(self.bound, self.scale)} {self.unit}"


def _c(key: str, title: str, value: Callable[[Metrics], float | None], bound: float, unit: str,
       scale: float = 1.0, **kw: Any) -> Claim:
    return Claim(key, title, value, bound, unit, scale, **kw)


MM = 1000.0
CLAIMS: tuple[Claim, ...] = (
    _c("max_ex", "max |e_x|", _at("max_abs_error_m", "x"), 0.6, "m"),
    _c("max_ey", "max |e_y|", _at("max_abs_error_m", "y"), 0.3, "m"),
    _c("max_ez_over_initial", "max |e_z| above |e_z(0)| (the 2 m claim)", _above_initial("z"),
       0.01, "mm", MM),
    _c("settle_xyz", "position settling time (slowest axis)",
       _largest(("position_settling_time_s", "x"), ("position_settling_time_s", "y"),
                ("position_settling_time_s", "z")), 5.0, "s", never_means_missed=True),
    _c("steady_ex_from5", "steady |e_x|, t >= 5 s", _at("steady_state_from_5s_abs_error_m", "x"),
       5e-3, "mm", MM),
    _c("steady_ey_from5", "steady |e_y|, t >= 5 s", _at("steady_state_from_5s_abs_error_m", "y"),
       5e-3, "mm", MM),
    _c("steady_ez_from5", "steady |e_z|, t >= 5 s", _at("steady_state_from_5s_abs_error_m", "z"),
       1e-3, "mm", MM),
    _c("steady_ex", "steady |e_x|, t >= 20 s", _at("steady_state_abs_error_m", "x"), 5e-3, "mm",
       MM),
    _c("steady_ey", "steady |e_y|, t >= 20 s", _at("steady_state_abs_error_m", "y"), 5e-3, "mm",
       MM),
    _c("steady_ez", "steady |e_z|, t >= 20 s", _at("steady_state_abs_error_m", "z"), 1e-3, "mm",
       MM),
    _c("heading_steady_from5", "heading steady error, t >= 5 s",
       _at("heading", "steady_state_from_5s_abs_error_deg"), 0.1, "deg"),
    _c("heading_settling", "heading settling time", _at("heading", "settling_time_s"), 3.0, "s",
       never_means_missed=True),
    _c("max_rotor", "max rotor speed", _at("max_rotor_speed_rpm"), 4000.0, "r/min"),
    _c("rotor_rate_control", "rotor rate, 4-6 s, at the control rate",
       _at("rotor_acceleration_max_rad_s2", "control_rate"), 500.0, "rad/s^2"),
    _c("rotor_rate_plotted", "rotor rate, 4-6 s, as a 100 Hz plot shows",
       _at("rotor_acceleration_max_rad_s2", "plotted_100hz"), 500.0, "rad/s^2"),
    _c("dist_err_x", "F_hat error x, t >= 3 s", _at("disturbance_estimate_max_error_N", "x"),
       5.0, "N", controllers=("composite",)),
    _c("dist_err_y", "F_hat error y, t >= 3 s", _at("disturbance_estimate_max_error_N", "y"),
       3.0, "N", controllers=("composite",)),
    _c("dist_err_z", "F_hat error z, t >= 3 s", _at("disturbance_estimate_max_error_N", "z"),
       6.0, "N", controllers=("composite",)),
    # the baseline's own claims: it is as bad as the paper says
    _c("traditional_steady", "traditional: steady |e| (largest axis), t >= 20 s",
       _largest(("steady_state_abs_error_m", "x"), ("steady_state_abs_error_m", "y"),
                ("steady_state_abs_error_m", "z")), 1.0, "m", above=True,
       controllers=("traditional",)),
)
BY_KEY = {c.key: c for c in CLAIMS}
# Claims read by the margin search (scripts/gain_family.py, missions/sweeps/margin.toml), kept
# out of CLAIMS so the committed sweeps' rows stay what they are: the rotor-rate claim in every
# 2 s window after the take-off transient (sitl.report.metrics.rotor_rate_after_transient).
MARGIN_CLAIMS: tuple[Claim, ...] = (
    _c("rotor_rate_after_transient", "rotor rate, every 2 s window from 3 s, at the control rate",
       _at("rotor_rate_after_transient", "control_rate"), 500.0, "rad/s^2"),
)


@dataclass(frozen=True)
class Comparison:
    """A claim about two flights of one run's draws: ``value(subject, baseline)`` < bound."""

    key: str
    title: str
    value: Callable[[Metrics, Metrics], float | None]
    bound: float
    unit: str
    scale: float = 1.0

    def met(self, subject: Metrics, baseline: Metrics) -> bool | None:
        v = self.value(subject, baseline)
        return None if v is None else v < self.bound

    @property
    def bound_text(self) -> str:
        return f"< {fmt(self.bound, self.scale)} {self.unit}"


def _nominal_excess(subject: Metrics, baseline: Metrics) -> float | None:
    """How much larger the composite's steady error (t >= 20 s, largest axis) is than the
    baseline's, both flown without disturbance: the paper's third merit says the observers
    cost nothing when there is nothing to estimate (the composite recovers the baseline's
    nominal performance)."""
    excess = None
    for axis in "xyz":
        a = _at("steady_state_abs_error_m", axis)(subject)
        b = _at("steady_state_abs_error_m", axis)(baseline)
        if a is None or b is None:
            return None
        excess = a - b if excess is None else max(excess, a - b)
    return excess


COMPARISONS: dict[str, Comparison] = {
    "nominal_recovery": Comparison(
        "nominal_recovery", "nominal recovery: composite minus baseline steady |e|, "
        "no disturbance, t >= 20 s", _nominal_excess, 1e-4, "mm", MM),
}


def evaluate(metrics: Metrics, controller: str) -> dict[str, bool | None]:
    """Each claim of ``controller``'s: met (True), missed (False) or not measurable (None)."""
    return {c.key: c.met(metrics) for c in CLAIMS if c.applies(controller)}


def fmt(value: float | None, scale: float = 1.0, digits: int = 3) -> str:
    """``digits`` significant digits (trailing zeros kept), whole numbers from 1000 up."""
    if value is None:
        return "-"
    v = value * scale
    return f"{v:.0f}" if abs(v) >= 10 ** digits else f"{v:#.{digits}g}".rstrip(".")
