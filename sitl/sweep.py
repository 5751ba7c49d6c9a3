"""Sweeps: fly N variants of a scenario and report each figure as a distribution.

A figure of a chaotic loop is a distribution, not one run: a sign() in the attitude loop flips
on a difference of 1e-8 and two runs part. ``sitl sweep FILE`` flies every variant of a sweep
file ``runs`` times, each run with its own draw of the perturbations, and reports the median,
the 5th and 95th percentiles, the extremes, and the fraction of runs that meet each claim.

Every run is one flight of the in-process loop (``sitl.simulate.fly_in_memory``), which flies
the two-process pair's numbers bit for bit (``tests/flight/test_in_process.py``), and its
metrics are computed from its logs exactly as ``sitl run`` computes them from the CSVs, to the
same floats; the logs stay in memory (``--keep-logs`` writes them, :func:`write_logs`).

A sweep file (TOML; paths relative to the file)::

    [sweep]
    name = "chaos"
    scenario = "../scenarios/zhao2020_sec4.toml"
    runs = 50                 # draws per variant
    seed = 20201103           # the draws are this seed's, the same for every variant (paired)
    duration_s = 30.0         # optional: the scenario's by default
    estimator = "truth"       # optional: every variant's estimator and sensor profile unless it
    sensors = "ideal"         # names its own (the paper's idealised loop); else sitl run's

    results = "results/chaos"   # optional: the sweep's folder (default runs/sweeps/<name>;
                                # a shipped sweep of an installed package: the default)
    plot_against = ["model.mass"]  # optional: scatter plots of each claim against a draw
    family = "micrometre"     # optional: the name of [perturb]'s perturbation family

    [[variant]]               # what is compared; each is flown `runs` times
    label = "paper gains"
    controller = "composite"                  # or your own: pkg.module:Class, file.py:Class
    gains = "../gains/paper_sec41.toml"
    parameters = { NTSM_K_Y = 5.0 }          # optional: gains set by MAVLink name
    observer_start = "zero"                   # optional: replaces the gain file's
    disturbance = { model = "none" }          # optional: replaces [plant.disturbance]
    estimator = "truth"                       # optional: as sitl run --estimator
    sensors = "typical"                       # optional: as sitl run --sensors
    wind = "../wind/dryden_light.toml"        # optional: as sitl run --wind

    [[comparison]]            # optional: a claim about two variants' flights of one run
    claim = "nominal_recovery"                # a key of sitl.claims.COMPARISONS
    subject = "composite, no disturbance"
    baseline = "traditional, no disturbance"

    [perturb]                 # drawn per run: a number, {uniform = [lo, hi]},
                              # {normal = [mean, sd]} or {choice = [a, b, ...]}
    initial_position_m = { uniform = [-6e-9, 6e-9] }  # added to each axis independently
    initial_euler_deg = { normal = [0.0, 0.01] }      # added to roll, pitch and yaw
    disturbance_scale = { uniform = [0.8, 1.2] }      # zhao2020_sec41 amplitude factor
    disturbance_phase_rad = { uniform = [0.0, 6.283185307] }
    model = { mass = { uniform = [0.8, 1.2] } }       # the controller's model / the plant's:
                                                      # mass, inertia, lift_coefficient,
                                                      # drag_coefficient (factors)
    parameters = { NTSM_K_Y = { uniform = [1.0, 10.0] } }  # single gains, by MAVLink name
    seed = true               # a seed of its own per run (sensor noise and turbulence)

    [families.nanometre]      # optional: other perturbation families (as [perturb]), each the
    initial_position_m = { uniform = [-6e-9, 6e-9] }  # same variants flown with its draws:
                              # sitl sweep FILE --family nanometre, into <results>/nanometre/
    runs = 20                 # optional: the family's own draws per variant (the first 20)

A verdict can depend on the perturbation (a nanometre offset parts a chaotic loop into a few
discrete outcomes, a micrometre one spreads it out), so a sweep can name several families; the
summary of [perturb]'s family shows every flown family's met shares beside its own.

Results: ``results.jsonl`` (one line per finished run, appended as it finishes, so a killed
sweep loses no finished run and resumes where it stopped), ``results.csv`` (the tidy table: one
row per run, its draws and its metrics), ``summary.md`` / ``summary.json`` (the distributions
and the claims) and a box-and-strip plot per claim.
With ``--keep-logs`` (``all``, or ``failed``: the runs with an error or a claim missed),
``logs/<variant>-<run>/`` holds each such run's ``plant.npz``, ``autopilot.npz`` and
``outcome.json``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.build import AutopilotSetup, load_setup
from autopilot.control.gains import OBSERVER_STARTS, Gains
from autopilot.control.registry import parse_controller
from autopilot.estimation.registry import check_estimator
from autopilot.navigation.trajectory import SampledTrajectory
from autopilot.parameters import with_parameter
from sitl import claims
from sitl.report.metrics import METRIC_COLUMNS, compute_metrics, jsonable
from sitl.report.timeseries import join_logs
from sitl.simulate import InMemoryLogs, fly_in_memory
from sitl_common.config import (
    ConfigError,
    check_keys,
    read_table,
    read_text,
    read_toml,
    resolved,
)
from sitl_common.missions import SHIPPED, in_checkout
from sitl_common.scenario import Scenario, load_scenario

MODEL_FACTORS = ("mass", "inertia", "lift_coefficient", "drag_coefficient")
PERTURBATIONS = ("initial_position_m", "initial_euler_deg", "disturbance_scale",
                 "disturbance_phase_rad", "model", "parameters", "seed")
VARIANT_KEYS = ("label", "controller", "gains", "parameters", "observer_start", "disturbance",
                "estimator", "sensors", "wind")
MAX_RUNS = 100_000
MAX_VARIANTS = 100  # a table of more columns is read by nobody (the paper's has 11)


# --------------------------------------------------------------------------- the sweep file


@dataclass(frozen=True)
class Distribution:
    """One perturbation: a constant, or a draw from uniform, normal or choice."""

    kind: str  # "constant", "uniform", "normal", "choice"
    args: tuple[float, ...]

    def draw(self, rng: np.random.Generator) -> float:
        if self.kind == "constant":
            return self.args[0]
        if self.kind == "uniform":
            return float(rng.uniform(self.args[0], self.args[1]))
        if self.kind == "normal":
            return float(rng.normal(self.args[0], self.args[1]))
        return float(self.args[int(rng.integers(len(self.args)))])


@dataclass(frozen=True)
class Variant:
    label: str
    controller: str
    gains: Path | None
    parameters: tuple[tuple[str, float], ...] = ()
    disturbance: Mapping[str, Any] | None = None
    estimator: str | None = None
    sensors: str | None = None
    wind: Path | None = None
    observer_start: str | None = None  # replaces the gain file's (HSMO_OBS_START)


@dataclass(frozen=True)
class ComparisonSpec:
    claim: str  # a key of sitl.claims.COMPARISONS
    subject: str  # variant labels
    baseline: str


@dataclass(frozen=True)
class Sweep:
    path: Path
    name: str
    scenario: Path
    runs: int
    seed: int
    duration: float | None
    variants: tuple[Variant, ...]
    perturb: Mapping[str, Any] = field(default_factory=dict)  # name -> Distribution or dict
    comparisons: tuple[ComparisonSpec, ...] = ()
    results: Path | None = None  # the sweep's folder, if the file names one
    plot_against: tuple[str, ...] = ()
    # an installed package's shipped sweep: its committed results (read-only), the start of a
    # new sweep folder (start_from_committed); None in a checkout, where they are ``results``
    committed: Path | None = None
    family: str = "perturb"  # the name of ``perturb``'s perturbation family
    families: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # the others
    headline: str | None = None  # a family's flight of a sweep: the headline family's name


def _distribution(value: object, where: str) -> Distribution:
    if isinstance(value, bool):
        raise ConfigError(f"{where}: expected a number or a distribution, got {value!r}")
    if isinstance(value, int | float):
        return Distribution("constant", (_finite(value, where),))
    if not isinstance(value, Mapping) or len(value) != 1:
        raise ConfigError(f"{where}: expected a number or one of {{uniform = [lo, hi]}}, "
                          f"{{normal = [mean, sd]}}, {{choice = [...]}}, got {value!r}")
    (kind, args), = value.items()
    if kind not in ("uniform", "normal", "choice") or not isinstance(args, list) or not args:
        raise ConfigError(f"{where}: unknown distribution {value!r}")
    numbers = tuple(_finite(a, f"{where}.{kind}") for a in args)
    if kind in ("uniform", "normal") and len(numbers) != 2:
        raise ConfigError(f"{where}: {kind} takes two numbers, got {args!r}")
    if kind == "uniform" and not numbers[0] <= numbers[1]:
        raise ConfigError(f"{where}: uniform needs lo <= hi, got {args!r}")
    if kind == "normal" and numbers[1] < 0:
        raise ConfigError(f"{where}: normal needs sd >= 0, got {args!r}")
    return Distribution(kind, numbers)


def _finite(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _path(value: object, base: Path, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{where} must be a file name, got {value!r}")
    p = Path(value)
    p = p if p.is_absolute() else resolved(base / p, "a path in the sweep file")
    if not p.is_file():
        raise ConfigError(f"{where}: no such file {p}")
    return p


def _variant(table: object, base: Path, where: str) -> Variant:
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table")
    check_keys(table, VARIANT_KEYS, where)
    label = table.get("label")
    if not isinstance(label, str) or not label:
        raise ConfigError(f"{where} needs a 'label'")
    controller = table.get("controller", "composite")
    if not isinstance(controller, str):
        raise ConfigError(f"{where}.controller must be a name, got {controller!r}")
    controller = parse_controller(controller, f"{where}.controller", base).value
    gains = _path(table["gains"], base, f"{where}.gains") if "gains" in table else None
    params = read_table(table, "parameters", where)
    parameters = tuple((str(k), _finite(v, f"{where}.parameters.{k}"))
                       for k, v in params.items())
    disturbance = table.get("disturbance")
    if disturbance is not None and not isinstance(disturbance, Mapping):
        raise ConfigError(f"{where}.disturbance must be a table")
    names = {}
    for key in ("estimator", "sensors", "observer_start"):
        value = table.get(key)
        if value is not None and (not isinstance(value, str) or not value):
            raise ConfigError(f"{where}.{key} must be a name, got {value!r}")
        names[key] = value
    if names["observer_start"] not in (None, *OBSERVER_STARTS):
        raise ConfigError(f"{where}.observer_start must be one of {', '.join(OBSERVER_STARTS)}, "
                          f"got {names['observer_start']!r}")
    wind = _path(table["wind"], base, f"{where}.wind") if "wind" in table else None
    return Variant(label, controller, gains, parameters, disturbance, names["estimator"],
                   names["sensors"], wind, names["observer_start"])


def _comparisons(raw: object, labels: list[str], where: str) -> tuple[ComparisonSpec, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ConfigError(f"{where}: [[comparison]] must be a list of tables")
    out = []
    for i, table in enumerate(raw):
        w = f"{where}: comparison {i + 1}"
        if not isinstance(table, Mapping) or set(table) != {"claim", "subject", "baseline"}:
            raise ConfigError(f"{w} needs exactly claim, subject and baseline")
        if table["claim"] not in claims.COMPARISONS:
            raise ConfigError(f"{w}: unknown claim {table['claim']!r} (one of: "
                              f"{', '.join(claims.COMPARISONS)})")
        for key in ("subject", "baseline"):
            if table[key] not in labels:
                raise ConfigError(f"{w}: {key} {table[key]!r} is not a variant label")
        out.append(ComparisonSpec(table["claim"], table["subject"], table["baseline"]))
    return tuple(out)


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file. Raises ConfigError naming the file and key."""
    path = resolved(path, "sweep file")
    data = read_toml(path, "sweep file")
    base = path.parent
    head = read_table(data, "sweep", str(path))
    where = f"{path}: [sweep]"
    runs, seed = head.get("runs", 1), head.get("seed", 0)
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise ConfigError(f"{where} runs must be an integer in [1, {MAX_RUNS}], got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where} seed must be a non-negative integer, got {seed!r}")
    duration = head.get("duration_s")
    if duration is not None and not 0 < _finite(duration, f"{where} duration_s") <= 3600:
        raise ConfigError(f"{where} duration_s must be in (0, 3600], got {duration!r}")
    raw_variants = data.get("variant")
    if not isinstance(raw_variants, list) or not raw_variants:
        raise ConfigError(f"{path}: needs at least one [[variant]]")
    if len(raw_variants) > MAX_VARIANTS:  # each is checked by loading its files: keep it bounded
        raise ConfigError(f"{path}: {len(raw_variants)} variants, more than {MAX_VARIANTS}")
    variants = tuple(_variant(v, base, f"{path}: variant {i + 1}")
                     for i, v in enumerate(raw_variants))
    labels = [v.label for v in variants]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"{path}: variant labels must be unique, got {labels}")
    check_keys(data, {"sweep", "variant", "perturb", "comparison", "families"}, str(path))
    check_keys(head, {"name", "scenario", "runs", "seed", "duration_s", "results",
                      "plot_against", "estimator", "sensors", "family"}, where)
    defaults = {key: head[key] for key in ("estimator", "sensors") if key in head}
    for key, value in defaults.items():
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{where} {key} must be a name, got {value!r}")
    variants = tuple(replace(v, **{k: d for k, d in defaults.items() if getattr(v, k) is None})
                     for v in variants)
    variants = tuple(replace(v, estimator=check_estimator(
        v.estimator, f"{path}: variant {i + 1} ({v.label}) estimator", base))
        if v.estimator is not None else v for i, v in enumerate(variants))
    results = head.get("results")
    if results is not None and (not isinstance(results, str) or not results):
        raise ConfigError(f"{where} results must be a folder name, got {results!r}")
    against = head.get("plot_against", [])
    if not isinstance(against, list) or not all(isinstance(a, str) for a in against):
        raise ConfigError(f"{where} plot_against must be a list of draw names")
    perturb = _perturbations(read_table(data, "perturb", str(path)), f"{path}: [perturb]")
    family, families = _families(head, data, str(path))
    folder, committed = _results_folder(path, results)
    return Sweep(path, str(head.get("name", path.stem)),
                 _path(head.get("scenario"), base, f"{where} scenario"), runs, seed,
                 None if duration is None else float(duration), variants, perturb,
                 _comparisons(data.get("comparison"), labels, str(path)),
                 folder, tuple(against), committed, family, families)


