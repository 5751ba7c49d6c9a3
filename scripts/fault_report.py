"""What the composite, the traditional and the PID controller do when a motor or the GPS fails
(issue 20): the paper experiment (missions/scenarios/zhao2020_sec4.toml: the spiral under the
Section 4.1 disturbances) flown in one process on ``typical`` sensors with the EKF, a failure
scheduled at FAULT_T_S s (on the spiral, well after take-off) through the scenario's
``[[autopilot.faults]]`` (:mod:`autopilot.failure_injection`), SEEDS seeds per case (the sensor
noise draws differ; with a motor out the loop is chaotic, so one flight says little).

Prints a Markdown table (per case and controller: the largest position error after the
failure, how many flights crashed and when, the final error of those that did not; median and
range over the seeds) and writes it, with a figure of the position error against time, to
``docs/`` (``--out``). The README's section is this table (``--write README.md``;
tests/unit/test_fault_report.py holds the two equal).

Usage: nice -n 10 .venv/bin/python scripts/fault_report.py [--seeds N] [--out docs]
       [--write README.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from sitl.report.metrics import position_errors
from sitl.report.timeseries import merge_logs
from sitl.simulate import fly_in_process
from sitl_common.outcome import read_outcomes
from sitl_common.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "missions/scenarios/zhao2020_sec4.toml"
CONTROLLERS = ("composite", "traditional", "pid")
SENSORS, ESTIMATOR = "typical", "ekf"
FAULT_T_S = 10.0
SEEDS = 5
CASES: dict[str, list[dict[str, Any]]] = {  # [[autopilot.faults]] of each case
    "no failure": [],
    "motor 1 at 0 %": [{"t": FAULT_T_S, "unit": "motor", "type": "off", "instance": 1}],
    "motor 1 at 50 %": [{"t": FAULT_T_S, "unit": "motor", "type": "wrong", "instance": 1,
                         "value": 0.5}],
    "GPS lost": [{"t": FAULT_T_S, "unit": "gps", "type": "off"}],
}
BEGIN, END = "<!-- fault-report: begin -->", "<!-- fault-report: end -->"
TABLE_FILE, FIGURE_FILE = "fault_report.md", "fault_report.png"


def fly(case: str, controller: str, seed: int) -> dict[str, Any]:
    """One flight: its error norm against time and how it ended."""
    base = load_scenario(SCENARIO)
    scenario: Scenario = dataclasses.replace(
        base, autopilot={**base.autopilot, "faults": CASES[case]})
    with tempfile.TemporaryDirectory(prefix="fault-") as tmp:
        folder = Path(tmp)
        fly_in_process(scenario, folder, controller, estimator=ESTIMATOR, sensors=SENSORS,
                       seed=seed)
        ts = merge_logs(folder / "plant.csv", folder / "autopilot.csv",
                        folder / "timeseries.csv")
        outcome = read_outcomes(folder)
    e = position_errors(ts)
    ex, ey, ez = (np.asarray(e[a], dtype=float) for a in ("x", "y", "z"))
    crash = str(outcome.get("crash") or "")
    return {"t": np.asarray(ts["t"], dtype=float), "error": np.sqrt(ex**2 + ey**2 + ez**2),
            "crashed_at": outcome.get("crashed_at_s"),
            "crash": "flipped" if crash.startswith("flipped") else "hit the ground"}


def summary(flights: list[dict[str, Any]]) -> dict[str, str]:
    """The table's cells for one case and controller, over its seeds: the largest error from
    the failure to the crash (what the plant flew after a crash says nothing of the law), the
    crashes (how: flipped over in the air, or hit the ground too fast or tilted) and the final
    error of the flights that did not crash."""
    peaks = []
    for f in flights:
        end = math.inf if f["crashed_at"] is None else f["crashed_at"]
        window = f["error"][(f["t"] >= FAULT_T_S) & (f["t"] <= end)]
        peaks.append(float(np.max(window)) if window.size else math.nan)
    crashed_flights = [f for f in flights if f["crashed_at"] is not None]
    crashes = sorted(f["crashed_at"] for f in crashed_flights)
    finals = [float(f["error"][-1]) for f in flights if f["crashed_at"] is None]
    crashed = f"{len(crashes)} of {len(flights)}"
    if crashes:
        kinds = sorted({f["crash"] for f in crashed_flights})
        how = ", ".join(f"{sum(f['crash'] == k for f in crashed_flights)} {k}" for k in kinds)
        crashed += (f" ({how}), at {_spread([c - FAULT_T_S for c in crashes], 's')} after "
                    "it")
    return {"peak": _spread(peaks, "m"), "crashed": crashed,
            "final": _spread(finals, "m") if finals else "-"}


def _spread(values: list[float], unit: str) -> str:
    """Median [min, max] of ``values``, or the one value."""
    if len(values) == 1:
        return f"{values[0]:.3g} {unit}"
    return (f"{float(np.median(values)):.3g} [{min(values):.3g}, {max(values):.3g}] {unit}")


def table(results: dict[str, dict[str, list[dict[str, Any]]]], seeds: int) -> str:
    lines = [BEGIN,
             f"Paper experiment (zhao2020_sec4), {SENSORS} sensors, {ESTIMATOR} estimator, "
             f"failure at t = {FAULT_T_S:g} s, {seeds} seeds each (median [min, max]); "
             "`nice -n 10 .venv/bin/python scripts/fault_report.py --write README.md`.",
             "",
             "| failure | controller | max position error from it to a crash | crashed (time "
             "after it) | final error (flights that did not crash) |",
             "|---|---|---|---|---|"]
    for case, by_controller in results.items():
        for controller, flights in by_controller.items():
            s = summary(flights)
            lines.append(f"| {case} | {controller} | {s['peak']} | {s['crashed']} | "
                         f"{s['final']} |")
    lines.append(END)
    return "\n".join(lines)


def figure(results: dict[str, dict[str, list[dict[str, Any]]]], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = list(results)
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 3.6), sharey=True)
    colours = {"composite": "tab:blue", "traditional": "tab:orange", "pid": "tab:green"}
    for ax, case in zip(axes, cases, strict=True):
        for controller, flights in results[case].items():
            for i, f in enumerate(flights):  # up to the crash, marked x
                keep = f["t"] <= (math.inf if f["crashed_at"] is None else f["crashed_at"])
                ax.plot(f["t"][keep], f["error"][keep], color=colours[controller], lw=0.8,
                        alpha=0.7, label=controller if i == 0 else None)
                if f["crashed_at"] is not None and keep.any():
                    ax.plot(f["t"][keep][-1], f["error"][keep][-1], "x",
                            color=colours[controller], ms=6)
        ax.axvline(FAULT_T_S, color="k", ls=":", lw=0.8)
        ax.set_yscale("log")
        ax.set_ylim(1e-3, 1e2)
        ax.set_title(case)
        ax.set_xlabel("t [s]")
    axes[0].set_ylabel("|position error| [m] (x: crashed)")
    axes[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_into(readme: Path, block: str) -> None:
    text = readme.read_text()
    start, end = text.index(BEGIN), text.index(END) + len(END)
    readme.write_text(text[:start] + block + text[end:])


def readme_block(text: str) -> str:
    """The table between the markers of a README or of the committed output."""
    start, end = text.index(BEGIN), text.index(END) + len(END)
    return text[start:end]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=SEEDS)
    p.add_argument("--out", type=Path, default=ROOT / "docs")
    p.add_argument("--write", type=Path, metavar="README", help="put the table into README")
    args = p.parse_args(argv)
    results: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for case in CASES:
        results[case] = {}
        for controller in CONTROLLERS:
            print(f"fault_report: {case}, {controller}", file=sys.stderr, flush=True)
            results[case][controller] = [fly(case, controller, seed)
                                         for seed in range(args.seeds)]
    block = table(results, args.seeds)
    print(block)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / TABLE_FILE).write_text(block + "\n")
    figure(results, args.out / FIGURE_FILE)
    if args.write:
        write_into(args.write, block)
    return 0


if __name__ == "__main__":
    sys.exit(main())
