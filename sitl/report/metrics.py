"""The scalar metrics of one run (:func:`compute_metrics`): tracking errors, settling times,
rotor speeds and accelerations, and the errors of the observers' and the estimator's outputs,
as the paper quotes them in Section 4.2. Numbers only (numpy, no matplotlib)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sitl.report.timeseries import ANGLES, AXES_XYZ, ROTORS, Timeseries
from sitl_common.frames import RAD_S_TO_RPM
from sitl_common.quaternions import wrap_pi_array

POSITION_BAND_FRACTION = 0.02
POSITION_BAND_FLOOR_M = 0.05
ZERO_HEADING_RAD = 1e-9


def _finite_or_none(v: Any) -> float | None:
    """Turn a numpy scalar into a JSON-safe float, mapping NaN/inf to None."""
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _max_abs(a: np.ndarray | None, mask: np.ndarray | None = None) -> float | None:
    """Max of |a| over finite samples (optionally masked); None if nothing is left."""
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    if mask is not None:
        a = a[mask]
    a = np.abs(a[np.isfinite(a)])
    return float(a.max()) if a.size else None


def _first_abs(a: np.ndarray | None) -> float | None:
    """|a[0]|, or None for a missing or empty column."""
    return None if a is None or not a.size else _finite_or_none(abs(a[0]))


def settling_time(t: np.ndarray, err: np.ndarray, band: float) -> float | None:
    """First time after which |err| stays <= band to the end of the run (absolute t).

    Returns t[k+1] where k is the last sample outside the band (non-finite counts as outside),
    t[0] if the error never leaves the band, and None if it is still outside at the end.
    """
    t = np.asarray(t, dtype=float)
    e = np.abs(np.asarray(err, dtype=float))
    if t.size == 0:
        return None
    outside = ~(e <= band)
    if not outside.any():
        return float(t[0])
    last = int(np.flatnonzero(outside)[-1])
    return float(t[last + 1]) if last + 1 < t.size else None


def position_errors(ts: Timeseries) -> dict[str, np.ndarray | None]:
    """Position tracking errors ex, ey, ez: logged if present, else position minus reference."""
    out: dict[str, np.ndarray | None] = {}
    for axis in AXES_XYZ:
        if f"e{axis}" in ts:
            out[axis] = np.asarray(ts[f"e{axis}"], dtype=float)
        elif axis in ts and f"{axis}d" in ts:
            out[axis] = ts[axis] - ts[f"{axis}d"]
        else:
            out[axis] = None
    return out


def heading_error(ts: Timeseries) -> np.ndarray | None:
    """Heading error psi - psid wrapped to (-pi, pi], or None when either angle is missing."""
    if "epsi" in ts:
        return np.asarray(ts["epsi"], dtype=float)
    if "psi" in ts and "psid" in ts:
        return wrap_pi_array(ts["psi"] - ts["psid"])
    return None


def attitude_error_rates(ts: Timeseries) -> dict[str, np.ndarray]:
    """True attitude-error rates d(e_*)/dt by np.gradient of truth angle minus its reference.

    Uses phi/theta/psi from the plant and phid/thetad/psid from the autopilot; the psi
    difference is wrapped then unwrapped so the +-pi seam does not produce a spike.
    """
    out: dict[str, np.ndarray] = {}
    t = np.asarray(ts.get("t", np.empty(0)), dtype=float)
    if t.size < 2:
        return out
    for ang in ANGLES:
        if ang not in ts or f"{ang}d" not in ts:
            continue
        e = ts[ang] - ts[f"{ang}d"]
        if ang == "psi":
            e = np.unwrap(wrap_pi_array(e))
        out[ang] = np.gradient(e, t)
    return out


ESTIMATE_GROUPS = (  # (metrics key, estimated columns, unit scale)
    ("position_m", ("x", "y", "z"), 1.0),
    ("velocity_m_s", ("vx", "vy", "vz"), 1.0),
    ("attitude_deg", ANGLES, math.degrees(1.0)),
)


def estimate_errors(ts: Timeseries) -> dict[str, np.ndarray]:
    """Estimate minus truth for every estimated column (``x_hat`` - ``x``, ...; angles wrapped
    to (-pi, pi]); empty when the run logs no estimate (the truth estimator)."""
    out: dict[str, np.ndarray] = {}
    for _, names, _ in ESTIMATE_GROUPS:
        for name in names:
            if f"{name}_hat" in ts and name in ts:
                e = ts[f"{name}_hat"] - ts[name]
                out[name] = wrap_pi_array(e) if name in ANGLES else e
    return out


def estimation_errors(ts: Timeseries) -> dict[str, Any] | None:
    """Max and RMS of estimate minus truth for position [m], velocity [m/s] and attitude
    [deg] per axis, and the fraction of logged steps the estimator called healthy; None
    without a logged estimate."""
    errors = estimate_errors(ts)
    if not errors:
        return None
    out: dict[str, Any] = {}
    for key, names, scale in ESTIMATE_GROUPS:
        group = {n: np.abs(errors[n]) * scale for n in names if n in errors}
        out[key] = {
            "max": {n: _max_abs(e) for n, e in group.items()},
            "rms": {n: float(np.sqrt(np.nanmean(e * e))) if e.size else None
                    for n, e in group.items()},
        }
    healthy = ts.get("ekf_healthy")
    out["healthy_fraction"] = float(np.mean(healthy > 0.5)) if healthy is not None and \
        healthy.size else None
    return out


PAPER_STEADY_FROM_S = 5.0  # the paper's zoomed insets of Figs. 4 and 5 start here
ROTOR_RATE_WINDOW_S = (4.0, 6.0)  # Fig. 7's zoom, where the paper reads the rotors' rates
PLOT_PERIOD_S = 0.01  # a rotor curve as a plotted figure shows it (100 points a second)


def rotor_accelerations(ts: Timeseries, window: tuple[float, float] = ROTOR_RATE_WINDOW_S
                        ) -> dict[str, float | None]:
    """Largest |d omega_i / dt| [rad/s^2] of any rotor over ``window``: at the log's (control)
    rate, and as a figure plotted at PLOT_PERIOD_S would show it (the rotor speeds sampled every
    10 ms, then differenced). The paper's claim (< 500 rad/s^2, Section 4.2) was read off its
    Fig. 7 zoom; a sign() in the attitude law makes the speeds jump every control step, which
    only the control-rate figure shows."""
    t = np.asarray(ts.get("t", np.empty(0)), dtype=float)
    inside = (t >= window[0]) & (t <= window[1])
    if inside.sum() < 3 or any(w not in ts for w in ROTORS):
        return {"control_rate": None, "plotted_100hz": None}
    tw = t[inside]
    fine, plotted = 0.0, 0.0
    grid = np.arange(tw[0], tw[-1] + 1e-9, PLOT_PERIOD_S)
    for w in ROTORS:
        omega = np.asarray(ts[w], dtype=float)[inside]
        fine = max(fine, float(np.max(np.abs(np.diff(omega) / np.diff(tw)))))
        coarse = np.interp(grid, tw, omega)
        if coarse.size > 1:
            plotted = max(plotted, float(np.max(np.abs(np.diff(coarse)) / PLOT_PERIOD_S)))
    return {"control_rate": fine, "plotted_100hz": plotted}


TRANSIENT_END_S = 3.0  # the take-off transient is over: every axis settled (2.8 s), F_hat converged
ROTOR_RATE_WINDOW_WIDTH_S = 2.0  # Fig. 7's zoom is 2 s wide


def rotor_rate_after_transient(ts: Timeseries, start: float = TRANSIENT_END_S,
                               width: float = ROTOR_RATE_WINDOW_WIDTH_S) -> dict[str, Any]:
    """The rotor-rate claim read in every ``width`` window from ``start`` to the end of the run
    (3-5 s, 5-7 s, ...), not only Fig. 7's 4-6 s: the largest control-rate and 100 Hz
    figures of :func:`rotor_accelerations` over all windows, and where the worst window starts.
    The take-off transient ends at 3 s: the slowest axis settles at 2.8 s and the disturbance
    estimates are judged from 3 s; before that the vehicle climbs 2 m, and its rotors' rates
    belong to the take-off, not to the tracking the paper's claim is about."""
    t = np.asarray(ts.get("t", np.empty(0)), dtype=float)
    end = float(t[-1]) if t.size else start
    worst: dict[str, Any] = {"control_rate": None, "plotted_100hz": None, "worst_window_s": None}
    lo = start
    while lo < end:
        rates = rotor_accelerations(ts, (lo, min(lo + width, end)))
        fine = rates["control_rate"]
        if fine is not None and (worst["control_rate"] is None or fine > worst["control_rate"]):
            worst["control_rate"], worst["worst_window_s"] = fine, lo
        coarse = rates["plotted_100hz"]
        if coarse is not None and (worst["plotted_100hz"] is None
                                   or coarse > worst["plotted_100hz"]):
            worst["plotted_100hz"] = coarse
        lo += width
    return worst


