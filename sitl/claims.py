"""The paper's claims (Zhao et al. 2020, Section 4.2), each as a bound on one metric of
:func:`sitl.report.compute_metrics`. The paper table, the sweeps and the tests read them here.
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


@dataclass(frozen=True)
class Claim:
    key: str
    title: str
    value: Callable[[Metrics], float | None]
    bound: float  # the claim: value < bound
    unit: str  # of value * scale
    scale: float = 1.0  # for display
    composite_only: bool = False  # a claim about the disturbance estimates

    def applies(self, controller: str) -> bool:
        return not self.composite_only or controller == "composite"

    def met(self, metrics: Metrics) -> bool | None:
        v = self.value(metrics)
        return None if v is None else v < self.bound

    @property
    def bound_text(self) -> str:
        return f"< {fmt(self.bound, self.scale)} {self.unit}"


CLAIMS: tuple[Claim, ...] = (
    Claim("max_ex", "max |e_x|", _at("max_abs_error_m", "x"), 0.6, "m"),
    Claim("max_ey", "max |e_y|", _at("max_abs_error_m", "y"), 0.3, "m"),
    Claim("max_ez_over_initial", "max |e_z| above |e_z(0)|", _above_initial("z"), 0.01, "mm",
          1000.0),
    Claim("steady_ex", "steady |e_x|, t >= 20 s", _at("steady_state_abs_error_m", "x"), 5e-3,
          "mm", 1000.0),
    Claim("steady_ey", "steady |e_y|, t >= 20 s", _at("steady_state_abs_error_m", "y"), 5e-3,
          "mm", 1000.0),
    Claim("steady_ez", "steady |e_z|, t >= 20 s", _at("steady_state_abs_error_m", "z"), 1e-3,
          "mm", 1000.0),
    Claim("heading_steady", "heading steady error", _at("heading", "steady_state_abs_error_deg"),
          0.1, "deg"),
    Claim("heading_settling", "heading settling time", _at("heading", "settling_time_s"), 3.0,
          "s"),
    Claim("max_rotor", "max rotor speed", _at("max_rotor_speed_rpm"), 4000.0, "r/min"),
    Claim("dist_err_x", "F_hat error x, t >= 3 s", _at("disturbance_estimate_max_error_N", "x"),
          5.0, "N", composite_only=True),
    Claim("dist_err_y", "F_hat error y, t >= 3 s", _at("disturbance_estimate_max_error_N", "y"),
          3.0, "N", composite_only=True),
    Claim("dist_err_z", "F_hat error z, t >= 3 s", _at("disturbance_estimate_max_error_N", "z"),
          6.0, "N", composite_only=True),
)
BY_KEY = {c.key: c for c in CLAIMS}


def evaluate(metrics: Metrics, controller: str) -> dict[str, bool | None]:
    """Each applicable claim: met (True), missed (False) or not measurable (None: e.g. a
    heading that never settles has no settling time, which misses the claim)."""
    out: dict[str, bool | None] = {}
    for c in CLAIMS:
        if c.applies(controller):
            met = c.met(metrics)
            out[c.key] = False if met is None and c.key == "heading_settling" else met
    return out


def fmt(value: float | None, scale: float = 1.0, digits: int = 3) -> str:
    """``digits`` significant digits (trailing zeros kept), whole numbers from 1000 up."""
    if value is None:
        return "-"
    v = value * scale
    return f"{v:.0f}" if abs(v) >= 10 ** digits else f"{v:#.{digits}g}".rstrip(".")
