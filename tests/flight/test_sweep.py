"""Sweeps: every run a real in-process flight; draws paired across variants; a killed sweep
resumes without flying a finished run again; a Dask cluster gives the local run's results, run
by run; bad sweep files are clean errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sitl import sweep as sweeps
from sitl_common.config import ConfigError
from tests.paths import PAPER_GAINS, ROOT, SCENARIO, TUNED_GAINS

SWEEP = f"""
[sweep]
name = "small"
scenario = "{SCENARIO}"
runs = 3
seed = 7
duration_s = 2.0

[[variant]]
label = "paper"
gains = "{PAPER_GAINS}"

[[variant]]
label = "tuned"
gains = "{TUNED_GAINS}"
parameters = {{ NTSM_K_R = 2.5 }}

[perturb]
initial_position_m = {{ uniform = [-1e-6, 1e-6] }}
disturbance_scale = {{ uniform = [0.9, 1.1] }}
model = {{ mass = {{ normal = [1.0, 0.05] }} }}
"""


def write(tmp: Path, text: str = SWEEP, name: str = "small.toml") -> Path:
    path = tmp / name
    path.write_text(text)
    return path


def metrics_by_key(rows: list[dict]) -> dict[str, dict]:
    return {r["key"]: r["metrics"] for r in rows}


def test_a_sweep_flies_every_variant_with_paired_draws(tmp_path: Path) -> None:
    plan = sweeps.load_sweep(write(tmp_path))
    rows = sweeps.run_sweep(plan, tmp_path / "out", workers=2, progress=False)
    assert [r["key"] for r in rows] == [f"{v}#{r}" for r in range(3) for v in ("paper", "tuned")]
    assert all(r["error"] is None and r["metrics"]["duration_s"] == 2.0 for r in rows)
    for run in range(3):
        paper, tuned = rows[2 * run], rows[2 * run + 1]
        assert paper["draws"] == tuned["draws"]  # the same perturbations for both variants
    assert rows[0]["draws"] != rows[2]["draws"]  # and a new draw for every run
    # the draws really reach the flight: different runs fly differently
    assert rows[0]["metrics"]["max_abs_error_m"]["x"] != rows[2]["metrics"]["max_abs_error_m"]["x"]
    out = tmp_path / "out"
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert {"variant", "run", "draw.model.mass", "max_abs_error_m.x", "claim.max_ex"} <= set(header)
    summary = json.loads((out / "summary.json").read_text())
    claim = summary["variants"]["tuned"]["claims"]["max_ex"]
    assert claim["n"] == 3 and claim["min"] <= claim["median"] <= claim["max"]
    assert 0.0 <= claim["fraction_met"] <= 1.0
    assert (out / "claim_max_ex.png").stat().st_size > 1000
    assert "| max \\|e_x\\| |" in (out / "summary.md").read_text()


def test_the_same_sweep_twice_gives_the_same_numbers(tmp_path: Path) -> None:
    plan = sweeps.load_sweep(write(tmp_path))
    a = sweeps.run_sweep(plan, tmp_path / "a", workers=1, progress=False)
    b = sweeps.run_sweep(plan, tmp_path / "b", workers=2, progress=False)
    assert metrics_by_key(a) == metrics_by_key(b)


def test_a_batch_flies_each_run_as_fly_job_does_bit_for_bit(tmp_path: Path) -> None:
    """A variant's runs flown as one batch (the scenario and the autopilot's set-up shared,
    each run's draws applied: initial position, disturbance, the model's mass) give each run's
    row of fly_job, to the last bit; and a sweep in batches of one equals one in batches."""
    plan = sweeps.load_sweep(write(tmp_path))
    tuned = [j for j in sweeps.jobs(plan) if j.variant.label == "tuned"]
    calm = sweeps.load_sweep(write(tmp_path, SWEEP.replace(
        'gains = "' + str(TUNED_GAINS) + '"',
        'gains = "' + str(TUNED_GAINS) + '"\ndisturbance = { model = "none" }'), "calm.toml"))
    assert calm.variants[1].disturbance == {"model": "none"}  # a table: not hashable
    assert [len(b) for b in sweeps.batches(sweeps.jobs(calm), 10)] == [3, 3]

    def without_wall(row: dict) -> dict:
        return {k: v for k, v in row.items() if k != "wall_s"}

    batch = sweeps.fly_batch(tuned)
    alone = [sweeps.fly_job(job) for job in tuned]
    assert [without_wall(r) for r in batch] == [without_wall(r) for r in alone]
    assert len({r["metrics"]["max_abs_error_m"]["x"] for r in batch}) == 3  # three flights
    assert [len(b) for b in sweeps.batches(sweeps.jobs(plan), 2)] == [2, 1, 2, 1]
    with pytest.raises(ValueError, match="one variant"):
        sweeps.fly_batch(sweeps.jobs(plan)[:2])
    one = sweeps.run_sweep(plan, tmp_path / "one", workers=1, progress=False, batch=1)
    assert metrics_by_key(one) == metrics_by_key(batch + [sweeps.fly_job(j) for j in
                                                          sweeps.jobs(plan)
                                                          if j.variant.label == "paper"])


def test_batches_keep_every_worker_busy_and_plug_in_trajectories_are_built_per_run(
        tmp_path: Path) -> None:
    """A variant of 10 runs on 2 workers flies as 2 batches of 5, not one batch on one worker;
    a plug-in setpoint source (it may keep state) is built per run, and its batch's rows are
    still each run's own."""
    assert sweeps.batch_size(10, 10, 2) == 5
    assert sweeps.batch_size(550, 10, 2) == 10
    assert sweeps.batch_size(3, 10, 8) == 1
    eight = ROOT / "examples" / "figure_eight.toml"
    plan = sweeps.load_sweep(write(tmp_path, f"""
[sweep]
name = "eight"
scenario = "{eight}"
runs = 2
seed = 3
duration_s = 1.0

[[variant]]
label = "composite on the eight"
controller = "composite"
gains = "{PAPER_GAINS}"

[perturb]
model = {{ mass = {{ normal = [1.0, 0.05] }} }}
""", "eight.toml"))
    runs = sweeps.jobs(plan)
    batch = sweeps.fly_batch(runs)
    assert all(r["error"] is None for r in batch)
    assert [{k: v for k, v in r.items() if k != "wall_s"} for r in batch] == [
        {k: v for k, v in sweeps.fly_job(j).items() if k != "wall_s"} for j in runs]