def compute_metrics(
    ts: Timeseries,
    t_steady: float = 20.0,
    t_estimate: float = 3.0,
    heading_band_fraction: float = 0.02,
    t_paper_steady: float = PAPER_STEADY_FROM_S,
) -> dict[str, Any]:
    """Scalar performance metrics of one run as a JSON-able dict (None where undefined).

    Definitions (t is absolute log time, windows are ``t >= t_steady`` / ``t >= t_estimate``):
    - max_abs_error_m[a]: max |e_a| over the whole run, a in x, y, z.
    - steady_state_abs_error_m[a]: max |e_a| for t >= t_steady; and
      steady_state_from_5s_abs_error_m[a] the same for t >= t_paper_steady (5 s: the window the
      paper's zoomed insets show).
    - position_settling_time_s[a]: first time after which |e_a| stays within
      max(0.02 * max|e_a|, 0.05 m) until the end (None if it never does).
    - heading: max / steady-state |psi - psid| in deg, and the settling time into a band of
      heading_band_fraction * |epsi(t0)| (of max |epsi| if |epsi(t0)| < 1e-9 rad).
    - max_rotor_speed_rpm: max of w1..w4 in r/min, plus the per-rotor maxima.
    - rotor_acceleration_max_rad_s2: :func:`rotor_accelerations` over 4 <= t <= 6 s.
    - disturbance_estimate_max_error_N[a]: max |Fd{a}_hat - Fd{a}| for t >= t_estimate.
    - attitude_rate_estimate_max_error_rad_s[ang]: max |edot_{ang}_hat - d(ang - ang_d)/dt|
      for t >= t_estimate, truth derivative from np.gradient.
    """
    t = np.asarray(ts.get("t", np.empty(0)), dtype=float)
    steady, paper_steady, est = t >= t_steady, t >= t_paper_steady, t >= t_estimate
    rotors_rpm = rotor_speeds_rpm(ts)
    finite_rpm = [v for v in rotors_rpm if v is not None]
    return {
        **position_metrics(t, position_errors(ts), steady, paper_steady),
        "heading": heading_metrics(t, heading_error(ts), steady, paper_steady,
                                   heading_band_fraction),
        "max_rotor_speed_rpm": max(finite_rpm) if finite_rpm else None,
        "max_rotor_speed_rpm_per_rotor": rotors_rpm,
        "rotor_acceleration_max_rad_s2": rotor_accelerations(ts),
        "disturbance_estimate_max_error_N": disturbance_estimate_errors(ts, est),
        "attitude_rate_estimate_max_error_rad_s": attitude_rate_estimate_errors(ts, est),
        "estimation_error": estimation_errors(ts),
        "duration_s": float(t[-1] - t[0]) if t.size else None,
        "samples": int(t.size),
        "t_steady_s": float(t_steady),
        "t_paper_steady_s": float(t_paper_steady),
        "t_estimate_s": float(t_estimate),
    }


