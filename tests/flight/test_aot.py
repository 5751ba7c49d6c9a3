"""The ahead-of-time kernel module (sitl_common/aot.py): built once, it flies the JIT's flights
bit for bit, in both processes and in one, without importing numba; a call it was not built
for falls back to numba; a module of other installs, or one that does not load, is not used."""

from __future__ import annotations

import marshal
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_common import aot, jit

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "missions" / "scenarios"

pytestmark = pytest.mark.skipif(not jit.ENABLED or not aot.ENABLED,
                                reason="the JIT or the ahead-of-time module is off")


@pytest.fixture(scope="module")
def built() -> Path:
    """The module for the checkout's kernel sources, built as ``sitl kernels`` builds it (once:
    a module already built is kept, and CI builds it before the tests)."""
    done = subprocess.run([sys.executable, "-m", "sitl.cli", "kernels"], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)
    if done.returncode != 0 and "without the compiler" in done.stderr:  # numba.pycc's words
        pytest.skip(f"no C compiler for numba.pycc here: {done.stderr.strip()[-300:]}")
    assert done.returncode == 0, done.stderr
    assert aot.built()
    return aot.directory()


def _env(ahead_of_time: bool) -> dict[str, str]:
    return {**os.environ, "SITL_JIT": "1", "SITL_AOT": "1" if ahead_of_time else "0"}


def _sitl_run(scenario: str, out: Path, ahead_of_time: bool, *extra: str) -> str:
    done = subprocess.run([sys.executable, "-m", "sitl.cli", "run", str(SCENARIOS / scenario),
                           "--duration", "4", "--no-plots", "--out", str(out), *extra],
                          cwd=ROOT, capture_output=True, text=True, timeout=600,
                          env=_env(ahead_of_time))
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stderr


def _same_files(a: Path, b: Path) -> list[str]:
    names = sorted(str(p.relative_to(a)) for p in a.rglob("*.csv"))
    assert names, f"no logs in {a}"
    assert names == sorted(str(p.relative_to(b)) for p in b.rglob("*.csv"))
    return [n for n in names if (a / n).read_bytes() != (b / n).read_bytes()]


@pytest.mark.parametrize("scenario", ["zhao2020_sec4.toml", "px4_quad_x_spiral.toml"])
def test_the_pair_flies_the_jit_flight_bit_for_bit_without_numba(
        built: Path, tmp_path: Path, scenario: str) -> None:
    """Both controllers through both processes (the PX4 quad X: thrust commands and motor
    lag): every log byte for byte as with the JIT, and every process says which code ran."""
    ahead = _sitl_run(scenario, tmp_path / "aot", True)
    jitted = _sitl_run(scenario, tmp_path / "jit", False)
    assert ahead.count("kernels: ahead of time") == 4, ahead[-2000:]  # 2 plants, 2 autopilots
    assert jitted.count("kernels: numba's JIT") == 4, jitted[-2000:]
    assert _same_files(tmp_path / "aot", tmp_path / "jit") == []


FLY = """
import sys
from pathlib import Path
from sitl.simulate import fly_in_process
from sitl_common import aot, jit
scenario, controller, estimator, wind, out = sys.argv[1:]
fly_in_process(aot.SCENARIOS / scenario, Path(out), controller, duration=3.0,
               estimator=estimator, wind=aot.ROOT / "missions" / "wind" / wind if wind else None)
print(jit.compiled_by(), "numba" in sys.modules)
"""


@pytest.mark.parametrize("exercise", aot.EXERCISES, ids=lambda e: "-".join(filter(None, e)))
def test_every_exercised_in_process_flight_runs_ahead_of_time_bit_for_bit(
        built: Path, tmp_path: Path, exercise: tuple[str, str, str, str | None]) -> None:
    """Each flight the build flies, longer, in one process (the compiled segments, the EKF, the
    PID, wind): no kernel call misses the module (numba is never imported), and its logs are
    the JIT's."""
    scenario, controller, estimator, wind = exercise

    def fly(ahead_of_time: bool) -> tuple[Path, str]:
        out = tmp_path / ("aot" if ahead_of_time else "jit")
        done = subprocess.run([sys.executable, "-c", FLY, scenario, controller, estimator,
                               wind or "", str(out)], cwd=ROOT, capture_output=True, text=True,
                              timeout=600, env=_env(ahead_of_time))
        assert done.returncode == 0, done.stderr[-2000:]
        return out, done.stdout.strip()

    (ahead, said), (jitted, jit_said) = fly(True), fly(False)
    assert said == "ahead of time False"
    assert jit_said == "numba's JIT True"
    assert _same_files(ahead, jitted) == []


