"""Search a small family of gain sets for one that meets every Section 4 claim with margin.

Each candidate is ``missions/gains/beyond_paper.toml`` with a few gains replaced by their
MAVLink names (``sitl sweep``'s ``parameters``), flown as a sweep variant in the in-process loop
(the sweep's machinery: the same perturbations, seed and draws as
``missions/sweeps/paper_table.toml``). A run's metrics are the sweep's plus the rotor rate
after the take-off transient (:func:`sitl.report.metrics.rotor_rate_after_transient`), which
the sweep rows do not carry.

A claim is met *with margin* when its value is within 90 % of the bound (``value < 0.9
bound``; :func:`margin_met`). Usage::

    nice -n 10 python scripts/gain_family.py search --runs 3 --log /tmp/family.log
    nice -n 10 python scripts/gain_family.py curve        # the trade-off curve, from the cache

Every flown run is cached (one JSON line per run in ``runs/gain_family/results.jsonl``), so
a search killed half-way resumes, and the curve and the docs are generated from the cache.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sitl import claims
from sitl import sweep as sweeps
from sitl.report.metrics import compute_metrics, jsonable, rotor_rate_after_transient
from sitl.report.timeseries import merge_logs
from sitl.simulate import fly_in_process
from sitl_common.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
BASE_GAINS = MISSIONS / "gains" / "beyond_paper.toml"
SCENARIO = MISSIONS / "scenarios" / "zhao2020_sec4.toml"
CACHE = MISSIONS / "sweeps" / "results" / "gain_family" / "results.jsonl"  # committed
SEED = 20201103  # paper_table.toml's: the same draws
PERTURB = {"initial_position_m": sweeps.Distribution("uniform", (-6e-9, 6e-9))}
MARGIN = 0.9  # a claim met with margin: within 90 % of its bound

# The candidates: label -> gains replaced on beyond_paper.toml (MAVLink names).
CANDIDATES: dict[str, dict[str, float]] = {
    "beyond": {},
    "lpo20": {"HSMO_LPO_X": 20.0, "HSMO_LPO_Y": 20.0},
    "kx6": {"CNDI_K1_X": 6.0, "CNDI_K2_X": 5.0},
    "kz4.4": {"CNDI_K1_Z": 4.4, "CNDI_K2_Z": 4.2},
    "slew400": {"CTRL_ROTOR_SLEW": 400.0},
    "sub50": {"HSMO_SUBSTEPS": 50.0},
    "phi0.1": {"NTSM_PHI_R": 0.1, "NTSM_PHI_P": 0.1},
    "k1": {"NTSM_K_R": 1.0, "NTSM_K_P": 1.0},
    "c10": {"NTSM_C_R": 10.0, "NTSM_C_P": 10.0},
    "lao300": {"HSMO_LAO_R": 300.0, "HSMO_LAO_P": 300.0},
    "slew300": {"CTRL_ROTOR_SLEW": 300.0},
    "lpo17": {"HSMO_LPO_X": 17.0, "HSMO_LPO_Y": 17.0},
    "kx5": {"CNDI_K1_X": 5.0, "CNDI_K2_X": 4.5},
    "lao200": {"HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0},
    "lao150": {"HSMO_LAO_R": 150.0, "HSMO_LAO_P": 150.0},
    "lao100": {"HSMO_LAO_R": 100.0, "HSMO_LAO_P": 100.0},
    "lao150_kx6_kz": {"HSMO_LAO_R": 150.0, "HSMO_LAO_P": 150.0, "CNDI_K1_X": 6.0,
                      "CNDI_K2_X": 5.0, "CNDI_K1_Z": 4.2, "CNDI_K2_Z": 4.1},
    "lao100_kx6_kz": {"HSMO_LAO_R": 100.0, "HSMO_LAO_P": 100.0, "CNDI_K1_X": 6.0,
                      "CNDI_K2_X": 5.0, "CNDI_K1_Z": 4.2, "CNDI_K2_Z": 4.1},
    "lao150_lpo20_kz": {"HSMO_LAO_R": 150.0, "HSMO_LAO_P": 150.0, "HSMO_LPO_X": 20.0,
                        "HSMO_LPO_Y": 20.0, "CNDI_K1_Z": 4.2, "CNDI_K2_Z": 4.1},
    "yawphi": {"NTSM_PHI_Y": 0.05},
    "yawk2": {"NTSM_K_Y": 2.0, "NTSM_PHI_Y": 0.05},
    "lao200_phi0.1": {"HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0, "NTSM_PHI_R": 0.1,
                      "NTSM_PHI_P": 0.1},
    "lao200_phi0.1_yawphi": {"HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0, "NTSM_PHI_R": 0.1,
                             "NTSM_PHI_P": 0.1, "NTSM_PHI_Y": 0.05},
    "lpo10": {"HSMO_LPO_X": 10.0, "HSMO_LPO_Y": 10.0},
    "lpo10_kx6": {"HSMO_LPO_X": 10.0, "HSMO_LPO_Y": 10.0, "CNDI_K1_X": 6.0, "CNDI_K2_X": 5.0},
    "phi0.2": {"NTSM_PHI_R": 0.2, "NTSM_PHI_P": 0.2},
    "lao200_phi0.2_yawphi": {"HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0, "NTSM_PHI_R": 0.2,
                             "NTSM_PHI_P": 0.2, "NTSM_PHI_Y": 0.05},
    "c2": {"NTSM_C_R": 2.0, "NTSM_C_P": 2.0},
    "k0.75": {"NTSM_K_R": 0.75, "NTSM_K_P": 0.75},
    "lao250_phi0.1_yawphi": {"HSMO_LAO_R": 250.0, "HSMO_LAO_P": 250.0, "NTSM_PHI_R": 0.1,
                             "NTSM_PHI_P": 0.1, "NTSM_PHI_Y": 0.05},
    "lao200_phi0.1_yawphi_kx6_kz": {"HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0,
                                    "NTSM_PHI_R": 0.1, "NTSM_PHI_P": 0.1, "NTSM_PHI_Y": 0.05,
                                    "CNDI_K1_X": 6.0, "CNDI_K2_X": 5.0, "CNDI_K1_Z": 4.2,
                                    "CNDI_K2_Z": 4.1},
    "applied:beyond": {},
    "applied:lao200_phi0.1_yawphi_kx6_kz": {
        "HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0, "NTSM_PHI_R": 0.1, "NTSM_PHI_P": 0.1,
        "NTSM_PHI_Y": 0.05, "CNDI_K1_X": 6.0, "CNDI_K2_X": 5.0, "CNDI_K1_Z": 4.2,
        "CNDI_K2_Z": 4.1},
    "applied:lpo20": {"HSMO_LPO_X": 20.0, "HSMO_LPO_Y": 20.0},
    "applied:lpo20_lao200_phi0.1_yawphi_kz": {
        "HSMO_LPO_X": 20.0, "HSMO_LPO_Y": 20.0, "HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0,
        "NTSM_PHI_R": 0.1, "NTSM_PHI_P": 0.1, "NTSM_PHI_Y": 0.05, "CNDI_K1_Z": 4.2,
        "CNDI_K2_Z": 4.1},
    "applied:c1": {"NTSM_C_R": 1.0, "NTSM_C_P": 1.0},
    "applied:c0.5_lao200_phi0.1": {"NTSM_C_R": 0.5, "NTSM_C_P": 0.5, "HSMO_LAO_R": 200.0,
                                   "HSMO_LAO_P": 200.0, "NTSM_PHI_R": 0.1, "NTSM_PHI_P": 0.1},
    "applied:kxy9": {"CNDI_K1_X": 9.0, "CNDI_K2_X": 6.0, "CNDI_K1_Y": 9.0, "CNDI_K2_Y": 6.0},
    "applied:c1_kxyz9": {"NTSM_C_R": 1.0, "NTSM_C_P": 1.0, "CNDI_K1_X": 9.0, "CNDI_K2_X": 6.0,
                         "CNDI_K1_Y": 9.0, "CNDI_K2_Y": 6.0, "CNDI_K1_Z": 9.0,
                         "CNDI_K2_Z": 6.0},
}
# The trade-off families: one gain moved on the best candidate's attitude loop
# (l_ao 200 / 200, phi 0.1 / 0.1 / 0.05, k_z 4.2 / 4.1): each family's labels in order.
ATTITUDE = {"HSMO_LAO_R": 200.0, "HSMO_LAO_P": 200.0, "NTSM_PHI_R": 0.1, "NTSM_PHI_P": 0.1,
            "NTSM_PHI_Y": 0.05, "CNDI_K1_Z": 4.2, "CNDI_K2_Z": 4.1}
KX = {"CNDI_K1_X": 6.0, "CNDI_K2_X": 5.0}
FAMILIES: dict[str, dict[str, dict[str, float]]] = {
    "l_po (x, y), k_x = 6 / 5": {
        f"f:lpo{v:g}": ATTITUDE | KX | {"HSMO_LPO_X": v, "HSMO_LPO_Y": v}
        for v in (8.0, 11.0, 14.0, 17.0, 20.0)},
    "k_x1 / k_x2, l_po = 14": {
        f"f:kx{k1:g}/{k2:g}": ATTITUDE | {"CNDI_K1_X": k1, "CNDI_K2_X": k2}
        for k1, k2 in ((4.0, 4.0), (5.0, 4.5), (6.0, 5.0), (8.0, 6.0), (10.0, 7.0))},
}
for _family in FAMILIES.values():
    CANDIDATES |= _family
# the two families' ends combined: a low position-observer gain, stiff x and y
CANDIDATES |= {
    f"lpo{lpo:g}_kxy{k1:g}/{k2:g}": ATTITUDE | {
        "HSMO_LPO_X": lpo, "HSMO_LPO_Y": lpo, "CNDI_K1_X": k1, "CNDI_K2_X": k2,
        "CNDI_K1_Y": k1, "CNDI_K2_Y": k2}
    for lpo, k1, k2 in ((8.0, 10.0, 7.0), (10.0, 8.0, 6.0), (6.0, 10.0, 7.0))}


def margin_met(claim: claims.Claim, metrics: Mapping[str, Any]) -> bool | None:
    """The claim met with 10 % margin: value < 0.9 bound (> bound / 0.9 for an "above"
    claim); None where the claim is not measurable."""
    v = claim.value(metrics)
    if v is None:
        return False if claim.never_means_missed else None
    return v > claim.bound / MARGIN if claim.above else v < MARGIN * claim.bound


def all_claims() -> tuple[claims.Claim, ...]:
    """The composite controller's claims: Section 4.2's and the after-transient rotor rate."""
    return tuple(c for c in (*claims.CLAIMS, *claims.MARGIN_CLAIMS) if c.applies("composite"))


APPLIED = "applied:"  # a label starting so: the observers fed the applied inputs


def applied_gains() -> Path:
    """beyond_paper.toml with ``observer_input = "applied"`` (the observers fed what the rotors
    produce, Eq. 11 and 17 with the applied a_u and tau), written beside the cache."""
    path = ROOT / "runs" / "gain_family" / "beyond_paper_applied.toml"
    text = BASE_GAINS.read_text().replace('observer_input = "commanded"',
                                           'observer_input = "applied"')
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path


def variant(label: str, parameters: Mapping[str, float], **kw: Any) -> sweeps.Variant:
    gains = applied_gains() if label.startswith(APPLIED) else BASE_GAINS
    return sweeps.Variant(label, "composite", gains, tuple(parameters.items()), **kw)


def make_jobs(labels: Sequence[str], runs: Sequence[int]) -> list[sweeps.Job]:
    return [sweeps.Job(f"{label}#{r}", variant(label, CANDIDATES[label]), r, SCENARIO, None,
                       sweeps.draw(PERTURB, SEED, r)) for r in runs for label in labels]


def fly(job: sweeps.Job) -> dict[str, Any]:
    """One job flown as :func:`sitl.sweep.fly_job` flies it, its metrics with the rotor rate
    after the take-off transient added (the time series is needed for it)."""
    started = time.monotonic()
    row: dict[str, Any] = {"key": job.key, "variant": job.variant.label, "run": job.run,
                           "controller": job.variant.controller, "draws": dict(job.draws),
                           "parameters": dict(job.variant.parameters)}
    scenario = sweeps._perturbed_scenario(load_scenario(job.scenario), job)
    v = job.variant
    with tempfile.TemporaryDirectory(prefix="family-") as tmp:
        folder = Path(tmp)
        try:
            fly_in_process(scenario, folder, v.controller, v.gains, job.duration,
                           estimator=v.estimator or "truth", sensors=v.sensors or "ideal",
                           wind=v.wind, adjust=lambda s: sweeps._perturbed_setup(s, job))
            ts = merge_logs(folder / "plant.csv", folder / "autopilot.csv",
                            folder / "timeseries.csv")
            metrics = compute_metrics(ts) | {"rotor_rate_after_transient":
                                             rotor_rate_after_transient(ts)}
            row["metrics"], row["error"] = jsonable(metrics), None
        except (RuntimeError, ValueError, ArithmeticError) as exc:
            row["metrics"], row["error"] = {}, f"{type(exc).__name__}: {exc}"
    row["wall_s"] = round(time.monotonic() - started, 3)
    return row


def cached(path: Path = CACHE) -> dict[str, dict[str, Any]]:
    rows: dict[str, dict[str, Any]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows[row["key"]] = row
    return rows


def fly_all(todo: list[sweeps.Job], workers: int, log: Any) -> None:
    CACHE.parent.mkdir(parents=True, exist_ok=True)
    done = cached()
    todo = [j for j in todo if j.key not in done]
    print(f"{len(todo)} flights to fly", file=log, flush=True)
    with CACHE.open("a") as out, ProcessPoolExecutor(max_workers=workers) as pool:
        for i, row in enumerate(pool.map(fly, todo), start=1):
            out.write(json.dumps(row) + "\n")
            out.flush()
            print(f"{i}/{len(todo)} {row['key']} {row['wall_s']} s {row['error'] or ''}",
                  file=log, flush=True)


def score(label: str, rows: Mapping[str, dict[str, Any]]) -> dict[str, Any]:
    """Per claim of a candidate's runs: the worst value as a fraction of its bound, and the
    share of runs meeting it with margin."""
    mine = [r for r in rows.values() if r["variant"] == label]
    ok = [r for r in mine if not r["error"]]
    out: dict[str, Any] = {"runs": len(mine), "failed": len(mine) - len(ok), "claims": {}}
    for c in all_claims():
        values = [c.value(r["metrics"]) for r in ok]
        met = [margin_met(c, r["metrics"]) for r in ok]
        worst = max((v for v in values if v is not None), default=None)
        out["claims"][c.key] = {"worst_over_bound": None if worst is None else worst / c.bound,
                                "margin_share": sum(m is True for m in met) / max(len(ok), 1)}
    out["all_with_margin"] = sum(all(margin_met(c, r["metrics"]) is not False
                                     for c in all_claims()) for r in ok) / max(len(mine), 1)
    return out


def report(labels: Sequence[str], log: Any) -> None:
    rows = cached()
    keys = ["max_ex", "steady_ez_from5", "max_rotor", "rotor_rate_control",
            "rotor_rate_after_transient"]
    print("candidate | runs | all with margin | " + " | ".join(keys), file=log)
    for label in labels:
        s = score(label, rows)
        cells = [f"{s['claims'][k]['worst_over_bound']:.3f}"
                 if s["claims"][k]["worst_over_bound"] is not None else "-" for k in keys]
        others = [k for k, c in s["claims"].items() if c["margin_share"] < 1.0 and k not in keys]
        print(f"{label} | {s['runs']} | {s['all_with_margin']:.0%} | " + " | ".join(cells)
              + (f" | short: {others}" if others else ""), file=log, flush=True)


def family_points(rows: Mapping[str, dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Each family's candidates in order: its label, the moved gains and the worst value of
    every claim as a fraction of its bound, from the cached runs with the same gains (a
    candidate of two families is flown once)."""
    by_gains: dict[str, list[dict[str, Any]]] = {}
    for r in rows.values():
        if r["variant"].startswith(APPLIED):
            continue
        by_gains.setdefault(json.dumps(r["parameters"], sort_keys=True), []).append(r)
    out: dict[str, list[dict[str, Any]]] = {}
    for family, members in FAMILIES.items():
        out[family] = []
        for label, params in members.items():
            mine = by_gains.get(json.dumps(params, sort_keys=True), [])
            if mine:
                out[family].append({"label": label.removeprefix("f:"), "runs": len(mine)}
                                   | _worst(mine))
    return out