def _families(head: Mapping[str, Any], data: Mapping[str, Any], where: str
              ) -> tuple[str, dict[str, dict[str, Any]]]:
    """[sweep] family (the name of [perturb]'s family) and the [families.NAME] tables."""
    family = head.get("family", "perturb")
    if not isinstance(family, str) or not family.isidentifier():
        raise ConfigError(f"{where}: [sweep] family must be a name (letters, digits, _), "
                          f"got {family!r}")
    tables = read_table(data, "families", where)
    families = {}
    for name, table in tables.items():
        w = f"{where}: [families.{name}]"
        if not name.isidentifier() or name == family:
            raise ConfigError(f"{w}: a family needs a name (letters, digits, _) other than "
                              f"[sweep] family {family!r}")
        if not isinstance(table, Mapping):
            raise ConfigError(f"{w} must be a table")
        runs = table.get("runs")
        if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int)
                                 or not 1 <= runs <= MAX_RUNS):
            raise ConfigError(f"{w} runs must be an integer in [1, {MAX_RUNS}], got {runs!r}")
        families[name] = _perturbations({k: v for k, v in table.items() if k != "runs"}, w)
        if runs is not None:
            families[name]["runs"] = runs
    return family, families


def with_family(sweep: Sweep, name: str) -> Sweep:
    """``sweep`` flown under its perturbation family ``name``: the same variants and seed with
    that family's draws, its results in ``<results>/<name>/``. Raises ConfigError naming the
    families it has."""
    if name == sweep.family:
        return sweep
    if name not in sweep.families:
        known = ", ".join([sweep.family, *sweep.families])
        raise ConfigError(f"{sweep.path}: no perturbation family {name!r} (it has: {known})")

    def sub(folder: Path | None) -> Path | None:
        return None if folder is None else folder / name

    perturb = dict(sweep.families[name])
    runs = perturb.pop("runs", sweep.runs)
    return replace(sweep, perturb=perturb, runs=runs, family=name, families={},
                   headline=sweep.family, results=sub(sweep.results),
                   committed=sub(sweep.committed))