def position_metrics(t: np.ndarray, perr: dict[str, np.ndarray | None], steady: np.ndarray,
                     paper_steady: np.ndarray) -> dict[str, dict[str, float | None]]:
    """Per axis: max, initial and steady-state |e| (from t_steady and from the paper's 5 s),
    and the settling time into max(2 % of max |e|, 5 cm)."""
    max_err = {a: _max_abs(perr[a]) for a in AXES_XYZ}
    return {
        "max_abs_error_m": max_err,
        "initial_abs_error_m": {a: _first_abs(perr[a]) for a in AXES_XYZ},
        "steady_state_abs_error_m": {a: _max_abs(perr[a], steady) for a in AXES_XYZ},
        "steady_state_from_5s_abs_error_m": {a: _max_abs(perr[a], paper_steady)
                                             for a in AXES_XYZ},
        "position_settling_time_s": {a: _position_settling(t, perr[a], max_err[a])
                                     for a in AXES_XYZ},
    }


def _position_settling(t: np.ndarray, e: np.ndarray | None, peak: float | None) -> float | None:
    """Settling time of one axis into max(POSITION_BAND_FRACTION * peak, the floor)."""
    if e is None or peak is None:
        return None
    return settling_time(t, e, max(POSITION_BAND_FRACTION * peak, POSITION_BAND_FLOOR_M))