def _worst(rows: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """The worst value of each claim over ``rows`` as a fraction of its bound."""
    out: dict[str, float | None] = {}
    for c in all_claims():
        values = [v for r in rows if not r["error"] and (v := c.value(r["metrics"])) is not None]
        out[c.key] = max(values) / c.bound if values else None
    return out


CURVE_PANELS = (  # (claim on the y axis, its label)
    ("rotor_rate_after_transient", "rotor rate, worst 2 s window from 3 s, / 500 rad/s^2"),
    ("max_rotor", "max rotor speed / 4000 r/min"),
)


def plot_curve(rows: Mapping[str, dict[str, Any]], path: Path) -> Path:
    """The trade-offs: peak |e_x| against the rotor rate after the take-off transient, and
    against the max rotor speed (each as a fraction of the paper's bound), a line per family
    (worst run of each candidate), every other run of the search as a dot (observers fed the
    applied inputs apart: they miss the steady-state claims), the margin set's committed runs
    as stars, the 10 %-margin corner shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def xy(rs: Sequence[dict[str, Any]], key: str) -> tuple[list[float], list[float]]:
        pts = [(w["max_ex"], w[key]) for r in rs if not r["error"] for w in [_worst([r])]]
        good = [(x, y) for x, y in pts if x is not None and y is not None]
        return [x for x, _ in good], [y for _, y in good]

    commanded = [r for r in rows.values() if not r["variant"].startswith(APPLIED)]
    applied = [r for r in rows.values() if r["variant"].startswith(APPLIED)]
    margin_file = MISSIONS / "sweeps" / "results" / "margin" / "results.jsonl"
    margin_rows = committed("margin")[1] if margin_file.exists() else []
    fig, axes = plt.subplots(1, 2, figsize=(14, 5.8))
    for ax, (key, label) in zip(axes, CURVE_PANELS, strict=True):
        ax.fill_between([0, MARGIN], 0, MARGIN, color="tab:green", alpha=0.15,
                        label="both within 10 % of the bound")
        ax.plot(*xy(commanded, key), ".", color="0.55", ms=4, label="a run of a candidate")
        ax.plot(*xy(applied, key), "x", color="0.55", ms=4,
                label="a run, observers fed the applied inputs\n(steady-state claims missed)")
        for (family, points), marker, below in zip(family_points(rows).items(), "os",
                                                   (False, True), strict=False):
            if not points:
                continue
            ax.plot([p["max_ex"] for p in points], [p[key] for p in points], marker + "-",
                    label=f"family {family}\n(worst of its runs)")
            for p in points:
                ax.annotate(p["label"], (p["max_ex"], p[key]), textcoords="offset points",
                            xytext=(4, -11) if below else (-4, 5),
                            ha="left" if below else "right", fontsize=7)
        if margin_rows:
            ax.plot(*xy(margin_rows, key), "*", color="tab:red", ms=7,
                    label=f"margin.toml, its {len(margin_rows)} runs")
        for level, style in ((MARGIN, ":"), (1.0, "--")):
            ax.axvline(level, ls=style, color="k", lw=1)
            ax.axhline(level, ls=style, color="k", lw=1)
        ax.set_xlim(0.75, 1.2)
        ax.set_ylim(*((0.5, 2.4) if key == "rotor_rate_after_transient" else (0.87, 0.95)))
        ax.set_xlabel("max |e_x| / 0.6 m   (dashed: the paper's bound, dotted: 10 % margin)")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[1].axhline(rotor_floor()[0] / claims.BY_KEY["max_rotor"].bound, color="tab:purple",
                    lw=1, label="the floor: the spiral flown exactly")
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("Composite controller, ideal loop: the peak x error against the rotor rate "
                 "after the take-off and against the max rotor speed", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fly_sweep(path: Path, workers: int, log: Any, family: str | None = None
              ) -> list[dict[str, Any]]:
    """A sweep file's runs flown with :func:`fly` (the sweep's metrics plus the rotor rate
    after the transient), resumed from its results folder, with the sweep's outputs
    (results.csv, summary.json, summary.md, the claim plots) written there; ``family``: its
    ``[families.NAME]`` perturbation family instead (into ``<results>/NAME/``; the headline's
    outputs are written again, so its summary shows the family's met shares beside its own)."""
    plan = sweeps.load_sweep(path)
    if family is not None:
        plan = sweeps.with_family(plan, family)
    assert plan.results is not None, f"{path}: [sweep] names no results folder"
    plan.results.mkdir(parents=True, exist_ok=True)
    results = plan.results / "results.jsonl"
    done = sweeps._done(results)
    todo = [j for j in sweeps.jobs(plan) if j.key not in done]
    print(f"{plan.name}: {len(todo)} runs to fly", file=log, flush=True)
    with results.open("a") as out, ProcessPoolExecutor(max_workers=workers) as pool:
        for i, row in enumerate(pool.map(fly, todo), start=1):
            row["claims"] = {} if row["error"] else claims.evaluate(row["metrics"],
                                                                    row["controller"])
            out.write(json.dumps(row, allow_nan=False) + "\n")
            out.flush()
            done[row["key"]] = row
            print(f"{plan.name}: {i}/{len(todo)} {row['key']} {row['wall_s']} s",
                  file=log, flush=True)
    rows = [done[j.key] for j in sweeps.jobs(plan)]
    sweeps.write_outputs(plan, plan.results, rows)
    if plan.headline is not None:  # the headline's summary, with this family beside it
        head = sweeps.load_sweep(path)
        assert head.results is not None
        sweeps.write_outputs(head, head.results, sweeps.committed_rows(head))
    return rows


MARGIN_SWEEPS = ("margin", "margin_doubled", "margin_uncertain")
DOCS_BEGIN, DOCS_END = "<!-- margin: begin -->", "<!-- margin: end -->"
README_BEGIN, README_END = "<!-- margin-headline: begin -->", "<!-- margin-headline: end -->"
CURVE = ROOT / "docs" / "img" / "margin_tradeoff.png"
FAMILY_CLAIMS = ("max_ex", "steady_ez_from5", "max_rotor", "rotor_rate_control",
                 "rotor_rate_after_transient")


def committed(name: str) -> tuple[sweeps.Sweep, list[dict[str, Any]]]:
    plan = sweeps.load_sweep(MISSIONS / "sweeps" / f"{name}.toml")
    return plan, sweeps.committed_rows(plan)


def _share(flags: Sequence[bool | None]) -> str:
    known = [f for f in flags if f is not None]
    return f"{sum(known) / len(known):.0%}" if known else "-"


def _cell(c: claims.Claim, rows: Sequence[dict[str, Any]]) -> str:
    ok = [r for r in rows if not r["error"]]
    d = sweeps.distribution([c.value(r["metrics"]) for r in ok])
    if d["median"] is None:
        return "never, met 0%" if c.never_means_missed and ok else "-"
    spread = (f"{claims.fmt(d['median'], c.scale)} [{claims.fmt(d['p5'], c.scale)}, "
              f"{claims.fmt(d['p95'], c.scale)}]")
    return (f"{spread}, met {_share([c.met(r['metrics']) for r in ok])}, with margin "
            f"{_share([margin_met(c, r['metrics']) for r in ok])}")


def every(rows: Sequence[dict[str, Any]], with_margin: bool,
          judged: Sequence[claims.Claim] | None = None) -> float:
    """The share of runs meeting every claim of ``judged`` (all of them by default; with 10 %
    margin); a failed run meets none."""
    judged = all_claims() if judged is None else judged

    def meets(r: dict[str, Any]) -> bool:
        if r["error"]:
            return False
        return all((margin_met(c, r["metrics"]) if with_margin else c.met(r["metrics"]))
                   is not False for c in judged)
    return sum(meets(r) for r in rows) / max(len(rows), 1)


def claims_table() -> str:
    """Every claim's distribution in each variant of the margin sweeps: median [5th, 95th
    percentile], the share of runs meeting it, and meeting it with 10 % margin."""
    columns: list[tuple[str, list[dict[str, Any]]]] = []
    for name in MARGIN_SWEEPS:
        plan, rows = committed(name)
        columns += [(f"{v.label} ({plan.runs} runs)", [r for r in rows if r["variant"] == v.label])
                    for v in plan.variants]
    lines = ["| claim | bound | with margin | " + " | ".join(t for t, _ in columns) + " |",
             "|---|---|---|" + "---|" * len(columns)]
    for c in all_claims():
        title = c.title.replace("|", "\\|")
        margin = f"{'>' if c.above else '<'} {claims.fmt(MARGIN * c.bound, c.scale)} {c.unit}"
        lines.append(f"| {title} | {c.bound_text} | {margin} | "
                     + " | ".join(_cell(c, rows) for _, rows in columns) + " |")
    for with_margin in (False, True):
        lines.append(f"| every claim at once{', with margin' if with_margin else ''} | | | "
                     + " | ".join(f"{every(rows, with_margin):.0%} of runs"
                                  for _, rows in columns) + " |")
    return "\n".join(lines)


def family_table() -> str:
    """Each family candidate's worst run per claim as a fraction of its bound."""
    points = family_points(cached())
    titles = [claims.BY_KEY[k].title if k in claims.BY_KEY else
              claims.MARGIN_CLAIMS[0].title for k in FAMILY_CLAIMS]
    titles = [t.replace("|", "\\|") for t in titles]
    lines = ["| family | candidate | runs | " + " | ".join(titles) + " |",
             "|---|---|---|" + "---|" * len(FAMILY_CLAIMS)]
    for family, members in points.items():
        for p in members:
            cells = ["-" if p[k] is None else f"{p[k]:.3f}" for k in FAMILY_CLAIMS]
            lines.append(f"| {family} | {p['label']} | {p['runs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def floor_line() -> str:
    """The rotor-speed floor (:func:`rotor_floor`) at the paper's disturbance and doubled."""
    (one, t1), (two, t2) = rotor_floor(1.0), rotor_floor(2.0)
    bound = claims.BY_KEY["max_rotor"].bound
    return (f"Rotor-speed floor (`rotor_floor()`: the spiral flown exactly, the disturbance "
            f"against it): {one:.0f} r/min at t = {t1:.2f} s under the Section 4.1 "
            f"disturbance, {two:.0f} r/min at t = {t2:.2f} s with it doubled (bound "
            f"{bound:.0f}, 10 % margin {MARGIN * bound:.0f}).")


def uncertain_line() -> str:
    """The margin set under model error beside the uncertain-dynamics sweep's composite
    columns (the same draws), judged on the Section 4.2 claims those rows carry."""
    section = [c for c in claims.CLAIMS if c.applies("composite")]
    _, mine = committed("margin_uncertain")
    plan, theirs = committed("uncertain_dynamics")
    cells = [f"margin {every(mine, False, section):.0%}"]
    for v in plan.variants:
        if v.controller == "composite":
            rows = [r for r in theirs if r["variant"] == v.label]
            cells.append(f"{v.label} {every(rows, False, section):.0%}")
    return (f"Under model error, the share of the {plan.runs} runs meeting every Section 4.2 "
            f"claim (`sitl.claims.CLAIMS`, the rows `{plan.name}` carries; same draws): "
            + ", ".join(cells) + ".")


def docs_block() -> str:
    parts = [
        floor_line(),
        "The margin sweeps (median [5th, 95th percentile], the share of runs meeting the claim, "
        "and meeting it with 10 % margin):",
        claims_table(),
        uncertain_line(),
        "The search's families (the worst run of each candidate, as a fraction of the bound; "
        "below 0.9 is within the margin):",
        family_table(),
        "One unperturbed flight each (seed 0): the margin set on the paper's ideal loop and on "
        "the EKF with `typical` sensors in light wind (`missions/wind/dryden_light.toml`), "
        "beside the beyond-the-paper set on the same:",
        sensors_table(),
    ]
    return f"{DOCS_BEGIN}\n" + "\n\n".join(parts) + f"\n{DOCS_END}"


def shortfalls(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The claims missing 10 % margin in more than 5 % of ``rows``: title and worst value."""
    out = []
    ok = [r for r in rows if not r["error"]]
    for c in all_claims():
        flags = [margin_met(c, r["metrics"]) for r in ok]
        known = [f for f in flags if f is not None]
        if known and sum(known) / len(known) < 0.95:
            worst = max(v for r in ok if (v := c.value(r["metrics"])) is not None)
            out.append(f"{c.title} (worst {claims.fmt(worst, c.scale)} {c.unit}, bound "
                       f"{claims.fmt(c.bound, c.scale)}, with margin "
                       f"{claims.fmt(MARGIN * c.bound, c.scale)})")
    return out


def readme_block() -> str:
    section = [c for c in claims.CLAIMS if c.applies("composite")]
    plan, rows = committed("margin")
    _, doubled = committed("margin_doubled")
    _, uncertain = committed("margin_uncertain")
    _, table = committed("paper_table")
    _, their_uncertain = committed("uncertain_dynamics")
    beyond = [r for r in table if r["variant"] == "beyond the paper"]
    beyond_uncertain = [r for r in their_uncertain
                        if r["variant"] == "composite, beyond the paper"]
    peaks = "; ".join(f"{label.removesuffix(', disturbance x2')} " + " / ".join(
        claims.fmt(sweeps.distribution([claims.BY_KEY[k].value(r["metrics"]) for r in doubled
                                        if r["variant"] == label])["median"])
        for k in ("max_ex", "max_ey")) for label in dict.fromkeys(r["variant"] for r in doubled))
    doubled = [r for r in doubled if r["variant"] == "margin, disturbance x2"]
    short = shortfalls(rows)
    with_margin = [c for c in section if every(rows, True, [c]) >= 0.95]
    verdict = ("every claim with 10 % margin" if not short else
               "no gain set tried meets every claim with 10 % margin (the trade-off curve "
               "there); short of it: " + "; ".join(short))
    return (f"{README_BEGIN}\n**The margin search** (`scripts/gain_family.py`, "
            f"[docs/claims.md](docs/claims.md#a-variant-with-margin)): its best set, "
            f"`missions/gains/margin.toml`, meets every Section 4.2 claim in "
            f"{every(rows, False, section):.0%} of {plan.runs} runs (beyond the paper: "
            f"{every(beyond, False, section):.0%}), {len(with_margin)} of {len(section)} of "
            f"them with 10 % margin in 95 % of the runs or more; with the rotor rate judged in "
            f"every 2 s window after the take-off (from 3 s) as well, every claim in "
            f"{every(rows, False):.0%} and every claim with margin in {every(rows, True):.0%}. "
            f"So {verdict}. Under model error every Section 4.2 claim in "
            f"{every(uncertain, False, section):.0%} of {len(uncertain)} runs (beyond the "
            f"paper: {every(beyond_uncertain, False, section):.0%}); with the disturbance "
            f"doubled in {every(doubled, False, section):.0%} of {len(doubled)}: no set can, the "
            f"rotor speed the doubled disturbance needs is above the bound; the peaks |e_x| / "
            f"|e_y| [m] there (medians): {peaks}.\n"
            f"{README_END}")


def write_between(path: Path, begin: str, end: str, block: str) -> None:
    text = path.read_text()
    start, stop = text.index(begin), text.index(end) + len(end)
    path.write_text(text[:start] + block + text[stop:])


SENSORS_FILE = MISSIONS / "sweeps" / "results" / "margin" / "sensors.jsonl"
WIND = MISSIONS / "wind" / "dryden_light.toml"
SENSOR_FLIGHTS = (  # (label, gain file, estimator, sensors, wind)
    ("margin, ideal loop (truth, ideal sensors)", "margin", "truth", "ideal", None),
    ("margin, EKF on typical sensors, light wind", "margin", "ekf", "typical", WIND),
    ("beyond the paper, EKF on typical sensors, light wind", "beyond_paper", "ekf", "typical",
     WIND),
)


def fly_sensors(log: Any) -> None:
    """One unperturbed flight per SENSOR_FLIGHTS row (seed 0), written to SENSORS_FILE."""
    rows = []
    for label, gains, estimator, sensors, wind in SENSOR_FLIGHTS:
        v = sweeps.Variant(label, "composite", MISSIONS / "gains" / f"{gains}.toml",
                           estimator=estimator, sensors=sensors, wind=wind)
        rows.append(fly(sweeps.Job(f"{label}#0", v, 0, SCENARIO, None, {})))
        print(f"sensors: {label} {rows[-1]['wall_s']} s {rows[-1]['error'] or ''}", file=log,
              flush=True)
    SENSORS_FILE.parent.mkdir(parents=True, exist_ok=True)
    SENSORS_FILE.write_text("".join(json.dumps(r, allow_nan=False) + "\n" for r in rows))


def sensors_table() -> str:
    """The SENSOR_FLIGHTS as a table: each claim's value, and whether it is met (with margin)."""
    rows = [json.loads(line) for line in SENSORS_FILE.read_text().splitlines()]
    lines = ["| claim | bound | " + " | ".join(r["variant"] for r in rows) + " |",
             "|---|---|" + "---|" * len(rows)]
    for c in all_claims():
        cells = []
        for r in rows:
            v = None if r["error"] else c.value(r["metrics"])
            if v is None:
                cells.append("never (missed)" if c.never_means_missed and not r["error"]
                             else "-")
                continue
            mark = (" (with margin)" if margin_met(c, r["metrics"])
                    else " (met)" if c.met(r["metrics"]) else " (missed)")
            cells.append(f"{claims.fmt(v, c.scale)}{mark}")
        title = c.title.replace("|", "\\|")
        lines.append(f"| {title} | {c.bound_text} | " + " | ".join(cells) + " |")
    est = []
    for r in rows:
        e = (r["metrics"].get("estimation_error") or {}).get("position_m")
        est.append("- (truth)" if e is None else
                   " / ".join(claims.fmt(e["max"][a]) for a in "xyz"))
    lines.append("| the estimator's position error, max x / y / z [m] | | " + " | ".join(est)
                 + " |")
    return "\n".join(lines)


def rotor_floor(scale: float = 1.0, step: float = 0.01) -> tuple[float, float]:
    """(the largest rotor speed [r/min], when [s]) that flying the spiral exactly needs under
    ``scale`` times the Section 4.1 disturbance: the lift of Eq. 2 with zero tracking error,
    m (p_d'' + g z) + k_t p_d' - F_d, and the torques against tau_d (the vehicle level, its
    own rates neglected), allocated by the controller's mixer (Eq. 25). No transient and no
    controller can fly the spiral below it."""
    import math

    from autopilot.control.mixer import allocate_kernel
    from sitl_common.airframe import load_vehicle
    from sitl_common.frames import RAD_S_TO_RPM

    v = load_vehicle(MISSIONS / "vehicles" / "zhao2020_table1.toml")
    best = (0.0, 0.0)
    for i in range(int(30.0 / step) + 1):
        t = i * step
        sf = scale * (1.0 + math.sin(0.3 * math.pi * t))
        st = scale * (1.0 + math.sin(0.2 * math.pi * t))
        fd = (-4.0 * sf, 2.4 * sf, -2.4 * sf)
        vel = (0.5 * math.cos(0.5 * t), -0.5 * math.sin(0.5 * t), 0.1)
        acc = (-0.25 * math.sin(0.5 * t), -0.25 * math.cos(0.5 * t), 0.0)
        force = [v.mass * acc[k] + v.drag_coefficient * vel[k] - fd[k] for k in range(3)]
        force[2] += v.mass * v.gravity
        lift = math.sqrt(sum(f * f for f in force))
        torque = (v.jx * st, -v.jy * st, 2.0 * v.jz * st)  # -tau_d
        top = max(allocate_kernel(v.mixer, lift, *torque)) * RAD_S_TO_RPM
        if top > best[0]:
            best = (top, t)
    return best


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("command", choices=("search", "report", "sweep", "sensors", "docs"))
    ap.add_argument("files", nargs="*", type=Path, help="sweep files (sweep)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--first-run", type=int, default=0)
    ap.add_argument("--only", nargs="*", help="candidate labels (default: all)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--log", type=Path)
    ap.add_argument("--family", help="sweep: fly the files' [families.NAME] perturbation family")
    args = ap.parse_args(argv)
    labels = args.only or list(CANDIDATES)
    log = args.log.open("a") if args.log else sys.stdout
    if args.command == "search":
        fly_all(make_jobs(labels, range(args.first_run, args.first_run + args.runs)),
                args.workers, log)
    if args.command in ("search", "report"):
        report(labels, log)
    elif args.command == "sweep":
        for path in args.files:
            fly_sweep(path, args.workers, log, args.family)
    elif args.command == "sensors":
        fly_sensors(log)
    elif args.command == "docs":
        plot_curve(cached(), CURVE)
        write_between(ROOT / "docs" / "claims.md", DOCS_BEGIN, DOCS_END, docs_block())
        write_between(ROOT / "README.md", README_BEGIN, README_END, readme_block())
    return 0


if __name__ == "__main__":
    sys.exit(main())