def describe(perturb: Mapping[str, Any]) -> str:
    """A family's draws in words, e.g. ``initial_position_m uniform [-1e-06, 1e-06]``."""
    def one(name: str, spec: object) -> str:
        if isinstance(spec, Distribution):
            return f"{name} {spec.kind} [{', '.join(f'{a:g}' for a in spec.args)}]"
        if isinstance(spec, Mapping):
            return ", ".join(one(f"{name}.{k}", v) for k, v in spec.items())
        return f"{name} {spec}"
    return "; ".join(one(k, v) for k, v in perturb.items()) or "none"


def _results_folder(path: Path, results: str | None) -> tuple[Path | None, Path | None]:
    """(results, committed): the sweep file's ``results`` folder, beside the file; for a
    shipped sweep of an installed package (None, that folder): the package's folder is not
    the user's to write into, so the sweep goes to the default folder under the working
    folder, starting from the committed results (a checkout's shipped sweeps keep theirs)."""
    folder = None if results is None else resolved(path.parent / results, "results")
    if folder is not None and path.is_relative_to(SHIPPED.resolve()) and not in_checkout():
        return None, folder
    return folder, None


def start_from_committed(sweep: Sweep, out_dir: Path) -> None:
    """A new sweep folder of an installed package's shipped sweep starts with the committed
    results shipped beside it, so only the runs missing from them are flown (none: the
    README's tables print at once)."""
    committed = None if sweep.committed is None else sweep.committed / "results.jsonl"
    if committed is None or not committed.is_file() or (out_dir / "results.jsonl").exists():
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "results.jsonl").write_bytes(committed.read_bytes())
    print(f"sweep: {out_dir} starts from the committed results shipped in {sweep.committed}",
          file=sys.stderr)


def _perturbations(table: Mapping[str, Any], where: str) -> dict[str, Any]:
    check_keys(table, PERTURBATIONS, where)
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key == "model":
            model = read_table(table, "model", where)
            check_keys(model, MODEL_FACTORS, f"{where}.model")
            out[key] = {k: _distribution(v, f"{where}.model.{k}") for k, v in model.items()}
        elif key == "parameters":
            params = read_table(table, "parameters", where)
            out[key] = {k: _distribution(v, f"{where}.parameters.{k}") for k, v in params.items()}
        elif key == "seed":
            if not isinstance(value, bool):
                raise ConfigError(f"{where}.seed must be true or false, got {value!r}")
            if value:
                out[key] = True
        else:
            out[key] = _distribution(value, f"{where}.{key}")
    return out


# --------------------------------------------------------------------------- the runs