def heading_metrics(t: np.ndarray, epsi: np.ndarray | None, steady: np.ndarray,
                    paper_steady: np.ndarray, band_fraction: float) -> dict[str, float | None]:
    """Max and steady-state |psi - psid| in deg and the settling time into ``band_fraction`` of
    the initial error (of the max when the run starts on its heading); None without one."""
    if epsi is None or not epsi.size:
        return dict.fromkeys(("max_abs_error_deg", "steady_state_abs_error_deg",
                              "steady_state_from_5s_abs_error_deg", "settling_time_s",
                              "band_deg"))
    epsi_deg = np.degrees(epsi)
    hmax = _max_abs(epsi_deg)
    ref = abs(float(epsi[0])) if math.isfinite(float(epsi[0])) else 0.0
    ref_deg = math.degrees(ref) if ref >= ZERO_HEADING_RAD else (hmax or 0.0)
    band_deg = band_fraction * ref_deg
    return {
        "max_abs_error_deg": hmax,
        "steady_state_abs_error_deg": _max_abs(epsi_deg, steady),
        "steady_state_from_5s_abs_error_deg": _max_abs(epsi_deg, paper_steady),
        "settling_time_s": settling_time(t, epsi_deg, band_deg),
        "band_deg": band_deg,
    }


def rotor_speeds_rpm(ts: Timeseries) -> list[float | None]:
    """The largest speed of each rotor w1..w4 in r/min (None for a rotor not logged)."""
    per_rotor = [_max_abs(ts.get(w)) for w in ROTORS]
    return [None if v is None else v * RAD_S_TO_RPM for v in per_rotor]


def disturbance_estimate_errors(ts: Timeseries, window: np.ndarray) -> dict[str, float | None]:
    """Per axis, max |Fd_hat - Fd| [N] over ``window``: the position observers' estimate
    (Eq. 11-13) against the external force the plant applies."""
    out: dict[str, float | None] = {}
    for a in AXES_XYZ:
        hat, true = ts.get(f"Fd{a}_hat"), ts.get(f"Fd{a}")
        out[a] = None if hat is None or true is None else _max_abs(hat - true, window)
    return out


def attitude_rate_estimate_errors(ts: Timeseries, window: np.ndarray
                                  ) -> dict[str, float | None]:
    """Per angle, max |edot_hat - d(angle - reference)/dt| [rad/s] over ``window``: the
    attitude observers' estimate (Eq. 17-19) against :func:`attitude_error_rates`."""
    rates = attitude_error_rates(ts)
    out: dict[str, float | None] = {}
    for ang in ANGLES:
        hat = ts.get(f"edot_{ang}_hat")
        out[ang] = None if hat is None or ang not in rates else _max_abs(hat - rates[ang], window)
    return out


