"""A sweep's flights keep their logs in memory (sitl.simulate.fly_in_memory, ColumnLog) and
their metrics are those of the same flight's CSVs to the last bit: the logged values are the
CSV's digits (as_logged), the join and the metrics are one code path (join_logs,
compute_metrics). Logs are written only when asked (sitl sweep --keep-logs), as .npz, and read
back to the same metrics. tests/sim/test_committed_sweeps.py holds fly_job to the committed
sweep rows, which were computed from CSVs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sitl import sweep as sweeps
from sitl.cli import main as sitl_main
from sitl.report.metrics import METRIC_COLUMNS, compute_metrics, jsonable
from sitl.report.timeseries import join_logs, load_log, merge_logs
from sitl.simulate import fly_in_memory, fly_in_process
from sitl_common.logs import ColumnLog, CsvLog, as_logged
from tests.paths import PAPER_GAINS, SCENARIO, TUNED_GAINS


def _bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=float).view(np.int64)


def test_as_logged_is_the_value_a_csv_log_holds(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    powers = 10.0 ** np.arange(-30, 31)
    values = np.concatenate([
        rng.normal(size=20_000) * 10.0 ** rng.integers(-25, 25, 20_000),
        powers, np.nextafter(powers, 0.0), np.nextafter(powers, np.inf),
        [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.7e308, 0.5, 2.5, 1234567890.5,
         12345678905.0, 0.12345678905, -0.12345678915, 29.999, 1e-3 * 7]])
    expected = np.array([float("%.10g" % v) for v in values.tolist()])  # noqa: UP031 - as CsvLog
    got = as_logged(values)
    same = (_bits(got) == _bits(expected)) | (np.isnan(got) & np.isnan(expected))
    assert same.all(), values[~same][:5]
    # and the chain as the sweeps had it: written by CsvLog, read by the report's reader
    path = tmp_path / "log.csv"
    with CsvLog(path, ("t", "v")) as log:
        for i, v in enumerate(values.tolist()):
            log.append((i * 1e-3, v))
    back = load_log(path)["v"]
    same = (_bits(back) == _bits(got)) | (np.isnan(back) & np.isnan(got))
    assert same.all()


def test_a_column_log_holds_the_rows_it_was_given_as_columns() -> None:
    log = ColumnLog(("t", "a", "b", "a"), keep={"t", "a"})
    rows = [(k * 1e-3, k * 0.1, -1.0, 99.0) for k in range(2 * ColumnLog.BLOCK_ROWS + 5)]
    for row in rows:
        log.append(row)
    cols = log.columns()
    assert list(cols) == ["t", "a"]  # kept, in order; a repeated name: its first column
    np.testing.assert_array_equal(cols["a"], as_logged(np.array([r[1] for r in rows])))
    assert ColumnLog(("t", "x")).columns()["x"].size == 0


FLIGHTS = [  # (controller, gains, estimator, sensors, duration): the columns the metrics read
    ("composite", PAPER_GAINS, "truth", "ideal", 6.5),  # the paper's loop, Fig. 7's window
    ("traditional", PAPER_GAINS, "truth", "ideal", 3.0),  # another law, other signals
    ("composite", TUNED_GAINS, "ekf", "typical", 3.0),  # estimates logged, sensors slower
]


@pytest.mark.parametrize(("controller", "gains", "estimator", "sensors", "duration"), FLIGHTS)
def test_a_flight_in_memory_has_the_metrics_of_its_csvs(
        tmp_path: Path, controller: str, gains: Path, estimator: str, sensors: str,
        duration: float) -> None:
    options = {"estimator": estimator, "sensors": sensors}
    fly_in_process(SCENARIO, tmp_path, controller, gains, duration, **options)
    plant_csv = load_log(tmp_path / "plant.csv")
    autopilot_csv = load_log(tmp_path / "autopilot.csv")
    from_csv = compute_metrics(merge_logs(tmp_path / "plant.csv", tmp_path / "autopilot.csv",
                                          tmp_path / "timeseries.csv"))
    full = fly_in_memory(SCENARIO, controller, gains, duration, **options)
    for kept, read in ((full.plant, plant_csv), (full.autopilot, autopilot_csv)):
        assert list(kept) == list(read)  # every column, bit for bit
        for name in read:
            same = (_bits(kept[name]) == _bits(read[name])) | (
                np.isnan(kept[name]) & np.isnan(read[name]))
            assert same.all(), name
    # a sweep keeps only the columns the metrics read: the same metrics, to the last bit
    lean = fly_in_memory(SCENARIO, controller, gains, duration, keep=METRIC_COLUMNS, **options)
    assert set(lean.plant) | set(lean.autopilot) < set(plant_csv) | set(autopilot_csv)
    in_memory = compute_metrics(join_logs(lean.plant, lean.autopilot))
    assert jsonable(in_memory) == jsonable(from_csv)
    assert in_memory["samples"] == autopilot_csv["t"].size > 0.9 * duration * 1000  # all rows
    assert math.isfinite(in_memory["max_abs_error_m"]["x"])


SWEEP = f"""
[sweep]
name = "kept"
scenario = "{SCENARIO}"
runs = 2
seed = 5
duration_s = 1.5
estimator = "truth"
sensors = "ideal"

[[variant]]
label = "composite (paper)"
gains = "{PAPER_GAINS}"

[[variant]]
label = "traditional"
controller = "traditional"
gains = "{PAPER_GAINS}"

[perturb]
initial_position_m = {{ uniform = [-1e-6, 1e-6] }}
"""


def test_logs_are_written_only_when_asked_and_read_back_to_the_same_metrics(
        tmp_path: Path) -> None:
    path = tmp_path / "kept.toml"
    path.write_text(SWEEP)
    plan = sweeps.load_sweep(path)
    plain = sweeps.run_sweep(plan, tmp_path / "plain", workers=1, progress=False, plots=False)
    assert not (tmp_path / "plain" / "logs").exists()
    kept = sweeps.run_sweep(plan, tmp_path / "all", workers=1, progress=False, plots=False,
                            keep_logs="all")
    assert [r["metrics"] for r in kept] == [r["metrics"] for r in plain]
    folders = sorted(p.name for p in (tmp_path / "all" / "logs").iterdir())
    assert len(folders) == 4 and folders[0].startswith("composite_paper-")
    for job, row in zip(sweeps.jobs(plan), kept, strict=True):
        folder = tmp_path / "all" / "logs" / sweeps.run_folder(job)
        ts = join_logs(load_log(folder / "plant.npz"), load_log(folder / "autopilot.npz"))
        assert jsonable(compute_metrics(ts)) == row["metrics"]
    failed = sweeps.run_sweep(plan, tmp_path / "failed", workers=1, progress=False,
                              plots=False, keep_logs="failed")
    missed = {sweeps.run_folder(j) for j, r in zip(sweeps.jobs(plan), failed, strict=True)
              if r["error"] or False in r["claims"].values()}
    assert missed  # 1.5 s is too short for the settling claims
    assert {p.name for p in (tmp_path / "failed" / "logs").iterdir()} == missed


def test_keep_logs_takes_all_or_failed(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        sitl_main(["sweep", "missions/sweeps/paper_table.toml", "--keep-logs", "some"])
    assert exc.value.code == 2
    assert "--keep-logs: invalid choice: 'some'" in capsys.readouterr().err
