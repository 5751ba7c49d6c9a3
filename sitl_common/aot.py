"""The flight kernels compiled ahead of time: one extension module, loaded without numba.

A process that flies pays for numba before its first step: its import, its runtime and the load
of the cached kernels (about 0.1 s of the autopilot's 0.3 s start-up, issue 24). The kernels it
calls are the same every time: the cached machine code of :mod:`sitl_common.jit`. :func:`build`
compiles them once more, with numba's ahead-of-time compiler (``numba.pycc``), into one
extension module beside the JIT's cache (``<kernel cache>/aot/<tag>/``, so a change of any
kernel source leaves it behind with the cache). A process then imports that module (under a
millisecond) and calls its functions in place of numba's, importing numba only when a kernel is
called with arguments of types the module was not built for (:class:`sitl_common.jit._Kernel`).

Which specializations are built: every one the JIT compiled while :func:`build` flew the
compiled floor (``sitl/floor.py``, the benchmark's yardstick) and a set of short flights in this
process (:data:`EXERCISES`: the controllers, estimators and airframes a flight can combine, with
and without wind), the plant's and the autopilot's step kernels included, exported under their
numba signatures. A call is matched to one by the types of its
arguments (:func:`arguments_key`), as numba's dispatcher matches them, so an AOT call runs the
specialization the JIT would have run. The code is numba's compile of the same source with the
same options (fastmath off), for a generic x86-64 (the JIT compiles for the host CPU); the
flights are the same bit for bit (``tests/flight/test_aot.py``).

Who builds: ``sitl kernels`` (once; ``--check`` says whether it is built, ``--force`` builds it
again), and ``sitl run``, ``sitl fly``, ``sitl sweep`` and ``sitl paper-table`` before they fly,
when it is missing (said on stderr; a build that fails is said in one line and the JIT flies).
The plant and the autopilot only load it. ``SITL_AOT=0`` ignores it (the JIT's cache alone).
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import marshal
import os
import sys
import time
from array import array
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ENABLED = os.environ.get("SITL_AOT", "1").strip().lower() not in ("0", "false", "no", "off")
MODULE = "flight_kernels"  # each build's module is flight_kernels_<pid>_<ns> (its PyInit_ name)
INDEX = "index.marshal"  # export name -> (kernel name, arguments key); the module; the stamp
ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "missions" / "scenarios"
# The short flights build() flies so that the JIT compiles every specialization a flight calls:
# (scenario, controller, estimator, wind file or None). In-process flights run the plant's and
# the autopilot's classes, their warm-ups and the compiled segments, as the pair's processes do.
EXERCISES: tuple[tuple[str, str, str, str | None], ...] = (
    ("zhao2020_sec4.toml", "composite", "truth", None),
    ("zhao2020_sec4.toml", "traditional", "ekf", None),
    ("zhao2020_sec4.toml", "pid", "ekf", "dryden_light.toml"),
    ("px4_quad_x_spiral.toml", "composite", "ekf", None),
    ("zhao2020_sec4_sensors250.toml", "composite", "truth", None),
)
EXERCISE_SECONDS = 1.0

Key = Any  # an arguments key: nested tuples of str, int, bool and numpy dtype descriptions


def directory() -> Path:
    """Where this kernel source's module lives for this Python, numba and numpy: ``aot/<Python's
    extension tag>-<their installs' stamp>`` in the JIT's cache folder (two virtual
    environments on one checkout keep a module each, as numba's cache keeps their JIT's kernels
    apart)."""
    import hashlib

    from sitl_common.jit import cache_dir

    tag = importlib.machinery.EXTENSION_SUFFIXES[0].strip(".").removesuffix(".so")
    stamp = hashlib.sha256(repr(_stamp()).encode()).hexdigest()[:8]
    return cache_dir() / "aot" / f"{tag}-{stamp}"


STAMPED = ("numba", "llvmlite", "numpy")  # the installs a module is built with and for


def _stamp() -> tuple[tuple[str, int, int] | None, ...]:
    """Each of :data:`STAMPED`'s installed ``__init__.py`` (path, size, mtime), found without
    importing it: a module built with another numba (whose JIT the module must equal) or
    against another numpy (whose C API it was compiled for) is not loaded."""
    stamps: list[tuple[str, int, int] | None] = []
    for name in STAMPED:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            stamps.append(None)
            continue
        stat = os.stat(spec.origin)
        stamps.append((spec.origin, stat.st_size, stat.st_mtime_ns))
    return tuple(stamps)


# ----- matching a call to an exported specialization, without numba -----

# Scalar types whose key is their type alone (a Python int's depends on its size, so it is not
# here): a call of these alone is matched once per kernel and types (jit._Kernel.ahead_of_time).
SCALARS: dict[type, str] = {float: "float64", bool: "bool", type(None): "none"}
_NDARRAYS: tuple[type, ...] = ()  # numpy's array types numba types as its Array
_dtype_keys: dict[int, tuple[Any, Key]] = {}  # id(dtype) -> (the dtype, kept alive; its key)


def _numpy_types() -> None:
    """numpy's scalar and array types in the tables of :func:`value_key` (numpy is imported by
    then: a process that flies has it)."""
    global _NDARRAYS
    import numpy as np

    SCALARS.update({np.float64: "float64", np.float32: "float32", np.bool_: "bool",
                    np.int64: "int64", np.int32: "int32"})
    _NDARRAYS = (np.ndarray, np.recarray)


def _typecode_dtype(typecode: str) -> Any:
    import numpy as np

    return np.dtype(typecode)


def dtype_key(dtype: Any) -> Key:
    """A numpy dtype as a key: its fields, offsets and size (a record array's dtype and numba's
    ``as_dtype`` of its Record type have the same)."""
    return (str(dtype.descr), dtype.itemsize)


def _buffer_key(kind: str, dtype: Any, ndim: int, layout: str, mutable: bool,
                aligned: bool) -> Key:
    known = _dtype_keys.get(id(dtype))
    if known is None or known[0] is not dtype:
        try:
            known = (dtype, dtype_key(dtype))
        except (ValueError, TypeError):  # a dtype numpy cannot describe (overlapping fields)
            return None
        _dtype_keys[id(dtype)] = known
    return ("buffer", kind, known[1], ndim, layout, mutable, aligned)


def value_key(value: Any) -> Key:
    """The type numba's ``typeof`` gives ``value``, as a key, for the kernels' vocabulary
    (floats, ints, bools, tuples of them, numpy arrays and records, ``array.array``); None for
    anything else (the call then goes to numba, which types it)."""
    kind = type(value)
    scalar = SCALARS.get(kind)
    if scalar is not None:
        return scalar
    if kind is int:
        return "int64" if -2 ** 63 <= value < 2 ** 63 else None
    if kind is tuple:
        return tuple(value_key(v) for v in value)
    if kind in _NDARRAYS:
        flags = value.flags
        layout = "C" if flags.c_contiguous else "F" if flags.f_contiguous else "A"
        dtype = value.dtype  # numba's Array is "unaligned" for a packed record's dtype only
        return _buffer_key("Array", dtype, value.ndim, layout, bool(flags.writeable),
                           dtype.fields is None or dtype.isalignedstruct)
    if kind is array:
        try:
            dtype = _typecode_dtype(value.typecode)
        except TypeError:  # array("u"): no numpy dtype
            return None
        return _buffer_key("PyArray", dtype, 1, "C", True, True)
    if not _NDARRAYS:  # numpy's types not in the tables yet (no module loaded)
        _numpy_types()
        return value_key(value)
    return None


def arguments_key(args: tuple[Any, ...]) -> Key:
    """A call's arguments as a key (:func:`value_key` of each)."""
    return tuple(value_key(a) for a in args)