@dataclass(frozen=True)
class Job:
    """One flight of a sweep: a variant and one draw of the perturbations (plain data, so a
    worker process or a cluster worker can take it)."""

    key: str
    variant: Variant
    run: int
    scenario: Path
    duration: float | None
    draws: Mapping[str, float]


def draw(perturb: Mapping[str, Any], seed: int, run: int) -> dict[str, float]:
    """Run ``run``'s draws: the same for every variant (paired comparisons), in a fixed order."""
    rng = np.random.default_rng([seed, run])
    out: dict[str, float] = {}
    for key in PERTURBATIONS:
        spec = perturb.get(key)
        if spec is None:
            continue
        if key in ("initial_position_m", "initial_euler_deg"):
            for axis in ("x", "y", "z") if key == "initial_position_m" else ("roll", "pitch",
                                                                           "yaw"):
                out[f"{key}.{axis}"] = spec.draw(rng)
        elif key == "seed":
            out[key] = float(rng.integers(0, 2**31 - 1))  # exact in a float (and in JSON)
        elif isinstance(spec, Mapping):
            for name, dist in spec.items():
                out[f"{key}.{name}"] = dist.draw(rng)
        else:
            out[key] = spec.draw(rng)
    return out


def jobs(sweep: Sweep) -> list[Job]:
    """Every flight of the sweep, run-major (run 0 of every variant first)."""
    return [Job(f"{v.label}#{r}", v, r, sweep.scenario, sweep.duration,
                draw(sweep.perturb, sweep.seed, r))
            for r in range(sweep.runs) for v in sweep.variants]


def _perturbed_scenario(scenario: Scenario, job: Job) -> Scenario:
    plant = dict(scenario.plant)
    d = job.draws
    initial = dict(plant.get("initial_state", {}))
    for key, axes in (("position", ("x", "y", "z")), ("euler_deg", ("roll", "pitch", "yaw"))):
        draw_key = "initial_position_m" if key == "position" else "initial_euler_deg"
        if f"{draw_key}.{axes[0]}" in d:
            base = [float(c) for c in initial.get(key, [0.0, 0.0, 0.0])]
            initial[key] = [b + d[f"{draw_key}.{a}"] for b, a in zip(base, axes, strict=True)]
    plant["initial_state"] = initial
    disturbance = dict(job.variant.disturbance if job.variant.disturbance is not None
                       else plant.get("disturbance", {}))
    for key in ("scale", "phase_rad"):
        if f"disturbance_{key}" in d:
            disturbance[key] = d[f"disturbance_{key}"]
    plant["disturbance"] = disturbance
    return replace(scenario, plant=plant)


def _perturbed_setup(setup: AutopilotSetup, job: Job) -> AutopilotSetup:
    model, gains = setup.model, setup.gains
    factors = {k.split(".", 1)[1]: v for k, v in job.draws.items() if k.startswith("model.")}
    if factors:
        changes: dict[str, Any] = {
            name: getattr(model, name) * factors[name]
            for name in ("mass", "lift_coefficient", "drag_coefficient") if name in factors}
        if "inertia" in factors:
            changes |= {j: getattr(model, j) * factors["inertia"] for j in ("jx", "jy", "jz")}
        model = replace(model, **changes)
    if job.variant.observer_start is not None and isinstance(gains, Gains):
        gains = replace(gains, observer_start=job.variant.observer_start)
    for name, value in job.variant.parameters:
        gains = with_parameter(gains, name, value)
    for key, value in job.draws.items():
        if key.startswith("parameters."):
            gains = with_parameter(gains, key.split(".", 1)[1], value)
    return replace(setup, model=model, gains=gains)


KEEP_LOGS = ("all", "failed")  # sitl sweep --keep-logs: every run's logs, or a failed run's


@dataclass(frozen=True)
class KeepLogs:
    """Which runs' logs a sweep writes (``which``: one of KEEP_LOGS; "failed": the runs with an
    error or a claim missed) and where: ``folder/<variant>-<run>/{plant,autopilot}.npz``."""

    folder: Path
    which: str = "all"


def fly_job(job: Job, keep_logs: KeepLogs | None = None) -> dict[str, Any]:
    """Fly one job in this process and return its result row (an error is a row too).

    The flight keeps its logs in memory (:func:`sitl.simulate.fly_in_memory`: only the columns
    the metrics read, unless logs are to be kept) and its metrics are computed from them by
    the functions ``sitl run`` computes them with from the CSVs, to the same floats; nothing
    is written unless ``keep_logs`` asks (:func:`write_logs`)."""
    return _fly(job, None, keep_logs)


def fly_batch(batch: list[Job], keep_logs: KeepLogs | None = None) -> list[dict[str, Any]]:
    """Fly the runs of one variant in this process, one after another, and return their rows:
    each :func:`fly_job`'s row, bit for bit (``tests/flight/test_sweep.py``), sharing what no
    draw changes. The scenario file is read once, and the autopilot's setup is loaded once
    (the trajectory file parsed and splined, the gain file read and checked; a plug-in setpoint
    source, which may keep state, is built per run instead): a run's draws
    change the plant's table (:func:`_perturbed_scenario`), which the setup is not loaded
    from, and the autopilot's model and gains (:func:`_perturbed_setup`), which are applied
    to the shared setup per run. Each flight flies its quiet steps in compiled segments
    (:mod:`sitl.segments`), so what a run costs beyond them is mostly this set-up: a batch pays
    it once (``scripts/benchmark.py``'s batch section)."""
    if not batch:
        return []
    first = batch[0]
    if any((j.variant, j.scenario, j.duration) != (first.variant, first.scenario,
                                                   first.duration) for j in batch):
        raise ValueError("a batch is the runs of one variant")
    try:
        scenario = load_scenario(first.scenario)
        v = first.variant
        setup = load_setup(scenario, controller=v.controller, gains=v.gains,
                           estimator=v.estimator, sensors=v.sensors)
    except (ConfigError, RuntimeError, ValueError, ArithmeticError):
        return [fly_job(job, keep_logs) for job in batch]  # each run says the error itself
    if setup.trajectory is not None and type(setup.trajectory) is not SampledTrajectory:
        # a plug-in setpoint source may keep state from run to run: each run builds its own
        return [fly_job(job, keep_logs) for job in batch]
    return [_fly(job, (scenario, setup), keep_logs) for job in batch]