def _metric_columns() -> frozenset[str]:
    """Every log column :func:`compute_metrics` reads (a flight kept in memory for its metrics
    keeps only these; tests/sim/test_sweep_memory.py holds the list complete)."""
    names = {"t", "epsi", "ekf_healthy", *ROTORS}
    for axis in AXES_XYZ:
        names |= {axis, f"{axis}d", f"e{axis}", f"Fd{axis}", f"Fd{axis}_hat"}
    for angle in ANGLES:
        names |= {angle, f"{angle}d", f"edot_{angle}_hat"}
    for _, estimated, _ in ESTIMATE_GROUPS:
        names |= {n for name in estimated for n in (name, f"{name}_hat")}
    return frozenset(names)


METRIC_COLUMNS = _metric_columns()


def jsonable(obj: Any) -> Any:
    """Recursively convert numpy scalars/arrays to plain Python, NaN/inf to None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return _finite_or_none(obj)
    return obj


# --------------------------------------------------------------------------- the rest of Sec. 4.2
# Measures of the paper's remaining statements about one flight (tests/flight/
# test_paper_experiment.py holds them to stated bounds). They are not in compute_metrics: the
# committed sweep rows hold exactly what it computes.


# Fig. 6a, read off the paper: the lift swings between about 8 and 16 N with the disturbance's
# period (2 pi / 0.3 pi = 6.67 s), a smooth curve. A sinusoid of that swing and period changes
# by at most 4 N * 0.3 pi = 3.8 N/s, and its total variation per second is 2 / 6.67 s of its
# swing. The bounds: twice the first (7.5 N/s), 1.25 times the second (0.375 per second).
FIG6_LIFT_SWING_N, DISTURBANCE_PERIOD_S = 8.0, 2.0 / 0.3
LIFT_MAX_RATE_N_S = 2.0 * (FIG6_LIFT_SWING_N / 2.0) * 2.0 * math.pi / DISTURBANCE_PERIOD_S
SMOOTH_VARIATION_PER_S = 1.25 * 2.0 / DISTURBANCE_PERIOD_S


def variation_per_swing(t: np.ndarray, y: np.ndarray, t_from: float) -> float:
    """:func:`smoothness`'s total variation per second divided by the curve's swing (max -
    min) from ``t_from``: a sinusoid of period T gives 2 / T whatever its amplitude, a
    chattering curve many times that."""
    return smoothness(t, y, t_from)["variation_rate"] / float(np.ptp(y[t >= t_from]))


def convergence_time(t: np.ndarray, err: np.ndarray, tol: float) -> float | None:
    """The time after which |err| stays within ``tol`` for the rest of the run (the first
    sample, if it always does; None if it is outside at the end). The paper's "estimated with
    high precision after a short interval (less than 3 s)" (Fig. 8) read with a stated ``tol``."""
    outside = np.nonzero(~(np.abs(err) <= tol))[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == t.size - 1:
        return None
    return float(t[outside[-1] + 1])


def smoothness(t: np.ndarray, y: np.ndarray, t_from: float) -> dict[str, float]:
    """How smooth a control curve is from ``t_from`` on: its largest rate of change between
    samples ``max_rate`` [unit/s] and its total variation per second ``variation_rate``
    [unit/s] (sum of |dy| over the window's duration: a chattering curve's is many times a
    smooth curve's of the same swing)."""
    m = t >= t_from
    tt, yy = t[m], y[m]
    dy = np.abs(np.diff(yy))
    return {"max_rate": float(np.max(dy / np.diff(tt))),
            "variation_rate": float(dy.sum() / (tt[-1] - tt[0]))}


def similarity(t: np.ndarray, a: np.ndarray, b: np.ndarray, window_s: float = 1.0
               ) -> dict[str, float]:
    """How alike two flights' curves of one control action are (Fig. 6's "similar control
    response curves"): the correlation of their ``window_s`` moving means (the switching
    chatter of Eq. 23 differs from flight to flight; its mean is the action), and the RMS
    difference of the raw curves relative to the RMS of ``a``."""
    n = max(1, int(round(window_s / float(np.median(np.diff(t))))))
    kernel = np.ones(n) / n
    am, bm = np.convolve(a, kernel, "valid"), np.convolve(b, kernel, "valid")
    return {"mean_correlation": float(np.corrcoef(am, bm)[0, 1]),
            "rms_difference": float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(a ** 2)))}