def type_key(numba_type: Any) -> Key:
    """The key of a numba type (the build's side of :func:`value_key`); None if no argument of
    a kernel's vocabulary has it."""
    from numba.core import types
    from numba.np.numpy_support import as_dtype

    if isinstance(numba_type, types.BaseNamedTuple):
        return None  # value_key gives a tuple subclass none: such a call goes to numba
    if isinstance(numba_type, types.BaseTuple):
        keys = tuple(type_key(t) for t in numba_type.types)  # type: ignore[attr-defined]
        return None if None in keys else keys
    if type(numba_type) in (types.Array, types.PyArray):
        return ("buffer", type(numba_type).__name__, dtype_key(as_dtype(numba_type.dtype)),
                numba_type.ndim, numba_type.layout, numba_type.mutable, numba_type.aligned)
    name = str(numba_type)
    return name if name in ("float64", "float32", "bool", "int64", "int32", "none") else None


# ----- loading -----

Table = dict[str, dict[Key, Callable[..., Any]]]  # kernel name -> arguments key -> function


def kernel_name(function: Callable[..., Any]) -> str:
    """How the index names a kernel: its Python function's module and qualified name."""
    return f"{function.__module__}:{function.__qualname__}"


def _index(here: Path) -> dict[str, Any] | None:
    """The module's index, if the module is built there with the installs of :func:`_stamp`."""
    try:
        with open(here / INDEX, "rb") as f:
            index: dict[str, Any] = marshal.load(f)
    except (OSError, EOFError, ValueError, TypeError):
        return None
    if (not isinstance(index, dict) or index.get("stamp") != _stamp()
            or not (here / (str(index.get("module", "")) + _SUFFIX)).is_file()):
        return None
    return index


_SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]  # this Python's extension file ending


def load() -> Table | None:
    """The built module's functions by kernel and arguments key; None if it is not built for
    these kernel sources and installs, or does not load (``SITL_AOT=0``: None)."""
    if not ENABLED:
        return None
    here = directory()
    index = _index(here)
    if index is None:
        return None
    name = index["module"]  # named by its build: an index never pairs with another build's file
    try:
        spec = importlib.util.spec_from_file_location(name, here / (name + _SUFFIX))
        if spec is None or spec.loader is None:
            return None
        module = importlib.util.module_from_spec(spec)  # an extension's init runs here
        spec.loader.exec_module(module)
        functions = {export: getattr(module, export) for export in index["exports"]}
    except (ImportError, OSError, AttributeError):
        return None
    _numpy_types()
    table: Table = {}
    for export, (kernel, key) in index["exports"].items():
        table.setdefault(kernel, {})[key] = functions[export]
    return table


def built() -> bool:
    """Whether the module is built for these kernel sources and installs (and used: not
    ``SITL_AOT=0``)."""
    return ENABLED and _index(directory()) is not None


# ----- building -----

@contextmanager
def _exceptions_found_by_value() -> Iterator[None]:
    """numba's wrappers raise an argument's unboxing error (a list where a tuple was compiled)
    with ``PyExc_TypeError`` and its kind, which numba's JIT resolves to the exception objects
    themselves; in an ahead-of-time module the linker resolves those names to the C variables
    that hold them, and the wrapper raised the variable's address (a crash, not a TypeError).
    While the module is compiled, those names (``PyExc_*``, in ahead-of-time code only) are read
    through (loaded), as C code does."""
    from llvmlite import ir
    from numba.core import pythonapi

    original: Any = pythonapi.PythonAPI.get_c_object

    def get_c_object(self: Any, name: str) -> Any:
        if not (self.context.aot_mode and name.startswith("PyExc_")):
            return original(self, name)  # _Py_NoneStruct is the object itself: as numba has it
        module = self.builder.function.module
        variable = module.globals.get(name)
        if variable is None:
            variable = ir.GlobalVariable(module, self.pyobj, name=name)
        return self.builder.load(variable)

    pythonapi.PythonAPI.get_c_object = get_c_object  # type: ignore[method-assign]
    try:
        yield
    finally:
        pythonapi.PythonAPI.get_c_object = original  # type: ignore[method-assign]


def _exercise(say: Callable[[str], None]) -> None:
    """Fly :data:`EXERCISES` in this process, so the JIT compiles (or loads) every
    specialization they call."""
    from sitl.floor import fly_floor
    from sitl.simulate import fly_in_process
    from sitl_common.scenario import load_scenario

    say("flying the compiled floor (scripts/benchmark.py's yardstick) for 0.01 s")
    fly_floor(load_scenario(SCENARIOS / EXERCISES[0][0]), 0.01)
    for scenario, controller, estimator, wind in EXERCISES:
        say(f"flying {scenario} ({controller}, {estimator}"
            f"{', wind ' + wind if wind else ''}) for {EXERCISE_SECONDS:g} s")
        fly_in_process(SCENARIOS / scenario, None, controller, duration=EXERCISE_SECONDS,
                       estimator=estimator,
                       wind=ROOT / "missions" / "wind" / wind if wind else None)


