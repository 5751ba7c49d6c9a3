"""The trajectory spline's cache: a hit gives SciPy's own floats, a bad cache is recomputed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autopilot.navigation import spline
from autopilot.navigation.trajectory import SampledTrajectory

SPIRAL = Path(__file__).resolve().parents[2] / "missions" / "trajectories" / "zhao2020_spiral.csv"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setattr(spline, "CACHE_DIR", tmp_path / "splines")
    return tmp_path / "splines"


def _rows(n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.05, 0.3, n))
    return t, rng.normal(size=(n, 4))


def _scipy(t: np.ndarray, values: np.ndarray) -> spline.Pieces:
    breaks, c = spline._scipy_pieces(t, values)
    return breaks.tolist(), c.transpose(1, 2, 0).tolist()


def test_a_hit_is_scipys_spline_bit_for_bit(cache: Path) -> None:
    t, values = _rows()
    cold = spline.quintic_pieces(t, values)
    assert len(list(cache.glob("*.npz"))) == 1
    warm = spline.quintic_pieces(t, values)
    assert cold == warm == _scipy(t, values)  # lists of floats: equal means bit-equal


def test_the_paper_trajectory_from_the_cache_samples_as_from_scipy(cache: Path) -> None:
    cold = SampledTrajectory.from_csv(SPIRAL)
    warm = SampledTrajectory.from_csv(SPIRAL)
    for t in np.linspace(-1.0, cold.duration + 1.0, 997):
        assert cold.sample(float(t)) == warm.sample(float(t))


def test_other_rows_are_another_entry(cache: Path) -> None:
    t, values = _rows()
    spline.quintic_pieces(t, values)
    values[5, 2] += 1e-12
    assert spline.quintic_pieces(t, values) == _scipy(t, values)
    assert len(list(cache.glob("*.npz"))) == 2


@pytest.mark.parametrize("content", [b"", b"not a numpy file", None])
def test_a_broken_cache_file_is_computed_again(cache: Path, content: bytes | None) -> None:
    t, values = _rows()
    spline.quintic_pieces(t, values)
    (path,) = cache.glob("*.npz")
    if content is None:  # arrays of the wrong shape under the right name
        np.savez(path.open("wb"), breaks=np.zeros(3), coefficients=np.zeros((6, 2, 4)))
    else:
        path.write_bytes(content)
    assert spline.quintic_pieces(t, values) == _scipy(t, values)


def test_an_unwritable_cache_is_no_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder would be")
    monkeypatch.setattr(spline, "CACHE_DIR", blocker / "splines")
    t, values = _rows()
    assert spline.quintic_pieces(t, values) == _scipy(t, values)