WRONG_TYPES = """
import sys
from sitl_common.jit import CompiledStep
from sitl_common.quaternions import euler_kernel
step = CompiledStep(euler_kernel)
print(step.warm_up((1.0, 0.0, 0.0, 0.0)))
for wrong in ([1.0, 0.0, 0.0, 0.0], (1.0, 0.0, 0.0), None):
    try:
        step.exact(wrong)
    except (TypeError, ValueError) as exc:
        print(type(exc).__name__)
print("numba" in sys.modules)
print(step((0.5, 0.5, 0.5, 0.5)))  # through __call__: the module's answer
print(euler_kernel((1, 0, 0, 0)), "numba" in sys.modules)  # ints: not built, numba compiles
"""


def test_a_call_of_other_types_raises_as_the_jit_does_or_falls_back_to_numba(
        built: Path) -> None:
    """The module's entry point given a list, a short tuple or None raises TypeError, as the
    JIT's does (numba's own ahead-of-time wrappers crashed there,
    aot._exceptions_found_by_value); a kernel called with types the module lacks starts numba
    and runs its answer."""
    done = subprocess.run([sys.executable, "-c", WRONG_TYPES], cwd=ROOT, capture_output=True,
                          text=True, timeout=600, env=_env(True))
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.split("\n")
    assert lines[:5] == ["(0.0, 0.0, 0.0)", "TypeError", "TypeError", "TypeError", "False"]
    assert lines[6] == "(0.0, 0.0, 0.0) True"


def test_a_module_of_other_installs_or_one_that_does_not_load_is_not_used(
        built: Path, tmp_path: Path) -> None:
    """The module copied into another kernel cache, where it loads; its index stamped with
    other installs of numba, llvmlite and numpy, it is refused; a module file that is no
    extension (a broken copy) is refused too, and a kernel call there flies on the JIT."""
    elsewhere = tmp_path / jit.sources_fingerprint() / "aot" / built.name
    shutil.copytree(built, elsewhere)
    env = {**_env(True), "NUMBA_CACHE_DIR": str(tmp_path)}
    probe = ("from sitl_common import aot, jit; print(aot.load() is not None); "
             "print(jit.hypot(3.0, 4.0), jit.compiled_by())")

    def loads() -> list[str]:
        done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True,
                              text=True, timeout=300, env=env)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip().split("\n")

    assert loads() == ["True", "5.0 ahead of time"]  # the copy loads: what follows refuses it
    index_path = elsewhere / aot.INDEX
    index = marshal.loads(index_path.read_bytes())
    index_path.write_bytes(marshal.dumps({**index, "stamp": (("elsewhere", 1, 2),) * 3}))
    assert loads() == ["False", "5.0 numba's JIT"]
    index_path.write_bytes(marshal.dumps(index))
    (module,) = elsewhere.glob(f"{aot.MODULE}*")
    module.write_bytes(b"not an extension module")
    assert loads() == ["False", "5.0 numba's JIT"]


def test_without_a_c_compiler_the_build_is_refused_in_one_line(tmp_path: Path) -> None:
    """No working C compiler (CC and CXX fail): ``sitl kernels`` says why in one line and exits
    1, before flying its exercise flights, and leaves no module (the JIT then flies, as
    ``sitl run`` says when its own build fails the same way)."""
    env = {**_env(True), "NUMBA_CACHE_DIR": str(tmp_path), "CC": "/bin/false",
           "CXX": "/bin/false"}
    done = subprocess.run([sys.executable, "-m", "sitl.cli", "kernels"], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 1, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("sitl: kernels:")]
    assert len(lines) == 1 and "not built ahead of time (RuntimeError: " in lines[0], done.stderr
    assert "numba's JIT" in lines[0] and "Traceback" not in done.stderr
    assert not list(tmp_path.rglob(aot.INDEX))