def _exports() -> dict[str, tuple[Any, tuple[str, Key]]]:
    """Every specialization the JIT holds: export name -> (dispatcher and signature, (kernel
    name, arguments key)); a signature outside the kernels' vocabulary is left to the JIT."""
    from sitl_common import jit

    exports: dict[str, tuple[Any, tuple[str, Key]]] = {}
    for dispatcher in jit._dispatchers:
        for signature in dispatcher.signatures:
            key = tuple(type_key(t) for t in signature)
            if None in key:
                continue
            compiled = dispatcher.overloads[signature].signature
            exports[f"k{len(exports)}"] = ((dispatcher.py_func, compiled),
                                           (kernel_name(dispatcher.py_func), key))
    return exports


def build(say: Callable[[str], None] = lambda line: None) -> Path:
    """Compile the module for this kernel source (the module docstring) -> its folder. Under a
    file lock, so that processes started together build it once; a module already built for
    these sources is kept."""
    import shutil
    import tempfile

    here = directory()
    here.parent.mkdir(parents=True, exist_ok=True)
    with _locked(here):
        if built():
            return here
        started = time.perf_counter()
        from sitl_common import jit

        jit.start()
        with _quiet_pycc():
            pycc: Any = importlib.import_module("numba.pycc")
            module = f"{MODULE}_{os.getpid()}_{time.time_ns()}"
            compiler = pycc.CC(module)  # checks the C compiler first: no flights if there is none
        _exercise(say)
        exports = _exports()
        say(f"compiling {len(exports)} kernel specializations ahead of time")
        staging = Path(tempfile.mkdtemp(prefix="aot-", dir=here.parent))
        try:
            compiler.output_dir = str(staging)
            for export, ((function, signature), _) in exports.items():
                compiler.export(export, signature)(function)
            with _exceptions_found_by_value(), _quiet_pycc():
                compiler.compile()
            with open(staging / INDEX, "wb") as f:
                marshal.dump({"stamp": _stamp(), "module": module,
                              "exports": {name: entry for name, (_, entry) in exports.items()}},
                             f)
            os.chmod(staging, 0o755)  # mkdtemp's folder is its owner's alone
            shutil.rmtree(here, ignore_errors=True)
            os.replace(staging, here)
        finally:
            shutil.rmtree(staging, ignore_errors=True)  # a failed build's half (gone if moved)
        say(f"built in {time.perf_counter() - started:.1f} s: {here}")
    return here


@contextmanager
def _quiet_pycc() -> Iterator[None]:
    """numba.pycc announces its pending deprecation (numba's AOT successor is not released):
    the warning is its, not the user's."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module=r"numba\.pycc")
        warnings.filterwarnings("ignore", message=r".*pycc.*")
        yield


def remove() -> None:
    """Delete the built module (``sitl kernels --force`` builds it again), under the build's
    lock, so a build under way is not cut short."""
    import shutil

    here = directory()
    if not here.parent.is_dir():
        return
    with _locked(here):
        shutil.rmtree(here, ignore_errors=True)


@contextmanager
def _locked(here: Path) -> Iterator[None]:
    """The build's lock of the module folder ``here`` (a file beside it): one build or removal
    at a time, across processes."""
    import fcntl

    with open(here.parent / f"{here.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def build_if_missing(program: str) -> None:
    """What ``sitl run`` and ``sitl fly`` do before the pair starts: build the module if it is
    missing (with the JIT on and ``SITL_AOT`` not 0), saying so on stderr."""
    from sitl_common import jit

    if not (ENABLED and jit.ENABLED) or built():
        return
    print(f"{program}: building the flight kernels ahead of time, once (seconds to a minute); "
          "`sitl kernels` does it alone", file=sys.stderr, flush=True)
    try_build(program)


def try_build(program: str) -> bool:
    """:func:`build`, saying each step on stderr; a build that fails (no C compiler, no
    setuptools) is said in one line and the flights go on with numba's JIT -> built."""
    def say(line: str) -> None:
        print(f"{program}: kernels: {line}", file=sys.stderr, flush=True)

    try:
        build(say)
    except Exception as exc:  # noqa: BLE001 - any failure of the compiler toolchain
        reason = " ".join(str(exc).split())[:300]  # one line: numba's has conda's advice
        say(f"not built ahead of time ({type(exc).__name__}: {reason}); "
            "the processes use numba's JIT and its cache")
        return False
    return True