def test_a_killed_sweep_resumes_and_loses_no_finished_run(tmp_path: Path) -> None:
    text = SWEEP.replace("runs = 3", "runs = 6").replace("duration_s = 2.0", "duration_s = 3.0")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    results = out / "results.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "sitl.cli", "sweep", str(path), "--out",
                             str(out), "--workers", "1"], cwd=ROOT, stderr=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if results.exists() and len(results.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    before = [ln for ln in results.read_text().splitlines() if ln.endswith("}")]
    assert 2 <= len(before) < 12, "the sweep should have been killed part-way"
    rows = sweeps.run_sweep(sweeps.load_sweep(path), out, workers=1, progress=False)
    after = results.read_text().splitlines()
    assert after[:len(before)] == before  # finished runs kept as they were
    assert len({json.loads(ln)["key"] for ln in after}) == len(after) == 12  # none flown twice
    fresh = sweeps.run_sweep(sweeps.load_sweep(path), tmp_path / "fresh", workers=1,
                             progress=False)
    assert metrics_by_key(rows) == metrics_by_key(fresh)


def test_a_dask_cluster_gives_the_local_results_run_by_run(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    plan = sweeps.load_sweep(write(tmp_path))
    local = sweeps.run_sweep(plan, tmp_path / "local", workers=1, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        remote = sweeps.run_sweep(plan, tmp_path / "cluster", cluster=cluster.scheduler_address,
                                  progress=False)
    assert metrics_by_key(remote) == metrics_by_key(local)


@pytest.mark.parametrize("change, expected", [
    (("runs = 3", "runs = 0"), "runs must be an integer"),
    (("uniform = [-1e-6, 1e-6]", "uniform = [1e-6, -1e-6]"), "lo <= hi"),
    (("disturbance_scale", "wind_speed"), "unknown keys"),
    (('label = "tuned"', 'label = "paper"'), "labels must be unique"),
    (("NTSM_K_R = 2.5", "NTSM_K_R = true"), "finite number"),
    (('name = "small"', 'name = "small"\nbogus = ['), "not valid TOML"),
])
def test_bad_sweep_files_are_clean_errors(tmp_path: Path, change: tuple[str, str],
                                          expected: str) -> None:
    path = write(tmp_path, SWEEP.replace(*change), "bad.toml")
    with pytest.raises(ConfigError, match="bad.toml") as exc:
        sweeps.load_sweep(path)
    assert expected in str(exc.value)


def test_an_unknown_parameter_is_a_failed_run_not_a_crash(tmp_path: Path) -> None:
    plan = sweeps.load_sweep(write(tmp_path, SWEEP.replace("NTSM_K_R", "NTSM_K_Q")))
    rows = sweeps.run_sweep(plan, tmp_path / "out", workers=1, progress=False)
    tuned = [r for r in rows if r["variant"] == "tuned"]
    assert all("unknown parameter 'NTSM_K_Q'" in r["error"] for r in tuned)
    assert all(r["error"] is None for r in rows if r["variant"] == "paper")


def test_fresh_flies_again_and_keeps_the_earlier_results(tmp_path: Path) -> None:
    path = write(tmp_path, SWEEP.replace("runs = 3", "runs = 1").replace("duration_s = 2.0",
                                                                          "duration_s = 1.0"))
    out = tmp_path / "out"
    command = [sys.executable, "-m", "sitl.cli", "sweep", str(path), "--out", str(out),
               "--workers", "1", "--markdown"]
    first = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    again = subprocess.run(command + ["--fresh"], cwd=ROOT, capture_output=True, text=True,
                           timeout=300)
    assert again.returncode == 0, again.stderr
    assert again.stdout == first.stdout  # the same flights, flown again
    kept = list(out.glob("results-*.jsonl"))
    assert len(kept) == 1 and len(kept[0].read_text().splitlines()) == 2
    assert len((out / "results.jsonl").read_text().splitlines()) == 2
