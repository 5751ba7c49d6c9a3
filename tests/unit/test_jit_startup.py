"""Starting numba leaves SciPy alone: its BLAS check is skipped, and SciPy still imports; a cached
kernel loads without numba's target refresh; the first-ever compile is said."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sitl_common import jit

pytestmark = pytest.mark.io  # each check in a fresh interpreter

SCRIPT = """
import sys
from pathlib import Path
from sitl_common.jit import hypot
hypot(3.0, 4.0)  # the first kernel call: numba starts and sets up its targets
assert "scipy.linalg" not in sys.modules, "numba's BLAS check imported scipy.linalg"
from scipy.linalg import expm  # and it imports as usual afterwards
import numpy
assert expm(numpy.zeros((1, 1)))[0, 0] == 1.0
print("ok")
"""


@pytest.mark.skipif(not jit.ENABLED, reason="the JIT is off (SITL_JIT=0)")
def test_the_first_kernel_call_imports_no_scipy_and_scipy_still_imports() -> None:
    result = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                            env={**os.environ, "SITL_JIT": "1", "SITL_AOT": "0"}, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


ANNOUNCED = """
from sitl_common import jit
jit.announce_compiling("plant")
print(jit.hypot(3.0, 4.0))
"""


@pytest.mark.skipif(not jit.ENABLED, reason="the JIT is off (SITL_JIT=0)")
def test_the_first_compile_is_said_before_it_and_a_cached_start_says_nothing(
        tmp_path: Path) -> None:
    """An empty kernel cache: the command says it compiles, on stderr, before its first kernel
    runs; the next start finds the kernels cached and is quiet. A library caller that announced
    nothing is quiet either way."""
    env = {**os.environ, "SITL_JIT": "1", "SITL_AOT": "0", "NUMBA_CACHE_DIR": str(tmp_path)}

    def run(script: str) -> subprocess.CompletedProcess[str]:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env, timeout=300)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == "5.0"
        return done

    first = run(ANNOUNCED)
    assert f"plant: {jit.COMPILE_NOTE}" in first.stderr
    assert "compiling" not in run(ANNOUNCED).stderr  # cached now
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "another")
    assert "compiling" not in run(ANNOUNCED.replace('jit.announce_compiling("plant")', "")).stderr


LEAN = """
import sys
from sitl_common.jit import hypot
RULES = ("numba.np.linalg", "numba.cpython.randomimpl")  # imported only by numba's refresh
assert hypot(3.0, 4.0) == 5.0  # loaded from the cache
assert not [name for name in RULES if name in sys.modules], "the cache load refreshed numba"
assert hypot(3, 4) == 5.0  # arguments of new types: compiled, and the compiler refreshes
assert all(name in sys.modules for name in RULES), "a compile without numba's refresh"
print("ok")
"""


@pytest.mark.skipif(not jit.ENABLED, reason="the JIT is off (SITL_JIT=0)")
def test_a_cached_kernel_loads_without_numbas_refresh_and_a_compile_still_refreshes(
        tmp_path: Path) -> None:
    """A kernel in the cache is loaded without numba's target refresh (its typing and lowering
    rules, 0.06 s of the autopilot's start-up); a kernel compiled afterwards in the same process
    gets them, as numba's compiler refreshes first, and gives the same answer."""
    env = {**os.environ, "SITL_JIT": "1", "SITL_AOT": "0", "NUMBA_CACHE_DIR": str(tmp_path)}
    for script, out in (("from sitl_common.jit import hypot\nprint(hypot(3.0, 4.0))", "5.0"),
                        (LEAN, "ok")):
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env, timeout=300)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == out


KERNEL = """
from sitl_common import jit


@jit.kernel
def double(x: float) -> float:
    return 2.0 * x
"""

SECOND = """
from sitl_common import jit
import kern
jit.announce_compiling("autopilot")
assert jit.hypot(3.0, 4.0) == 5.0  # the first kernel, cached by the other process
print(jit.CompiledStep(kern.double).warm_up(1.5))  # a step kernel nobody compiled yet
"""


@pytest.mark.skipif(not jit.ENABLED, reason="the JIT is off (SITL_JIT=0)")
def test_a_process_that_finds_the_others_kernels_cached_still_says_it_compiles_its_own(
        tmp_path: Path) -> None:
    """The plant and the autopilot share one cache: the one that finds the other's first kernel
    there is told its own step kernel compiles, before it does; once cached, it is quiet."""
    (tmp_path / "kern.py").write_text(KERNEL)
    env = {**os.environ, "SITL_JIT": "1", "SITL_AOT": "0",
           "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "PYTHONPATH": os.pathsep.join(filter(None, [str(tmp_path),
                                                       os.environ.get("PYTHONPATH")]))}

    def run(script: str) -> str:
        done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env, timeout=300, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() in ("5.0", "3.0")
        return done.stderr

    assert f"plant: {jit.COMPILE_NOTE}" in run(ANNOUNCED)
    assert f"autopilot: {jit.COMPILE_NOTE}" in run(SECOND)
    assert "compiling" not in run(SECOND)  # all cached now


COMPILED = """
from sitl_common import jit
assert not jit.compiled_any()  # numba not started yet
assert jit.hypot(3.0, 4.0) == 5.0
print(jit.compiled_any())
"""


@pytest.mark.skipif(not jit.ENABLED, reason="the JIT is off (SITL_JIT=0)")
def test_compiled_any_tells_a_compile_from_a_cache_load(tmp_path: Path) -> None:
    """What the autopilot's start-up collection is decided on (``freeze_start_up``): a process
    that compiled its kernels (an empty cache) says so, one that loaded them does not."""
    env = {**os.environ, "SITL_JIT": "1", "SITL_AOT": "0", "NUMBA_CACHE_DIR": str(tmp_path)}
    said = [subprocess.run([sys.executable, "-c", COMPILED], capture_output=True, text=True,
                           env=env, timeout=300) for _ in range(2)]
    assert [done.returncode for done in said] == [0, 0], said[0].stderr + said[1].stderr
    assert [done.stdout.strip() for done in said] == ["True", "False"]


OPTIONAL = """
import sys
from sitl_common import frames, jit
jit.hypot(3.0, 4.0)  # numba started
print(sorted(name for name in ("yaml", "dateutil.parser") if name in sys.modules))
import yaml, dateutil.parser  # and both import as usual afterwards
print(dateutil.parser.parse("2020-01-02").day)
"""


@pytest.mark.skipif(not jit.ENABLED, reason="the JIT is off (SITL_JIT=0)")
@pytest.mark.parametrize("config", [False, True])
def test_numba_and_pymap3d_start_without_their_unused_optional_imports(
        tmp_path: Path, config: bool) -> None:
    """pymap3d starts without dateutil's parser and numba without PyYAML (unless there is a
    numba configuration file in the working directory, which numba then reads with it); both
    import as usual afterwards."""
    if config:
        (tmp_path / jit.NUMBA_CONFIG).write_text("# no settings\n")
    done = subprocess.run([sys.executable, "-c", OPTIONAL], capture_output=True, text=True,
                          env={**os.environ, "SITL_JIT": "1", "SITL_AOT": "0"}, timeout=300,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == [str(["yaml"] if config else []), "2"]
