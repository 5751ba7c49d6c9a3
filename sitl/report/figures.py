"""Figs. 3-9 of Zhao et al. (2020) redrawn with every run on the same axes (:func:`figures`,
:func:`plot_runs`), and the estimation error. The one module of the report that loads
matplotlib (its Agg backend: files, no window)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from sitl.report.metrics import (  # noqa: E402
    ESTIMATE_GROUPS,
    PAPER_STEADY_FROM_S,
    ROTOR_RATE_WINDOW_S,
    attitude_error_rates,
    estimate_errors,
    heading_error,
    position_errors,
)
from sitl.report.observers import RunInfo, lumped_disturbance, run_info  # noqa: E402
from sitl.report.timeseries import ANGLES, AXES_XYZ, ROTORS, Timeseries, column  # noqa: E402
from sitl_common.frames import RAD_S_TO_RPM  # noqa: E402

DPI = 110
PLOT_MAX_POINTS = 60_000  # per curve; a longer run is drawn with every k-th sample
FIG9_ZOOMS_S = ((0.0, 5.0), (0.0, 2.0))  # the paper's Fig. 9 zooms on the observers' start


def _zoom_mask(t: np.ndarray, t_zoom: float) -> np.ndarray:
    """Samples with t >= t_zoom, or the last quarter of the run if that window is too short."""
    mask = t >= t_zoom
    if mask.sum() < 2 and t.size >= 2:
        mask = t >= t[0] + 0.75 * (t[-1] - t[0])
    return mask


def _window_mask(t: np.ndarray, window: tuple[float, float]) -> np.ndarray:
    """Samples inside a fixed window [lo, hi] of log time (a zoom panel's span)."""
    return (t >= window[0]) & (t <= window[1])


def _zoom_axis(ax: Axes, zoomed: Sequence[np.ndarray] = ()) -> None:
    """Plain scientific y ticks without an offset, and a visible span for flat signals.

    With ``zoomed`` (each run's zoomed samples), the y range fits the most accurate run, so a
    millimetre steady state is not flattened by a baseline that is metres off (which then runs
    off the panel, as the paper's zoomed insets do).
    """
    ax.ticklabel_format(axis="y", style="sci", scilimits=(-2, 3), useOffset=False)
    finite = [z[np.isfinite(z)] for z in zoomed if np.isfinite(z).any()]
    if len(finite) > 1:
        best = min(finite, key=lambda z: float(np.max(np.abs(z))))
        lo, hi = float(best.min()), float(best.max())
        pad = 0.15 * max(hi - lo, 1e-12)
        ax.set_ylim(lo - pad, hi + pad)
    lo, hi = ax.get_ylim()
    mag = max(abs(lo), abs(hi))
    if mag > 0 and hi - lo < 1e-3 * mag:
        ax.set_ylim(lo - 0.05 * mag, hi + 0.05 * mag)


def _zoom_span(ax: Axes, times: Sequence[np.ndarray]) -> None:
    """The x range of a steady-state zoom: from its first zoomed sample to the last of any run
    (t_zoom to the end; the last quarter of a run too short for t_zoom)."""
    spans = [(float(z[0]), float(z[-1])) for z in times if z.size > 1]
    if spans:
        ax.set_xlim(min(s[0] for s in spans), max(s[1] for s in spans))


def _heading_deg(psi: np.ndarray, psid: np.ndarray | None) -> np.ndarray:
    """Unwrapped heading in deg, shifted by whole turns to start on the reference's branch."""
    u = np.unwrap(psi)
    if psid is not None and np.isfinite(psid[0]) and np.isfinite(u[0]):
        u = u + 2.0 * math.pi * round((np.unwrap(psid)[0] - u[0]) / (2.0 * math.pi))
    degrees: np.ndarray = np.degrees(u)
    return degrees


def _dress(fig: Figure, axes: Sequence[Axes], title: str) -> Figure:
    """Add a grid, legends where curves exist and a suptitle."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(title)
    return fig


def _dress_shared(fig: Figure, axes: Sequence[Axes], title: str) -> Figure:
    """A grid on every panel and one legend for the figure, below it (the panels share their
    runs; long notes such as "crashed at ..." do not squeeze a panel). The figure must use
    the constrained layout."""
    for ax in axes:
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels() if axes else ([], [])
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 3),
                   fontsize=8)
    fig.suptitle(title)
    return fig


def _thinned(ts: Timeseries) -> Timeseries:
    """Every k-th sample, at most PLOT_MAX_POINTS per curve: a figure has a few thousand pixels
    across, and a long run drawn whole costs gigabytes. Metrics use every sample."""
    n = len(ts.get("t", ()))
    if n <= PLOT_MAX_POINTS:
        return ts
    k = -(-n // PLOT_MAX_POINTS)
    return {name: col[::k] for name, col in ts.items()}


def _first_with(runs: dict[str, Timeseries], *names: str) -> Timeseries | None:
    """First run that logs all the given columns (used to draw the shared reference)."""
    for ts in runs.values():
        if all(column(ts, n) is not None for n in names):
            return ts
    return None


def ended_early(runs: Mapping[str, Timeseries], info: Mapping[str, RunInfo]
                ) -> dict[str, str]:
    """The runs that crashed (their metrics say when) or whose log ends before the longest
    one's, each with a note for its legend: "crashed at t = 1.423 s, log ends at 1.999 s"."""
    ends = {lb: float(ts["t"][-1]) for lb, ts in runs.items() if len(ts.get("t", ())) > 1}
    longest = max(ends.values(), default=0.0)
    out = {}
    for lb, end in ends.items():
        crashed = None if (i := info.get(lb)) is None else i.crashed_at_s
        if crashed is not None:
            out[lb] = f"crashed at t = {crashed:.3f} s, log ends at {end:.3f} s"
        elif end < longest - 1e-6 * max(longest, 1.0) - 1e-9:
            out[lb] = f"ended at t = {end:.3f} s"
    return out


def _scale_to(ax: Axes, curves: Sequence[np.ndarray]) -> None:
    """The y range of the given curves (the runs that flew to the end), padded: a run that
    crashed and spun up its rotors does not set the scale alone (its curve runs off)."""
    finite = [c[np.isfinite(c)] for c in curves]
    finite = [c for c in finite if c.size]
    if not finite:
        return
    lo, hi = min(float(c.min()) for c in finite), max(float(c.max()) for c in finite)
    pad = 0.08 * max(hi - lo, 1e-9 * max(abs(lo), abs(hi), 1.0))
    ax.set_ylim(lo - pad, hi + pad)


def _labelled(lb: str, ended: Mapping[str, str]) -> str:
    return f"{lb} ({ended[lb]}; the scale is the other runs')" if lb in ended else lb


def plot_runs(runs: dict[str, Timeseries], out_dir: Path, t_zoom: float = PAPER_STEADY_FROM_S,
              info: Mapping[str, RunInfo] | None = None) -> list[Path]:
    """Draw the paper's Figs. 3-9 (and the estimation error, if any run logs an estimate) with
    all runs overlaid into ``out_dir``; returns the PNG paths written. See :func:`figures`."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures(runs, t_zoom, info).items():
        path = out_dir / name
        fig.savefig(path, dpi=DPI)
        plt.close(fig)
        paths.append(path)
    return paths


def figures(runs: dict[str, Timeseries], t_zoom: float = PAPER_STEADY_FROM_S,
            info: Mapping[str, RunInfo] | None = None) -> dict[str, Figure]:
    """The paper's Figs. 3-9 with all runs overlaid, by file name (the caller saves and closes
    them), drawn as the paper draws them:

    * Figs. 4 and 5: the zoomed panels start at ``t_zoom`` (the paper's 5 s), their y range
      fitted to the most accurate run;
    * Figs. 6 and 7: a run that ended early (crashed, :func:`ended_early`) is named so in the
      legend and does not set the y scale (the runs that flew to the end do);
    * Fig. 7: the rotor speeds, with the paper's 4 to 6 s zoom below each;
    * Fig. 8: for each run whose controller uses the observers (``info``, see
      :class:`RunInfo`; by default a label that is a controller's name), the external F_d,
      the lumped disturbance Eq. 11 really estimates (:func:`lumped_disturbance`, with the
      run's model) and the estimate;
    * Fig. 9: the attitude-error rate estimates of those runs against the truth, whole and in
      the paper's 0 to 5 s and 0 to 2 s zooms. The paper's caption says "attitude angular
      rates"; what its observers (Eq. 17-19) estimate is z2 = d(e)/dt of the attitude error
      (e_phi = phi - phi_d, ...), the body rates p, q, r being measured: the figure says so.

    Missing or all-NaN columns skip their curve; the estimates of a run whose controller does
    not use them (traditional, pid) are never drawn."""
    info = {lb: (info or {}).get(lb) or run_info(lb) for lb in runs}
    observed = [lb for lb in runs if info[lb].uses_observers]
    lumped = {lb: lumped_disturbance(runs[lb], model, info[lb].observer_input)
              for lb in observed if (model := info[lb].model) is not None}
    lumped = {lb: _thinned({"t": runs[lb]["t"], **f})
              for lb, f in lumped.items() if f}  # from every sample, then thinned
    runs = {label: _thinned(ts) for label, ts in runs.items()}
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    color = {lb: cycle[i % len(cycle)] for i, lb in enumerate(runs)}
    names = " vs ".join(runs)
    ended = ended_early(runs, info)
    out = {
        "fig3_trajectory.png": _fig3(runs, color, names),
        "fig4_tracking_error.png": _fig4(runs, color, names, t_zoom),
        "fig5_heading.png": _fig5(runs, color, names, t_zoom),
        "fig6_virtual_control.png": _fig6(runs, color, names, ended),
        "fig7_rotor_speeds.png": _fig7(runs, color, names, ended),
        "fig8_disturbance_estimates.png": _fig8(runs, color, observed, lumped),
        "fig9_attitude_rate_estimates.png": _fig9(runs, color, observed),
    }
    estimated = {lb: estimate_errors(ts) for lb, ts in runs.items()}
    if any(estimated.values()):
        out["estimation_error.png"] = _plot_estimation(runs, estimated, color, names)
    return out


REF_KW: dict[str, Any] = {"color": "k", "ls": "--", "lw": 1.2, "label": "reference"}


def _fig3(runs: dict[str, Timeseries], color: dict[str, str], names: str) -> Figure:
    """Fig. 3: 3-D trajectory and x, y, z against time."""
    fig = plt.figure(figsize=(12, 9))
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    ref = _first_with(runs, "xd", "yd", "zd")
    if ref is not None:
        ax3.plot(ref["xd"], ref["yd"], ref["zd"], **REF_KW)
    for lb, ts in runs.items():
        if all(column(ts, a) is not None for a in AXES_XYZ):
            ax3.plot(ts["x"], ts["y"], ts["z"], color=color[lb], lw=1.0, label=lb)
    ax3.set_xlabel("x (north) [m]")
    ax3.set_ylabel("y (west) [m]")
    ax3.set_zlabel("z (up) [m]")
    if ax3.get_legend_handles_labels()[0]:
        ax3.legend(fontsize=8)
    panels = [fig.add_subplot(2, 2, i + 2) for i in range(3)]
    for ax, a in zip(panels, AXES_XYZ, strict=True):
        ref = _first_with(runs, "t", f"{a}d")
        if ref is not None:
            ax.plot(ref["t"], ref[f"{a}d"], **REF_KW)
        for lb, ts in runs.items():
            y = column(ts, a)
            if y is not None:
                ax.plot(ts["t"], y, color=color[lb], lw=1.0, label=lb)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{a} [m]")
    return _dress(fig, panels, f"Fig. 3 trajectory tracking: {names}")


def _fig4(runs: dict[str, Timeseries], color: dict[str, str], names: str,
          t_zoom: float) -> Figure:
    """Fig. 4: tracking errors, whole run (top) and the zoom from t_zoom (bottom)."""
    fig, axs = plt.subplots(2, 3, figsize=(14, 7))
    for j, a in enumerate(AXES_XYZ):
        zoomed, times = [], []
        for lb, ts in runs.items():
            e = position_errors(ts)[a]
            if e is None or not np.isfinite(e).any():
                continue
            t = ts["t"]
            z = _zoom_mask(t, t_zoom)
            axs[0, j].plot(t, e, color=color[lb], lw=1.0, label=lb)
            axs[1, j].plot(t[z], e[z], color=color[lb], lw=1.0, label=lb)
            zoomed.append(e[z])
            times.append(t[z])
        axs[0, j].set_ylabel(f"e{a} [m]")
        axs[1, j].set_ylabel(f"e{a} [m] (zoom)")
        axs[1, j].set_xlabel("time [s]")
        _zoom_axis(axs[1, j], zoomed)
        _zoom_span(axs[1, j], times)
    return _dress(fig, list(axs.flat), f"Fig. 4 position tracking error: {names}")


def _fig5(runs: dict[str, Timeseries], color: dict[str, str], names: str,
          t_zoom: float) -> Figure:
    """Fig. 5: heading against its reference (deg), the heading error and its zoom."""
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.5), layout="constrained")
    ref = _first_with(runs, "t", "psid")
    if ref is not None:
        axs[0].plot(ref["t"], np.degrees(np.unwrap(ref["psid"])), **REF_KW)
    zoomed, times = [], []
    for lb, ts in runs.items():
        psi = column(ts, "psi")
        if psi is not None:
            own_ref = column(ts, "psid")
            psid = own_ref if own_ref is not None else (None if ref is None else ref["psid"])
            axs[0].plot(ts["t"], _heading_deg(psi, psid), color=color[lb], lw=1.0, label=lb)
        ep = heading_error(ts)
        if ep is not None and np.isfinite(ep).any():
            t = ts["t"]
            z = _zoom_mask(t, t_zoom)
            axs[1].plot(t, np.degrees(ep), color=color[lb], lw=1.0, label=lb)
            axs[2].plot(t[z], np.degrees(ep[z]), color=color[lb], lw=1.0, label=lb)
            zoomed.append(np.degrees(ep[z]))
            times.append(t[z])
    axs[0].set_ylabel("psi [deg]")
    axs[1].set_ylabel("psi - psid [deg]")
    axs[2].set_ylabel("psi - psid [deg] (zoom)")
    _zoom_axis(axs[2], zoomed)
    _zoom_span(axs[2], times)
    for ax in axs:
        ax.set_xlabel("time [s]")
    return _dress(fig, list(axs), f"Fig. 5 heading tracking: {names}")


def _fig6(runs: dict[str, Timeseries], color: dict[str, str], names: str,
          ended: Mapping[str, str]) -> Figure:
    """Fig. 6: the virtual control the rotors really produce (plant columns); the y scale is
    the runs' that flew to the end."""
    fig, axs = plt.subplots(2, 2, figsize=(12, 7.5), layout="constrained")
    for ax, (name, unit) in zip(
        axs.flat, [("U_L", "N"), ("tau_x", "N m"), ("tau_y", "N m"), ("tau_z", "N m")],
        strict=True,
    ):
        kept = []
        for lb, ts in runs.items():
            y = column(ts, name)
            if y is not None:
                ax.plot(ts["t"], y, color=color[lb], lw=0.8, label=_labelled(lb, ended))
                if lb not in ended:
                    kept.append(y)
        if ended and kept:
            _scale_to(ax, kept)
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{name} [{unit}]")
    return _dress_shared(fig, list(axs.flat),
                         f"Fig. 6 virtual control: {names}" + _ended_note(ended))


def _ended_note(ended: Mapping[str, str]) -> str:
    return "".join(f"\n{lb}: {note}; not in the y scale" for lb, note in ended.items())


def _fig7(runs: dict[str, Timeseries], color: dict[str, str], names: str,
          ended: Mapping[str, str]) -> Figure:
    """Fig. 7: rotor speeds in r/min, whole run (top) and the paper's 4 to 6 s zoom (bottom),
    where it reads the rotors' rate of change; the y scale is the runs' that flew to the end."""
    fig, axs = plt.subplots(2, 4, figsize=(18, 7.5), layout="constrained")
    lo, hi = ROTOR_RATE_WINDOW_S
    for i, w in enumerate(ROTORS):
        kept: tuple[list[np.ndarray], list[np.ndarray]] = ([], [])
        for lb, ts in runs.items():
            y = column(ts, w)
            if y is None:
                continue
            t = ts["t"]
            z = _window_mask(t, ROTOR_RATE_WINDOW_S)
            label = _labelled(lb, ended)
            axs[0, i].plot(t, y * RAD_S_TO_RPM, color=color[lb], lw=1.0, label=label)
            axs[1, i].plot(t[z], y[z] * RAD_S_TO_RPM, color=color[lb], lw=0.8, label=label)
            if lb not in ended:
                kept[0].append(y * RAD_S_TO_RPM)
                kept[1].append(y[z] * RAD_S_TO_RPM)
        if ended and kept[0]:
            _scale_to(axs[0, i], kept[0])
            _scale_to(axs[1, i], kept[1])
        axs[0, i].set_ylabel(f"speed of rotor {i + 1} [r/min]")
        axs[1, i].set_ylabel(f"rotor {i + 1} [r/min] ({lo:g} to {hi:g} s)")
        axs[1, i].set_xlim(lo, hi)
        for ax in axs[:, i]:
            ax.set_xlabel("time [s]")
    return _dress_shared(fig, list(axs.flat),
                         f"Fig. 7 rotor speeds: {names}" + _ended_note(ended))


def _who(lb: str, drawn: Sequence[str], what: str) -> str:
    """A curve's legend label, naming the run when more than one run is drawn."""
    return what if len(drawn) <= 1 else f"{lb}: {what}"


def _fig8(runs: dict[str, Timeseries], color: dict[str, str], observed: Sequence[str],
          lumped: dict[str, Timeseries]) -> Figure:
    """Fig. 8: the position observers' disturbance estimates F_hat = m z2 (Eq. 11-13) against
    the lumped disturbance they really estimate and the external force F_d the plant applies,
    for the runs whose controller uses them. Without such a run, the external force alone."""
    fig, axs = plt.subplots(3, 1, figsize=(13, 9), sharex=True, layout="constrained")
    drawn = list(observed) or [lb for lb in runs if column(runs[lb], "Fdx") is not None][:1]
    for ax, a in zip(axs, AXES_XYZ, strict=True):
        for lb in drawn:
            ts = runs[lb]
            true = column(ts, f"Fd{a}")
            if true is not None:
                ax.plot(ts["t"], true, color="k", ls="--", lw=1.2,
                        label=_who(lb, drawn, "external F_d (true)"))
            if lb in lumped:  # a wide pale band under the estimate: what it should follow
                ax.plot(lumped[lb]["t"], lumped[lb][a], color=color[lb], lw=3.0, alpha=0.3,
                        label=_who(lb, drawn, "lumped (what Eq. 11 estimates)"))
            hat = column(ts, f"Fd{a}_hat") if lb in observed else None
            if hat is not None:
                ax.plot(ts["t"], hat, color=color[lb], lw=1.0,
                        label=_who(lb, drawn, "estimate F_hat"))
        ax.set_ylabel(f"disturbance in {a} [N]")
    axs[-1].set_xlabel("time [s]")
    who = ", ".join(observed) if observed else "no run uses the observers"
    _dress(fig, [], f"Fig. 8 lumped disturbance and its estimate: {who}")
    for ax in axs:  # the legends beside the panels, off the curves
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


def _fig9(runs: dict[str, Timeseries], color: dict[str, str], observed: Sequence[str]
          ) -> Figure:
    """Fig. 9: the attitude observers' error-rate estimates (z2 of Eq. 17-19) against the true
    d(e)/dt, whole run and the paper's 0 to 5 s and 0 to 2 s zooms, for the runs whose
    controller uses them (without one: the true rates of every run)."""
    fig, axs = plt.subplots(3, 3, figsize=(16, 9), layout="constrained")
    drawn = list(observed) or list(runs)
    for row, ang in zip(axs, ANGLES, strict=True):
        for lb in drawn:
            ts = runs[lb]
            t = ts["t"]
            true = attitude_error_rates(ts).get(ang)
            hat = column(ts, f"edot_{ang}_hat") if lb in observed else None
            windows = [np.ones(t.size, dtype=bool)] + [_window_mask(t, w) for w in FIG9_ZOOMS_S]
            for ax, m in zip(row, windows, strict=True):
                if true is not None:  # black when one run is drawn, as the paper's "real value"
                    ax.plot(t[m], true[m], color="k" if len(drawn) == 1 else color[lb], ls="--",
                            lw=1.0, label=_who(lb, drawn, "true"))
                if hat is not None:
                    ax.plot(t[m], hat[m], color=color[lb], lw=0.9,
                            label=_who(lb, drawn, "estimate"))
        row[0].set_ylabel(f"d e_{ang}/dt [rad/s]")
        for ax, (lo, hi) in zip(row[1:], FIG9_ZOOMS_S, strict=True):
            ax.set_xlim(lo, hi)
    axs[0, 0].set_title("whole run")
    for ax, (lo, hi) in zip(axs[0, 1:], FIG9_ZOOMS_S, strict=True):
        ax.set_title(f"zoom, {lo:g} to {hi:g} s")
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    who = ", ".join(observed) if observed else "no run uses the observers, true rates only"
    return _dress(fig, list(axs.flat), "Fig. 9 attitude-error rates d(e)/dt and their estimates "
                  f"(z2 of Eq. 17-19): {who}\nthe paper's caption says \"attitude angular rates\""
                  ": its observers estimate these error rates; the body rates p, q, r are "
                  "measured, not estimated")


def _plot_estimation(runs: dict[str, Timeseries], errors: dict[str, dict[str, np.ndarray]],
                     color: dict[str, str], names: str) -> Figure:
    """Estimate minus truth: position, velocity and attitude (rows) per axis (columns)."""
    fig, axs = plt.subplots(3, 3, figsize=(14, 9), sharex=True, layout="constrained")
    for row, (key, columns, scale) in zip(axs, ESTIMATE_GROUPS, strict=True):
        quantity, unit = key.split("_", 1)
        row[0].set_ylabel(f"{quantity} error [{unit.replace('_', '/')}]")
        for ax, name in zip(row, columns, strict=True):
            for lb, ts in runs.items():
                e = errors[lb].get(name)
                if e is not None:
                    ax.plot(ts["t"], e * scale, color=color[lb], lw=0.8, label=lb)
            ax.set_title(f"{name}: estimate - truth", fontsize=9)
            ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3))
    for ax in axs[-1]:
        ax.set_xlabel("time [s]")
    return _dress(fig, list(axs.flat), f"Estimation error: {names}")
