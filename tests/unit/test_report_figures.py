"""Figs. 3-9 drawn as the paper draws them (zoom windows, which runs show observer outputs) and
the lumped disturbance of Fig. 8, on synthetic flights whose answers are known by construction:
the motion is chosen first and the commanded acceleration made from it through the observer's
own model (Eq. 2, 6, 11), so what Eq. 11 estimates is known exactly."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from autopilot.control.position import attitude_reference, limit_tilt
from sitl.report.figures import figures
from sitl.report.metrics import PAPER_STEADY_FROM_S, ROTOR_RATE_WINDOW_S, compute_metrics
from sitl.report.observers import RunInfo, lumped_disturbance, run_info
from sitl.report.summary import write_report
from sitl.report.timeseries import Timeseries
from sitl_common.airframe import load_vehicle
from tests.paths import VEHICLE

DT = 1e-3
T_END = 8.0
MARK = 1234.5  # every estimate column of a run whose estimates must not be drawn


def _external(t: np.ndarray) -> np.ndarray:
    """The Section 4.1 external force F_d [N], rows x, y, z."""
    s = 1.0 + np.sin(0.3 * math.pi * t)
    return np.array([-4.0 * s, 2.4 * s, -2.4 * s])


def _flight(drag: float = 0.09, lag: float = 0.0, unlimited_extra: float = 0.0,
            estimates: bool = True) -> tuple[Timeseries, RunInfo, np.ndarray]:
    """A flight's merged columns, its RunInfo and the tracking shortfall delta [m/s^2] (rows
    x, y, z): the vehicle flies dv/dt = a_obs - k_t/m v + F_d/m + delta, with delta = ``lag``
    times a fixed signal (0: the attitude loop delivers the commanded a_u exactly).
    ``unlimited_extra`` adds to the logged a_xu what a tilt limit took away (the observer is
    fed the limited a_u, which the attitude reference carries)."""
    model = replace(load_vehicle(VEHICLE), drag_coefficient=drag)
    m, k = model.mass, model.drag_coefficient
    t = np.arange(0.0, T_END + DT / 2, DT)
    v = np.array([np.cos(t), -0.5 * np.sin(0.8 * t), 0.1 + 0.2 * np.cos(2.0 * t)])
    dv = np.array([-np.sin(t), -0.4 * np.cos(0.8 * t), -0.4 * np.sin(2.0 * t)])
    delta = lag * np.array([0.3 * np.sin(3.0 * t), -0.2 + 0.0 * t, 0.1 * np.cos(t)])
    fd = _external(t)
    a_obs = dv + k / m * v - fd / m - delta
    psi = 0.3 * np.sin(0.5 * t)
    ref = [attitude_reference(tuple(a_obs[:, i]), psi[i], m, model.gravity)
           for i in range(t.size)]
    ts: Timeseries = {"t": t, "psi": psi, "psid": psi + 0.01,
                      "phi": np.zeros_like(t), "theta": np.zeros_like(t)}
    for i, a in enumerate("xyz"):
        ts[f"v{a}"], ts[f"Fd{a}"] = v[i], fd[i]
        ts[a], ts[f"{a}d"] = np.cumsum(v[i]) * DT, np.cumsum(v[i]) * DT + 1e-3 * np.sin(t)
        ts[f"a_{a}u"] = a_obs[i] + (unlimited_extra if a == "x" else 0.0)
        ts[f"Fd{a}_hat"] = fd[i] + 0.1 if estimates else np.full(t.size, np.nan)
    ts["phid"], ts["thetad"], ts["U_L_cmd"] = (np.array(c) for c in zip(*ref, strict=True))
    for j, w in enumerate(("w1", "w2", "w3", "w4")):
        ts[w] = 300.0 + 10.0 * np.sin(t + j)
    for ang in ("phi", "theta", "psi"):
        ts[f"edot_{ang}_hat"] = np.full(t.size, 0.01 if estimates else np.nan)
    return ts, RunInfo("composite", model), delta


def _marked(ts: Timeseries) -> Timeseries:
    """The same flight with every observer output set to MARK (a run that logs them unused)."""
    return {k: (np.full_like(v, MARK) if k.endswith("_hat") else v) for k, v in ts.items()}


@pytest.fixture
def drawn() -> Iterator[dict[str, Figure]]:
    """The figures of a composite run, a traditional and a PID run that log estimates they do
    not use, and a composite run (by its RunInfo, under another label) whose are all NaN."""
    comp, info, _ = _flight()
    nan_run, _, _ = _flight(estimates=False)
    runs = {"composite": comp, "traditional": _marked(comp), "pid": _marked(comp),
            "ground test": nan_run}
    figs = figures(runs, info={"composite": info, "ground test": info})
    yield figs
    for fig in figs.values():
        plt.close(fig)


def _ydata(fig: Figure) -> list[np.ndarray]:
    return [np.asarray(line.get_ydata(), dtype=float) for ax in fig.axes for line in ax.lines]


def test_the_lumped_disturbance_is_the_external_force_with_perfect_tracking() -> None:
    for drag in (0.0, 0.09):  # no drag, and the paper's k_t (which the observer models)
        ts, info, _ = _flight(drag=drag)
        assert info.model is not None
        lumped = lumped_disturbance(ts, info.model)
        for a in "xyz":
            err = np.abs(lumped[a] - ts[f"Fd{a}"])[:-1]
            assert err.max() < 2e-3, (drag, a)  # the forward difference's O(dt) only
            assert math.isnan(lumped[a][-1])


def test_the_lumped_disturbance_holds_the_attitude_loops_tracking_error() -> None:
    ts, info, delta = _flight(lag=1.0)
    assert info.model is not None
    lumped = lumped_disturbance(ts, info.model)
    for i, a in enumerate("xyz"):
        expected = ts[f"Fd{a}"] + info.model.mass * delta[i]  # F_d + m (a_flown - a_asked)
        np.testing.assert_allclose(lumped[a][:-1], expected[:-1], atol=2e-3, err_msg=a)
        assert np.abs(lumped[a] - ts[f"Fd{a}"])[:-1].max() > 0.07, a


def test_the_observer_is_fed_the_tilt_limited_acceleration() -> None:
    """The logged a_u is Eq. 21's before the tilt limit (MPC_TILTMAX_AIR); the observer is fed
    the limited one, which the attitude reference (Eq. 7) carries: the lumped disturbance uses
    that, and holds no phantom force where the limit cut the request."""
    model = replace(load_vehicle(VEHICLE), drag_coefficient=0.0)
    m, g = model.mass, model.gravity
    t = np.arange(0.0, 2.0, DT)
    asked = np.array([8.0 * np.sin(t), 2.0 + 0.0 * t, 0.5 * np.cos(t)])  # up to 45 deg of tilt
    fed = np.array([limit_tilt(tuple(asked[:, i]), g, math.radians(30.0))
                    for i in range(t.size)]).T
    assert np.abs(fed - asked).max() > 1.0  # the limit bites
    fd = _external(t)
    v = np.zeros_like(fed)
    v[:, 1:] = np.cumsum((fed + fd / m)[:, :-1] * DT, axis=1)  # the plant, step by step
    ref = [attitude_reference(tuple(fed[:, i]), 0.2, m, g) for i in range(t.size)]
    ts: Timeseries = {"t": t, "psi": np.full(t.size, 0.2), "phi": np.zeros_like(t),
                      "theta": np.zeros_like(t)}
    ts["phid"], ts["thetad"], ts["U_L_cmd"] = (np.array(c) for c in zip(*ref, strict=True))
    for i, a in enumerate("xyz"):
        ts[f"v{a}"], ts[f"a_{a}u"] = v[i], asked[i]
    lumped = lumped_disturbance(ts, model)
    no_reference = {k: c for k, c in ts.items() if k not in ("phid", "thetad", "U_L_cmd")}
    fallback = lumped_disturbance(no_reference, model)  # the logged a_u, before the limit
    for i, a in enumerate("xyz"):
        np.testing.assert_allclose(lumped[a][:-1], fd[i][:-1], atol=1e-6, err_msg=a)
        np.testing.assert_allclose(fallback[a][:-1], (fd[i] + m * (fed[i] - asked[i]))[:-1],
                                   atol=1e-6, err_msg=a)


def test_the_zooms_are_the_papers_windows(drawn: dict[str, Figure]) -> None:
    fig4 = drawn["fig4_tracking_error.png"].axes
    for ax in fig4[3:]:  # bottom row: from 5 s (the paper's insets) to the end
        assert ax.get_xlim() == pytest.approx((PAPER_STEADY_FROM_S, T_END))
    assert drawn["fig5_heading.png"].axes[2].get_xlim() == pytest.approx((5.0, T_END))
    fig7 = drawn["fig7_rotor_speeds.png"].axes
    assert len(fig7) == 8
    for ax in fig7[4:]:
        assert ax.get_xlim() == pytest.approx(ROTOR_RATE_WINDOW_S)
        assert all(np.min(line.get_xdata()) >= 4.0 and np.max(line.get_xdata()) <= 6.0
                   for line in ax.lines)
    fig9 = drawn["fig9_attitude_rate_estimates.png"].axes
    for row in range(3):
        assert fig9[3 * row + 1].get_xlim() == pytest.approx((0.0, 5.0))
        assert fig9[3 * row + 2].get_xlim() == pytest.approx((0.0, 2.0))


def test_the_fig4_zoom_fits_the_most_accurate_run() -> None:
    comp, _, _ = _flight()
    far = {**comp, "x": comp["x"] + 2.0}  # a baseline 2 m off
    figs = figures({"composite": comp, "traditional": far})
    try:
        lo, hi = figs["fig4_tracking_error.png"].axes[3].get_ylim()
    finally:
        for fig in figs.values():
            plt.close(fig)
    ex = (comp["x"] - comp["xd"])[comp["t"] >= 5.0]
    assert lo <= ex.min() and hi >= ex.max() and hi - lo < 2.0 * (ex.max() - ex.min())


def test_no_estimates_of_runs_that_do_not_use_them(drawn: dict[str, Figure]) -> None:
    for name in ("fig8_disturbance_estimates.png", "fig9_attitude_rate_estimates.png"):
        lines = _ydata(drawn[name])
        assert not any(np.any(y == MARK) for y in lines), name  # traditional, pid
        labels = [ln.get_label() for ax in drawn[name].axes for ln in ax.lines]
        assert not any(lb.startswith(("traditional", "pid")) for lb in labels), name
        assert not any(lb.startswith("ground test: estimate") for lb in labels), name
    fig8 = drawn["fig8_disturbance_estimates.png"].axes
    comp, _, _ = _flight()
    for ax, a in zip(fig8, "xyz", strict=True):
        by_label = {ln.get_label(): np.asarray(ln.get_ydata()) for ln in ax.lines}
        np.testing.assert_allclose(by_label["composite: estimate F_hat"], comp[f"Fd{a}_hat"])
        np.testing.assert_allclose(by_label["composite: external F_d (true)"], comp[f"Fd{a}"])
        lumped = by_label["composite: lumped (what Eq. 11 estimates)"]
        assert np.nanmax(np.abs(lumped - comp[f"Fd{a}"])) < 2e-3


def test_fig8_without_an_observer_run_draws_the_external_force_only() -> None:
    comp, _, _ = _flight()
    figs = figures({"traditional": _marked(comp)})
    try:
        axes = figs["fig8_disturbance_estimates.png"].axes
        labels = [[ln.get_label() for ln in ax.lines] for ax in axes]
        title = figs["fig8_disturbance_estimates.png"].get_suptitle()
    finally:
        for fig in figs.values():
            plt.close(fig)
    assert labels == [["external F_d (true)"]] * 3
    assert "no run uses the observers" in title


def test_what_each_run_flew_comes_from_its_metrics() -> None:
    model = load_vehicle(VEHICLE)
    flown = {"controller": "traditional", "observer_input": "applied",
             "model": {"name": model.name, "mass": model.mass, "jx": model.jx, "jy": model.jy,
                       "jz": model.jz, "arm_length": model.arm_length,
                       "lift_coefficient": model.lift_coefficient,
                       "yaw_coefficient": model.yaw_coefficient,
                       "drag_coefficient": model.drag_coefficient,
                       "max_rotor_speed": model.max_rotor_speed}}
    info = run_info("composite", flown)  # the metrics win over the label
    assert (info.controller, info.model, info.observer_input) == ("traditional", model, "applied")
    assert not info.uses_observers
    assert run_info("composite").uses_observers  # a `sitl run` folder's name
    assert run_info("pid").controller == "pid"
    unknown = run_info("my run", {"model": {"mass": 1.0}})
    assert (unknown.controller, unknown.model, unknown.observer_input) == (None, None, "commanded")
    assert not unknown.uses_observers


def test_write_report_zooms_from_5s_and_says_what_each_run_flew(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    seen: dict[str, object] = {}
    monkeypatch.setattr("sitl.report.figures.plot_runs",
                        lambda runs, out, **kw: seen.update(kw) or [])
    comp, _, _ = _flight()
    metrics = {lb: compute_metrics(comp) | {"controller": lb}
               for lb in ("composite", "traditional")}
    write_report(tmp_path, {"composite": comp, "traditional": comp}, metrics)
    assert seen["t_zoom"] == PAPER_STEADY_FROM_S
    info = seen["info"]
    assert isinstance(info, dict)
    assert [i.uses_observers for i in info.values()] == [True, False]


def test_a_crashed_run_is_named_and_does_not_set_the_scale_of_figs_6_and_7() -> None:
    comp, info, _ = _flight()
    n = int(1.5 / DT)
    crashed = {k: v[:n].copy() for k, v in comp.items()}
    for w in ("w1", "w2", "w3", "w4"):
        crashed[w][-100:] = 5000.0  # the rotors spun up as it flipped
    figs = figures({"composite": comp, "traditional": crashed},
                   info={"composite": info, "traditional": RunInfo("traditional", None,
                                                                   crashed_at_s=1.423)})
    try:
        fig7 = figs["fig7_rotor_speeds.png"]
        note = "crashed at t = 1.423 s, log ends at 1.499 s"
        assert note in fig7.get_suptitle()
        assert any(note in t.get_text() for lg in fig7.legends for t in lg.get_texts())
        whole = comp["w1"] * 60.0 / (2.0 * math.pi)
        lo, hi = fig7.axes[0].get_ylim()
        assert lo <= whole.min() and hi >= whole.max() and hi < 5000.0 * 60.0 / (2.0 * math.pi)
        assert "traditional: crashed" in figs["fig6_virtual_control.png"].get_suptitle()
        fig8 = figs["fig8_disturbance_estimates.png"]
        for ax in fig8.axes:  # the legends beside the panels, not on the curves
            assert ax.get_legend().get_bbox_to_anchor().x0 >= ax.get_window_extent().x1 - 1
        assert "body rates p, q, r are measured" in (
            figs["fig9_attitude_rate_estimates.png"].get_suptitle())
    finally:
        for fig in figs.values():
            plt.close(fig)


def test_a_run_that_flew_to_the_end_is_not_noted() -> None:
    comp, info, _ = _flight()
    figs = figures({"composite": comp}, info={"composite": info})
    try:
        assert "crashed" not in figs["fig7_rotor_speeds.png"].get_suptitle()
    finally:
        for fig in figs.values():
            plt.close(fig)


def test_a_claim_plot_draws_never_as_a_labelled_marker() -> None:
    from sitl import claims
    from sitl.sweep import _claim_axis

    fig, ax = plt.subplots()
    try:
        _claim_axis(ax, claims.BY_KEY["heading_settling"], [[0.7, 0.8], []], [0, 5],
                    ["settles", "never settles"])
        assert "never" in [t.get_text() for t in ax.get_yticklabels()]
        crosses = [ln for ln in ax.lines if ln.get_marker() == "x"]
        assert len(crosses) == 1 and len(crosses[0].get_xdata()) == 5
        assert all(1.5 < x < 2.5 for x in crosses[0].get_xdata())  # over the second variant
        assert any(t.get_text() == "never: 5 of 5" for t in ax.texts)
    finally:
        plt.close(fig)