def batches(todo: list[Job], size: int) -> list[list[Job]]:
    """``todo`` as batches of at most ``size`` runs of one variant each (:func:`fly_batch`),
    in the order of each variant's first run."""
    by_variant: dict[str, list[Job]] = {}  # by label: a variant's tables are not hashable
    for job in todo:
        by_variant.setdefault(job.variant.label, []).append(job)
    return [runs[i:i + size] for runs in by_variant.values()
            for i in range(0, len(runs), max(size, 1))]


def batch_size(runs: int, batch: int, workers: int) -> int:
    """``batch``, or fewer runs a batch where ``runs`` would otherwise leave one of ``workers``
    local processes without work (a variant of 10 runs on 2 workers: 2 batches of 5)."""
    return max(1, min(batch, -(-runs // max(workers, 1))))


def _fly(job: Job, shared: tuple[Scenario, AutopilotSetup] | None,
         keep_logs: KeepLogs | None) -> dict[str, Any]:
    """:func:`fly_job`, with the scenario read and the setup loaded already (``shared``, a
    batch's) or here."""
    started = time.monotonic()
    row: dict[str, Any] = {"key": job.key, "variant": job.variant.label, "run": job.run,
                           "controller": job.variant.controller, "draws": dict(job.draws)}
    logs: InMemoryLogs | None = None
    try:
        base, setup = shared if shared is not None else (load_scenario(job.scenario), None)
        scenario = _perturbed_scenario(base, job)
        v = job.variant
        seed = int(job.draws["seed"]) if "seed" in job.draws else None
        logs = fly_in_memory(scenario, v.controller, v.gains, job.duration,
                             estimator=v.estimator, sensors=v.sensors, wind=v.wind, seed=seed,
                             adjust=lambda s: _perturbed_setup(s, job),
                             keep=None if keep_logs else METRIC_COLUMNS, setup=setup)
        metrics = compute_metrics(join_logs(logs.plant, logs.autopilot))
        row["metrics"] = jsonable(metrics)  # the report's JSON form
        row["claims"] = claims.evaluate(row["metrics"], job.variant.controller)
        row["error"] = None
    except (ConfigError, RuntimeError, ValueError, ArithmeticError) as exc:
        row["metrics"], row["claims"], row["error"] = {}, {}, f"{type(exc).__name__}: {exc}"
    if keep_logs is not None and logs is not None and (
            keep_logs.which == "all" or row["error"] or False in row["claims"].values()):
        write_logs(logs, keep_logs.folder / run_folder(job))
    row["wall_s"] = round(time.monotonic() - started, 3)
    return row


def run_folder(job: Job) -> str:
    """A run's log folder name: its variant's label made a file name, a hash of the label (two
    labels alike but for punctuation stay apart) and the run number."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", job.variant.label).strip("_") or "variant"
    digest = hashlib.sha256(job.variant.label.encode()).hexdigest()[:6]
    return f"{slug}-{digest}-{job.run}"


def write_logs(logs: InMemoryLogs, folder: Path) -> None:
    """A flight's logs as ``plant.npz`` and ``autopilot.npz`` (one array per column, the
    values the CSVs would hold; :func:`sitl.report.timeseries.load_log` reads either form)
    and its outcome as ``outcome.json``."""
    folder.mkdir(parents=True, exist_ok=True)
    save: Any = np.savez  # its keywords are the arrays' names (numpy types them as its options)
    for name, columns in (("plant", logs.plant), ("autopilot", logs.autopilot)):
        save(folder / f"{name}.npz", **columns)
    (folder / "outcome.json").write_text(json.dumps(jsonable(logs.outcome)) + "\n")


# --------------------------------------------------------------------------- running a sweep


def _done(results: Path) -> dict[str, dict[str, Any]]:
    """The rows already in ``results`` (a cut-off last line, from a kill, is ignored)."""
    rows: dict[str, dict[str, Any]] = {}
    if not results.exists():
        return rows
    for line in read_text(results, "sweep results").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(row, dict) and "key" in row:
            rows[row["key"]] = row
    return rows


def committed_rows(sweep: Sweep, out_dir: Path | None = None) -> list[dict[str, Any]]:
    """Every run of ``sweep`` as its results folder holds it, in job order, without flying:
    what the README's tables and the claim tests read. Raises ConfigError naming the folder if
    a run is missing (the sweep has not been flown to the end)."""
    folder = out_dir or sweep.results
    if folder is None:
        raise ConfigError(f"{sweep.path}: [sweep] names no results folder")
    done = _done(folder / "results.jsonl")
    missing = [j.key for j in jobs(sweep) if j.key not in done]
    if missing:
        raise ConfigError(f"{folder}: {len(missing)} of {len(jobs(sweep))} runs not flown yet "
                          f"(first: {missing[0]!r}); run: sitl sweep {sweep.path}")
    return [done[j.key] for j in jobs(sweep)]


BATCH_RUNS = 10  # runs of a variant flown as one batch (fly_batch) by default
MAX_BATCH_RUNS = 1000  # the most sitl sweep --batch takes


def _execute(todo: list[Job], workers: int, cluster: str | None,
             keep_logs: KeepLogs | None = None,
             batch: int = BATCH_RUNS) -> Iterator[dict[str, Any]]:
    """The rows of ``todo`` as they finish: in this process, a pool of processes, or Dask; the
    runs of a variant flown in batches of ``batch`` (:func:`fly_batch`; 1: one by one), smaller
    where fewer runs than ``batch`` a local worker are left. A batch's rows come when it is done
    (a killed sweep loses the batches in flight) and batches go variant by variant, so a
    sweep cut short has whole variants left to fly, not whole runs."""
    fly = fly_batch if keep_logs is None else partial(fly_batch, keep_logs=keep_logs)
    work = batches(todo, batch if cluster is not None else batch_size(len(todo), batch, workers))
    if cluster is not None:
        from distributed import Client, as_completed

        with Client(cluster) as client:
            futures = client.map(fly, work, pure=False)
            for future in as_completed(futures):
                yield from future.result()
        return
    if workers <= 1 or len(work) <= 1:
        for rows in map(fly, work):
            yield from rows
        return
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures import as_completed as done_first

    with ProcessPoolExecutor(max_workers=workers) as pool:
        for future in done_first([pool.submit(fly, runs) for runs in work]):
            yield from future.result()


def run_sweep(sweep: Sweep, out_dir: Path, workers: int | None = None,
              cluster: str | None = None, progress: bool = True,
              plots: bool = True, keep_logs: str | None = None,
              batch: int = BATCH_RUNS) -> list[dict[str, Any]]:
    """Fly every job not yet in ``out_dir/results.jsonl`` and return all rows in job order;
    ``keep_logs`` (one of KEEP_LOGS) writes those runs' logs to ``out_dir/logs``; ``batch``:
    runs of a variant flown as one batch (:func:`fly_batch`)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results = out_dir / "results.jsonl"
    done = _done(results)
    all_jobs = jobs(sweep)
    todo = [j for j in all_jobs if j.key not in done]
    workers = workers or os.cpu_count() or 1
    if progress:
        where = cluster or f"{min(workers, max(len(todo), 1))} local process(es)"
        print(f"sweep {sweep.name}: {len(all_jobs)} runs ({len(sweep.variants)} variants x "
              f"{sweep.runs}), {len(done)} already done, {len(todo)} to fly on {where}",
              file=sys.stderr, flush=True)
    started = time.monotonic()
    with results.open("a") as out:
        keep = None if keep_logs is None else KeepLogs(out_dir.resolve() / "logs", keep_logs)
        for i, row in enumerate(_execute(todo, workers, cluster, keep, batch), start=1):
            out.write(json.dumps(row, allow_nan=False) + "\n")
            out.flush()
            done[row["key"]] = row
            if progress:
                left = (time.monotonic() - started) / i * (len(todo) - i)
                flag = f"  ERROR {row['error']}" if row["error"] else ""
                print(f"sweep: {len(done)}/{len(all_jobs)} {row['key']} "
                      f"({row['wall_s']:.1f} s; about {left:.0f} s left){flag}",
                      file=sys.stderr, flush=True)
    rows = [done[j.key] for j in all_jobs]
    if todo or plots:  # committed results read back for a table need no rewrite
        write_outputs(sweep, out_dir, rows, plots)
    return rows


# --------------------------------------------------------------------------- outputs


def flatten(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, float | None]:
    """Nested metrics as dotted names (``max_abs_error_m.x``); lists are indexed."""
    out: dict[str, float | None] = {}
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out |= flatten(value, name + ".")
        elif isinstance(value, list):
            out |= flatten({str(i): v for i, v in enumerate(value)}, name + ".")
        elif isinstance(value, bool):
            out[name] = float(value)
        elif isinstance(value, int | float) or value is None:
            out[name] = None if value is None else float(value)
    return out


def tidy(rows: Iterable[Mapping[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """The results as one table: a row per run, its draws, its claims (judged now, by
    :mod:`sitl.claims`) and its metrics."""
    rows = list(rows)
    flat = [{"variant": r["variant"], "run": r["run"], "controller": r["controller"],
             **{f"draw.{k}": v for k, v in r["draws"].items()},
             **{f"claim.{k}": (None if v is None else float(v))
                for k, v in claims.evaluate(r["metrics"], r["controller"]).items()},
             **flatten(r["metrics"]), "error": r.get("error") or ""} for r in rows]
    columns: list[str] = []
    for f in flat:
        columns += [c for c in f if c not in columns]
    return columns, [[f.get(c) for c in columns] for f in flat]


def distribution(values: Iterable[float | None]) -> dict[str, float | None]:
    """Median, 5th/95th percentiles, min and max of the finite values (None if there are none)."""
    a = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if not a.size:
        return {k: None for k in ("median", "p5", "p95", "min", "max")} | {"n": 0}
    return {"median": float(np.median(a)), "p5": float(np.percentile(a, 5)),
            "p95": float(np.percentile(a, 95)), "min": float(a.min()), "max": float(a.max()),
            "n": int(a.size)}


def summarize(sweep: Sweep, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per variant: each claim's metric as a distribution and the fraction of runs meeting the
    claim; per comparison, the same over the runs both variants flew."""
    out: dict[str, Any] = {"sweep": sweep.name, "runs": sweep.runs, "seed": sweep.seed,
                           "variants": {}, "comparisons": {}}
    for v in sweep.variants:
        mine = [r for r in rows if r["variant"] == v.label]
        ok = [r for r in mine if not r.get("error")]
        entry: dict[str, Any] = {"controller": v.controller, "runs": len(mine),
                                 "failed": len(mine) - len(ok), "claims": {}}
        for claim in claims.CLAIMS:
            if claim.applies(v.controller):
                entry["claims"][claim.key] = _judged(
                    [claim.value(r["metrics"]) for r in ok],
                    [claim.met(r["metrics"]) for r in ok])
        out["variants"][v.label] = entry
    by_key = {(r["variant"], r["run"]): r for r in rows if not r.get("error")}
    for spec in sweep.comparisons:
        comparison = claims.COMPARISONS[spec.claim]
        pairs = [(by_key[(spec.subject, n)]["metrics"], by_key[(spec.baseline, n)]["metrics"])
                 for n in range(sweep.runs)
                 if (spec.subject, n) in by_key and (spec.baseline, n) in by_key]
        out["comparisons"][f"{spec.claim}: {spec.subject} vs {spec.baseline}"] = _judged(
            [comparison.value(a, b) for a, b in pairs],
            [comparison.met(a, b) for a, b in pairs]) | {"claim": spec.claim,
                                                          "subject": spec.subject,
                                                          "baseline": spec.baseline}
    return out


def _judged(values: list[float | None], met: list[bool | None]) -> dict[str, Any]:
    known = [m for m in met if m is not None]
    return distribution(values) | {"fraction_met": (sum(known) / len(known)) if known else None}


def _cell(c: Mapping[str, Any] | None, scale: float) -> str:
    if c is None:
        return "-"
    met = "" if c["fraction_met"] is None else f", met {c['fraction_met']:.0%}"
    if c["median"] is None:
        return ("never" if c["fraction_met"] == 0 else "no value") + met
    return (f"{claims.fmt(c['median'], scale)} [{claims.fmt(c['p5'], scale)}, "
            f"{claims.fmt(c['p95'], scale)}]{met}")


def markdown(summary: Mapping[str, Any]) -> str:
    """The summary as a Markdown table: one row per claim, one column per variant (median
    [5th, 95th percentile] and the fraction of runs meeting the claim), then the comparisons."""
    labels = list(summary["variants"])
    lines = ["| claim | bound | " + " | ".join(labels) + " |",
             "|---|---|" + "---|" * len(labels)]
    for claim in claims.CLAIMS:
        cells = [_cell(summary["variants"][label]["claims"].get(claim.key), claim.scale)
                 for label in labels]
        if all(c == "-" for c in cells):
            continue
        title = claim.title.replace("|", "\\|")
        lines.append(f"| {title} | {claim.bound_text} | " + " | ".join(cells) + " |")
    for c in summary.get("comparisons", {}).values():
        comparison = claims.COMPARISONS[c["claim"]]
        cells = [_cell(c, comparison.scale) if label == c["subject"] else "-"
                 for label in labels]
        title = comparison.title.replace("|", "\\|")
        lines.append(f"| {title} (vs {c['baseline']}) | {comparison.bound_text} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def csv_text(rows: Iterable[Mapping[str, Any]]) -> str:
    """results.csv's text: the tidy table of ``rows``, floats as repr (exact)."""
    columns, table = tidy(rows)
    lines = [",".join(columns)]
    lines += [",".join("" if v is None else (f"{v!r}" if isinstance(v, float)
                                             else str(v).replace(",", ";")) for v in r)
              for r in table]
    return "\n".join(lines) + "\n"


def sha256(text: str) -> str:
    """The content hash summary.json carries of results.csv (hex SHA-256 of its UTF-8 bytes)."""
    return hashlib.sha256(text.encode()).hexdigest()


def full_summary(sweep: Sweep, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """summary.json: :func:`summarize`, the perturbation family, the content hash of
    results.csv (so an edited row shows: ``tests/unit/test_committed_summaries.py``) and, for
    the headline family, every flown family's met shares beside its own."""
    summary = summarize(sweep, rows)
    summary["family"] = {"name": sweep.family, "perturb": describe(sweep.perturb)}
    summary["results_csv_sha256"] = sha256(csv_text(rows))
    if sweep.headline is None and sweep.families:
        summary["families"] = family_shares(sweep, summary)
    return summary


def family_shares(sweep: Sweep, summary: Mapping[str, Any]) -> dict[str, Any]:
    """Per family (the headline's first, then each flown one in file order): its draws and,
    per variant and claim, the met share and the median [p5, p95]. A family not flown to the
    end is left out (``sitl sweep FILE --family NAME`` flies it)."""
    out: dict[str, Any] = {}
    for name in (sweep.family, *sweep.families):
        family = with_family(sweep, name)
        if name == sweep.family:
            s: Mapping[str, Any] = summary
        else:
            try:
                s = summarize(family, committed_rows(family))
            except ConfigError:
                continue
        out[name] = {"perturb": describe(family.perturb), "runs": family.runs, "variants": {
            label: {key: {k: c[k] for k in ("fraction_met", "median", "p5", "p95")}
                    for key, c in v["claims"].items()}
            for label, v in s["variants"].items()},
            "comparisons": {key: {k: c[k] for k in ("fraction_met", "median", "p5", "p95")}
                            for key, c in s["comparisons"].items()}}
    return out


def family_markdown(summary: Mapping[str, Any]) -> str:
    """The met shares under each perturbation family side by side: one row per claim, one
    column per variant, each cell the families' shares in the order of the header."""
    families = summary.get("families") or {}
    if not families:
        return ""
    names = list(families)
    labels = list(summary["variants"])
    lines = [f"Met shares, {' / '.join(names)}: "
             + "; ".join(f"{n} ({f['runs']} runs): {f['perturb']}"
                         for n, f in families.items()), "",
             "| claim | bound | " + " | ".join(labels) + " |",
             "|---|---|" + "---|" * len(labels)]

    def share(name: str, label: str, key: str) -> str:
        c = families[name]["variants"].get(label, {}).get(key)
        return "-" if c is None or c["fraction_met"] is None else f"{c['fraction_met']:.0%}"

    for claim in claims.CLAIMS:
        cells = [" / ".join(share(n, label, claim.key) for n in names) for label in labels]
        if all(set(c.split(" / ")) == {"-"} for c in cells):
            continue
        title = claim.title.replace("|", "\\|")
        lines.append(f"| {title} | {claim.bound_text} | " + " | ".join(cells) + " |")
    for key, c in summary.get("comparisons", {}).items():
        comparison = claims.COMPARISONS[c["claim"]]
        shares = []
        for n in names:
            f = families[n].get("comparisons", {}).get(key)
            shares.append("-" if f is None or f["fraction_met"] is None
                          else f"{f['fraction_met']:.0%}")
        cells = [" / ".join(shares) if label == c["subject"] else "-" for label in labels]
        title = comparison.title.replace("|", "\\|")
        lines.append(f"| {title} (vs {c['baseline']}) | {comparison.bound_text} | "
                     + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_outputs(sweep: Sweep, out_dir: Path, rows: list[dict[str, Any]],
                  plots: bool = True) -> dict[str, Any]:
    """results.csv, summary.json (with results.csv's hash), summary.md and the plots (a
    family's flight other than the headline's draws no plots: its shares are in the
    headline's summary)."""
    text = csv_text(rows)
    (out_dir / "results.csv").write_text(text)
    summary = full_summary(sweep, rows)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    shares = family_markdown(summary)
    (out_dir / "summary.md").write_text(markdown(summary) + "\n"
                                        + (f"\n{shares}\n" if shares else ""))
    if plots and sweep.headline is None:
        plot_claims(sweep, rows, out_dir)
        for draw_name in sweep.plot_against:
            plot_against(sweep, rows, out_dir, draw_name)
    return summary


def plot_claims(sweep: Sweep, rows: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    """A box-and-strip plot per claim: each variant's runs as dots over its box (the median
    its line), the bound as a dashed line, and the runs whose figure never came (a settling
    time that never comes) as red crosses on a band labelled "never". Variants decades apart
    (the baseline's metres, the millimetre bound) get a panel each on a linear axis, so every
    spread shows, instead of one log axis that flattens them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for claim in claims.CLAIMS:
        variants = [v for v in sweep.variants if claim.applies(v.controller)]
        mine = [[r for r in rows if r["variant"] == v.label and not r.get("error")]
                for v in variants]
        data = [[x * claim.scale for r in runs
                 if (x := claim.value(r["metrics"])) is not None and math.isfinite(x)]
                for runs in mine]
        never = [sum(1 for r in runs if claim.value(r["metrics"]) is None)
                 if claim.never_means_missed else 0 for runs in mine]
        if not any(data) and not any(never):
            continue
        positive = [x for d in data for x in d if x > 0]
        apart = bool(positive) and len(positive) == sum(map(len, data)) and max(positive) > (
            100 * min(positive + [claim.bound * claim.scale]))
        title = f"{sweep.name}: {claim.title} ({sweep.runs} runs each)"
        if apart:
            fig = _claim_panels(plt, claim, variants, data, never, title)
        else:
            fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(variants), 5.0))
            _claim_axis(ax, claim, data, never, [v.label for v in variants])
            ax.set_title(title, fontsize=9)
            fig.tight_layout()
        path = out_dir / f"claim_{claim.key}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def _claim_axis(ax: Any, claim: claims.Claim, data: list[list[float]], never: list[int],
                labels: list[str]) -> None:
    """Boxes, every run as a dot, the bound, and the runs that never reached the figure."""
    rng = np.random.default_rng(0)
    positions = range(1, len(data) + 1)
    ax.boxplot([d if d else [math.nan] for d in data], positions=list(positions),
               showfliers=False, widths=0.5)
    for i, d in zip(positions, data, strict=True):
        ax.plot(i + rng.uniform(-0.15, 0.15, len(d)), d, "o", ms=3, alpha=0.5)
        if d and len(data) > 1:  # the spread in numbers, where a shared axis flattens it
            ax.annotate(f"{float(np.median(d)):.4g}\n[{float(np.percentile(d, 5)):.4g}, "
                        f"{float(np.percentile(d, 95)):.4g}]", (i, max(d)),
                        textcoords="offset points", xytext=(0, 4), ha="center", fontsize=6)
    bound = claim.bound * claim.scale
    ax.axhline(bound, ls="--", color="k", lw=1, label="paper's bound")
    if any(never):
        finite = [x for d in data for x in d] + [bound]
        lo, hi = min(finite + [0.0]), max(finite)
        level = hi + 0.15 * (hi - lo or 1.0)
        ax.axhspan(hi + 0.08 * (hi - lo or 1.0), level + 0.07 * (hi - lo or 1.0), color="r",
                   alpha=0.08, label="never (no such time in the run)")
        for i, n in zip(positions, never, strict=True):
            if n:
                ax.plot(i + rng.uniform(-0.15, 0.15, n), [level] * n, "x", color="r", ms=5)
                ax.annotate(f"never: {n} of {n + len(data[i - 1])}", (i, level),
                            textcoords="offset points", xytext=(0, 7), ha="center",
                            fontsize=7, color="r")
        ax.set_ylim(lo - 0.05 * (hi - lo or 1.0), level + 0.12 * (hi - lo or 1.0))
        ticks = [t for t in ax.get_yticks()
                 if lo - 0.05 * (hi - lo or 1.0) <= t < hi + 0.05 * (hi - lo or 1.0)]
        ax.set_yticks([*ticks, level], [f"{t:g}" for t in ticks] + ["never"])
    ax.set_xticks(list(positions), labels, fontsize=8, rotation=15)
    ax.set_ylabel(f"{claim.title} [{claim.unit}]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)


def _claim_panels(plt: Any, claim: claims.Claim, variants: list[Variant],
                  data: list[list[float]], never: list[int], title: str) -> Any:
    """One panel per variant, each on its own linear axis with its median [5th, 95th] in its
    title; the bound is drawn where it falls inside a panel's range, else named."""
    cols = min(len(variants), 6)
    rows_n = -(-len(variants) // cols)
    fig, axes = plt.subplots(rows_n, cols, figsize=(max(2.6 * cols, 10.0), 3.6 * rows_n + 0.8),
                             squeeze=False, layout="constrained")
    bound = claim.bound * claim.scale
    for ax, v, d, n in zip(axes.flat, variants, data, never, strict=False):
        _claim_axis(ax, claim, [d], [n], [v.label])
        ax.set_ylabel("")
        ax.get_legend().remove()
        lo, hi = (min(d), max(d)) if d else (bound, bound)
        span = hi - lo or abs(hi) * 0.01 or 1.0
        if not any([n]):
            ax.set_ylim(lo - 0.3 * span, hi + 0.3 * span)
        if d and not lo - 0.3 * span <= bound <= hi + 0.3 * span:
            side = "below" if bound < lo else "above"
            ax.text(0.5, 0.02, f"bound {claims.fmt(bound, 1.0)} {claim.unit}: {side}",
                    transform=ax.transAxes, ha="center", fontsize=7)
        med = f"{float(np.median(d)):.4g} [{float(np.percentile(d, 5)):.4g}, " \
              f"{float(np.percentile(d, 95)):.4g}]" if d else "no value"
        ax.set_title(f"{v.label}\n{med}", fontsize=7)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useOffset=False)
        ax.tick_params(axis="x", labelbottom=False)
    for ax in list(axes.flat)[len(variants):]:
        ax.set_visible(False)
    fig.suptitle(f"{title}\n{claim.title} [{claim.unit}], each panel its own linear scale\n"
                 f"(median [5th, 95th percentile]; dashed: the paper's bound "
                 f"{claim.bound_text})", fontsize=9)
    return fig


def plot_against(sweep: Sweep, rows: list[dict[str, Any]], out_dir: Path,
                 draw_name: str) -> Path | None:
    """Each position claim's metric against one draw (e.g. the controller's model of the mass
    as a factor of the plant's), one colour per variant: how the figures move with the
    perturbation (the paper's "uncertain dynamics")."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["max_ex", "max_ey", "steady_ex", "steady_ey", "steady_ez", "heading_steady_from5"]
    fig, axes = plt.subplots(2, 3, figsize=(14, 7.5))
    drawn = False
    for ax, key in zip(axes.flat, keys, strict=True):
        claim = claims.BY_KEY[key]
        for v in sweep.variants:
            points = [(r["draws"][draw_name], y * claim.scale) for r in rows
                      if r["variant"] == v.label and not r.get("error")
                      and draw_name in r["draws"]
                      and (y := claim.value(r["metrics"])) is not None]
            if points:
                xs, ys = zip(*points, strict=True)
                ax.plot(xs, ys, "o", ms=3, alpha=0.6, label=v.label)
                drawn = True
        ax.axhline(claim.bound * claim.scale, ls="--", color="k", lw=1)
        ax.set_xlabel(draw_name)
        ax.set_ylabel(f"{claim.title} [{claim.unit}]", fontsize=8)
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    if not drawn:
        plt.close(fig)
        return None
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"{sweep.name}: claims against {draw_name} ({sweep.runs} runs per variant; "
                 "dashed: the paper's bound)", fontsize=10)
    fig.tight_layout()
    path = out_dir / f"against_{draw_name.replace('.', '_')}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
