"""The per-step kernels' compiler switch: numba when it is on, plain Python when it is off.

The scalar kernels of the physics, the controllers and the trajectory spline
(``plant/rigid_body.py``, ``autopilot/control/``, ``autopilot/navigation/trajectory.py``) are
written in one style that CPython runs and numba compiles unchanged: functions of floats, tuples
of floats and named records (:func:`new_record`: a step's memory and constants, a disturbance's
terms) that return tuples, no objects, no generators. A step kernel (the controller's tick, the
plant's physics step) is called through a :class:`CompiledStep`, which owns its warm-up and
dispatch (DESIGN.md, "Compiled code"). With the
JIT (the default) each is compiled once and cached on disk (``__pycache__``, numba's
``cache=True``), so a process pays the compile once per source change and then only loads it.
``SITL_JIT=0`` in the environment runs the same source in CPython (the reference: tests run the
kernels both ways and hold them equal bit for bit).

Two operations differ between CPython and LLVM in the last bit, and the kernels avoid them so the
compiled flight is today's flight exactly:

* ``x ** 2``: CPython calls libm ``pow`` (not always ``x * x``), numba multiplies. Kernels call
  :func:`square`, which is libm ``pow`` in both.
* ``math.hypot``: CPython 3.11 has its own algorithm, libm another. Kernels call :func:`hypot`,
  CPython's algorithm written out.

numba is compiled with fastmath off, so the other operations (``+ - * /``, ``sqrt``, ``sin``,
``atan2``, ``pow`` with a non-constant exponent, float ``%``) are the same IEEE operations in
the same order as CPython's.

When the kernels are built ahead of time (:mod:`sitl_common.aot`: ``sitl kernels``, or a first
``sitl run``), a kernel's call is answered by that module's compiled function for its
arguments' types, and numba is not imported at all; only a call of types the module lacks
starts it (:meth:`_Kernel.__call__`). Otherwise numba is imported at the first call of a
kernel, not at import: a process that never steps a vehicle (``sitl fly``'s parent, which
only checks the files, ``sitl report``, the ground-station tools) does not pay for it. The HSMO
controller (when built) and the simulation loop (when it starts, :class:`plant.loop.Simulation`;
the plant process before it waits for the autopilot) call their kernels once, so that loading
or compiling them happens before the first step, not while a free-running plant's clock runs.

What it costs at start-up, per process that flies, and what it buys: ``scripts/benchmark.py``'s
in-process section measures the numba import, the time from the interpreter's start to the
first step with and without ``SITL_JIT``, the first-ever compile (once per change of the kernel
sources) and a step of the in-process loop either way (the committed figures:
``docs/benchmark/latest.txt``). The JIT pays for itself within seconds of simulated flight; it
is on by default.

The compiled kernels are cached in ``__pycache__/kernels-<hash>`` next to this file, the hash
of every kernel source (:func:`sources_fingerprint`): numba itself only notices a change of the
cached function's own file. A cached kernel is loaded without numba's target refresh
(:func:`_lean_cache_loads`): of numba's start-up, only its import and the set-up of its
runtime (NRT) remain on the way to a first step.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Any, TypeVar, cast

from sitl_common import aot
from sitl_common.imports import without

F = TypeVar("F", bound=Callable[..., Any])

ENABLED = os.environ.get("SITL_JIT", "1").strip().lower() not in ("0", "false", "no", "off")

_PACKAGES = Path(__file__).resolve().parents[1]
# Where kernels live (and what they call), folders and files: a change to any file here
# recompiles every kernel.
KERNEL_SOURCES = ("autopilot/control", "autopilot/navigation", "plant", "sitl_common",
                  "autopilot/battery.py", "autopilot/commander/failure_detector.py",
                  "sitl/floor.py", "sitl/segments.py")
KEPT_CACHES = 3  # cache folders of earlier sources kept beside the current one (branch switches)


def sources_fingerprint() -> str:
    """A hash of every kernel source file. numba's own cache is invalidated only when the file
    of the cached function changes, not when a kernel it calls (in another file) does: a cached
    ``hsmo_step`` would keep an old ``observer_step`` compiled in. The cache folder is named by
    this hash instead, so any edit of a kernel source recompiles."""
    digest = hashlib.sha256()
    for source in KERNEL_SOURCES:
        place = _PACKAGES / source
        for path in ([place] if place.suffix == ".py" else sorted(place.glob("*.py"))):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """This source's kernel cache: ``$NUMBA_CACHE_DIR/<hash>`` if the user set one, else
    ``sitl_common/__pycache__/kernels-<hash>`` (earlier sources' folders beyond KEPT_CACHES are
    removed)."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user) / sources_fingerprint()
    base = Path(__file__).resolve().parent / "__pycache__"
    here = base / f"kernels-{sources_fingerprint()}"
    try:
        old = sorted((p for p in base.glob("kernels-*") if p != here),
                     key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        old = []
    for stale in old[KEPT_CACHES:]:
        shutil.rmtree(stale, ignore_errors=True)
    return here


def square(x: float) -> float:
    """``x ** 2`` as CPython computes it (libm ``pow``, which rounds differently from
    ``x * x`` once in about a thousand values): the compiled kernels call the same ``pow``."""
    return x ** 2


_numba: Any = None  # the numba module, once a kernel has been called (with the JIT on)
# What is said before the first-ever compile (a step kernel not in the cache: a new install,
# or a changed kernel source; _say_if_compiling). Its length depends on the machine's load
# (scripts/benchmark.py measures it: docs/speed.md), so the note gives no figure.
COMPILE_NOTE = ("compiling flight kernels, once (seconds to tens of seconds, with the machine's "
                "load)")
_program: str | None = None  # who says the first compile is coming (announce_compiling)
_said = False  # the note is said once a process


def announce_compiling(program: str) -> None:
    """Have ``program`` (``sitl``, ``plant``, ``autopilot``: the commands a user runs) say on
    stderr, before it compiles, that its first kernel call will compile them (an empty kernel
    cache), so that a first run's wait is not silent. A library caller stays quiet."""
    global _program
    _program = program


def _say_if_compiling(kernel: Any) -> None:
    """The note of :func:`announce_compiling` (once), when the cache holds nothing of
    ``kernel`` (a :class:`_Kernel` or numba dispatcher about to be called for the first time:
    numba's index file of it, ``*.nbi``, is missing, so numba compiles it). Asked of each step
    kernel, not of the cache as a whole: the plant and the autopilot started together share
    one cache, and the one that finds the other's first kernels there still compiles its own."""
    global _said
    if _program is None or _said:
        return
    dispatcher = getattr(kernel, "dispatcher", None) or kernel
    index = getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None),
                    "_index_path", None)
    if index is None or os.path.exists(index):
        return
    _said = True
    print(f"{_program}: {COMPILE_NOTE}; cached in {_numba.config.CACHE_DIR}", file=sys.stderr,
          flush=True)


NUMBA_CONFIG = ".numba_config.yaml"  # numba's own configuration file, read from the cwd


def _start_numba() -> Any:
    """Import numba (0.08-0.3 s) and teach it :func:`square` as libm ``pow``. Done at the first
    call of a kernel, not at import: a process that never steps a vehicle (``sitl fly``'s parent,
    ``sitl report``, ``sitl paper-table``) does not pay for it. numba imports PyYAML for its
    configuration file (:data:`NUMBA_CONFIG`, in the working directory), whether there is one
    or not: without one, it is imported without PyYAML (:func:`sitl_common.imports.without`;
    7 ms of the autopilot's start-up)."""
    global _numba
    if _numba is not None:
        return _numba
    with without("yaml", skip=not os.path.isfile(NUMBA_CONFIG)):
        import numba
    from llvmlite import ir
    from numba.extending import intrinsic, overload

    numba.config.CACHE_DIR = str(cache_dir())  # type: ignore[attr-defined]

    @intrinsic
    def _libm_pow(typingctx: Any, x: Any, y: Any) -> tuple[Any, Callable[..., Any]]:
        """libm ``pow`` declared ``nobuiltin``, so LLVM calls it instead of folding
        pow(x, 2.0) into x * x."""
        signature = numba.types.float64(numba.types.float64, numba.types.float64)

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            function = builder.module.globals.get("pow")
            if function is None:
                double = ir.DoubleType()
                function = ir.Function(builder.module, ir.FunctionType(double, [double, double]),
                                       name="pow")
                function.attributes.add("nobuiltin")
            return builder.call(function, args)

        return signature, codegen

    @overload(square)
    def _square_compiled(x):  # type: ignore[no-untyped-def]  # numba wants the lambda's params
        # (annotations included); the intrinsic's typing context is numba's to pass
        return lambda x: _libm_pow(x, 2.0)  # type: ignore[call-arg]

    _numba = numba
    return numba


class _Kernel:
    """A kernel before numba is started: the first call of any kernel starts numba, makes every
    kernel a numba dispatcher (nopython, fastmath off, cached on disk) and puts the dispatchers
    in place of these stand-ins in every module's namespace, so that kernels calling kernels
    compile and later calls go straight to numba."""

    made: list[_Kernel] = []

    def __init__(self, function: Callable[..., Any]) -> None:
        self.py_func = function
        self.name = aot.kernel_name(function)  # how the ahead-of-time module names it
        self._by_types: dict[tuple[type, ...], Callable[..., Any]] = {}  # ahead_of_time's
        self.dispatcher: Any = None
        self.__name__ = function.__name__
        self.__doc__ = function.__doc__
        self.__wrapped__ = function
        _Kernel.made.append(self)

    def compiled(self) -> Any:
        if self.dispatcher is None:
            self.dispatcher = _njit(self.py_func)
        return self.dispatcher

    def __call__(self, *args: Any) -> Any:
        if _numba is None:
            ahead = self.ahead_of_time(args)
            if ahead is not None:
                return ahead(*args)
            start()
            _say_if_compiling(self)
            with _no_blas_check():  # numba sets up its targets at this first compile or load
                return self.compiled()(*args)
        return self.compiled()(*args)

    def ahead_of_time(self, args: tuple[Any, ...]) -> Callable[..., Any] | None:
        """The ahead-of-time compiled specialization for ``args``' types
        (:mod:`sitl_common.aot`), if the module is built and holds it, else None (asked only
        while numba has not started). A call of scalars alone is matched by their Python types
        once that has been worked out (0.4 us a call instead of 1)."""
        types = tuple(map(type, args))
        known = self._by_types.get(types)
        if known is not None:
            return known
        table = _ahead_of_time_table()
        specializations = table.get(self.name) if table else None
        if specializations is None:
            return None
        function = specializations.get(aot.arguments_key(args))
        if function is not None and aot.SCALARS.keys() >= set(types):
            self._by_types[types] = function
        return function


_aot_table: aot.Table | None = None
_aot_loaded = False


def _ahead_of_time_table() -> aot.Table | None:
    """:func:`sitl_common.aot.load`, once a process."""
    global _aot_table, _aot_loaded
    if not _aot_loaded:
        _aot_loaded = True
        _aot_table = aot.load()
    return _aot_table


def start() -> None:
    """Start numba now, and make every kernel a numba dispatcher (what the first call of a
    kernel does when no ahead-of-time specialization answers it)."""
    if _numba is None:
        _start_numba()
        _swap_in_dispatchers()


_dispatchers: list[Any] = []  # every numba dispatcher made here (_njit), for compiled_any


def _njit(function: Callable[..., Any]) -> Any:
    """``function`` as a numba dispatcher: nopython, fastmath off, cached on disk, its cached
    specializations loaded without numba's refresh (:func:`_lean_cache_loads`)."""
    dispatcher = _numba.njit(cache=True, fastmath=False)(function)
    _lean_cache_loads(dispatcher)
    _dispatchers.append(dispatcher)
    return dispatcher


def compiled_any() -> bool:
    """Whether this process compiled a kernel (found it missing from the cache: numba's cache
    misses), rather than only loading them; False with ``SITL_JIT=0`` or before numba starts."""
    return any(d.stats.cache_misses for d in _dispatchers)


def compiled_by() -> str:
    """Which code ran this process's kernels, for its closing line: the ahead-of-time module
    (:mod:`sitl_common.aot`), numba's JIT (from its cache or compiled), or CPython."""
    if not ENABLED:
        return "CPython (SITL_JIT=0)"
    if _numba is not None:
        return ("ahead of time, then numba's JIT (a call of types the module lacks)"
                if _aot_table else "numba's JIT")
    return "ahead of time" if _aot_table else "none called"


def _lean_cache_loads(dispatcher: Any) -> None:
    """Have ``dispatcher`` load a cached specialization without refreshing numba's target first.

    numba's cache refreshes the target context before every load (``Cache.load_overload``). At
    the first load in a process that imports some 75 of numba's modules of typing and lowering
    rules (arrays, dicts, sets, random numbers, datetimes, linear algebra...) and installs
    them: 0.06 s of the autopilot's start-up, two thirds of its warm-up. A loaded kernel uses
    none of them: it is machine code, called through the dispatcher's type dispatch, and needs
    of the runtime only numba's NRT, which is initialised here as the refresh would. numba
    refreshes by itself wherever the rules are used, at every compile (the compiler's first
    step) and at the first lookup of a lowering rule, so a kernel compiled later (an empty
    cache, arguments of new types) compiles exactly as before. The kernels' vocabulary (floats,
    tuples, records; no strings, hashes or parallel loops, whose registries add symbols of
    their own) links against what numba sets up when it starts. A numba whose cache lacks the
    methods used here keeps its own load."""
    cache: Any = getattr(dispatcher, "_cache", None)
    load = getattr(cache, "_load_overload", None)
    guard = getattr(cache, "_guard_against_spurious_io_errors", None)
    if load is None or guard is None:
        return
    from numba.core.runtime.nrt import rtsys

    def load_overload(sig: Any, target_context: Any) -> Any:
        rtsys.initialize(target_context)
        with guard():
            return load(sig, target_context)
        return None  # what numba's returns when the guard swallowed an I/O error

    cache.load_overload = load_overload


@contextmanager
def _no_blas_check() -> Iterator[None]:
    """While numba sets up its compiler (at the first kernel it compiles or loads from the
    cache), its ``numpy.linalg`` support checks for a BLAS by importing ``scipy.linalg``: 0.1 s
    of a process's start-up (0.3 s on a loaded machine), a fifth of the autopilot's budget. The
    kernels use no linear algebra, so for that moment the import is made to fail (``None`` in
    ``sys.modules`` stops an import, as the import system documents), and numba notes that it
    has no BLAS. The block is lifted at once: ``scipy.linalg`` imports as usual afterwards."""
    with without("scipy.linalg.cython_blas"):
        yield


def _swap_in_dispatchers() -> None:
    """Every module attribute that is a :class:`_Kernel` becomes its numba dispatcher. The
    namespaces that hold none (numpy's, numba's, the standard library's: most of some 28,000
    names in the autopilot) are told apart by ids, without a Python step per name (2 ms instead
    of 4 of the autopilot's start-up)."""
    for kernel_ in _Kernel.made:
        kernel_.compiled()
    stand_ins = {id(kernel_) for kernel_ in _Kernel.made}
    for module in list(sys.modules.values()):
        namespace = getattr(module, "__dict__", None)
        if not isinstance(namespace, dict) or stand_ins.isdisjoint(map(id, namespace.values())):
            continue
        for name, value in list(namespace.items()):
            if type(value) is _Kernel:
                namespace[name] = value.dispatcher


def kernel(function: F) -> F:
    """With the JIT (the default): ``function`` compiled by numba when a kernel is first called
    (:class:`_Kernel`); with ``SITL_JIT=0`` the function itself, run by CPython."""
    if not ENABLED:
        return function
    if _numba is not None:
        return cast(F, _njit(function))
    return cast(F, _Kernel(function))  # a stand-in with the function's call signature


def entry_point(kernel: Callable[..., Any], *example: Any) -> Callable[..., Any]:
    """The compiled specialization of ``kernel`` for arguments of ``example``'s types, called
    without type dispatch; ``kernel`` itself if it is not compiled (``SITL_JIT=0``) or has no
    specialization for them yet (:meth:`CompiledStep.warm_up` calls it first)."""
    if _numba is None and isinstance(kernel, _Kernel):  # an ahead-of-time module answered
        return kernel.ahead_of_time(example) or kernel
    dispatcher: Any = getattr(kernel, "dispatcher", None) or kernel  # a jit._Kernel stand-in
    overloads = getattr(dispatcher, "overloads", None)
    if not overloads:
        return kernel
    compiled = overloads.get(tuple(dispatcher.typeof_pyval(a) for a in example))
    return getattr(compiled, "entry_point", None) or kernel


class CompiledStep:
    """A kernel called every step with arguments of the same types (the controller's tick, the
    plant's physics step, the trajectory's sample): warm-up and dispatch in one place.

    :meth:`warm_up` calls the kernel once with example arguments, so compiling it or loading it
    from the cache happens then, not at the first step, and keeps the compiled specialization
    for those argument types. A numba dispatcher works out the types of its arguments on every
    call to pick the specialization (for the controller's tick 0.5 us of a 1.5 us call, for the
    plant's physics step 0.4 of 1.1 us); calling it through :func:`entry_point` is the same
    compiled code without that. The entry point converts each argument to the type it was
    compiled for (an int to a float, as the kernel's float arithmetic would) and raises
    TypeError for one it cannot convert (a list where a tuple of floats was compiled): such a
    call goes to the dispatcher, which compiles for it, so any argument works as before. With
    ``SITL_JIT=0`` the step is the Python function itself.

    :attr:`exact` is the entry point itself (the Python function with ``SITL_JIT=0``), for glue
    whose arguments have the warm-up's types by construction (the plant's own state): the same
    call without :meth:`__call__`'s Python frame (0.13 us) and without the fallback.

    ``result``: a named tuple type the kernel's tuple is returned as (a kernel returns plain
    tuples). It is built by ``tuple.__new__``, as the named tuple's own ``__new__`` does
    without the Python call around it (that call costs about as much again, 0.2 us a step)."""

    def __init__(self, kernel: Callable[..., Any], result: type[tuple[Any, ...]] | None = None
                 ) -> None:
        self.kernel = kernel
        self.exact = kernel  # the specialization's entry point, once warmed up
        self._result = result

    def warm_up(self, *example: Any) -> Any:
        """The kernel's answer for ``example`` (compiling or loading it first; a compile is
        said, :func:`announce_compiling`, and numba's BLAS check skipped, :func:`_no_blas_check`,
        whichever step kernel it comes at)."""
        if _numba is None:  # this call starts numba
            result = self.kernel(*example)
        else:
            _say_if_compiling(self.kernel)
            with _no_blas_check():
                result = self.kernel(*example)
        self.exact = entry_point(self.kernel, *example)
        return result

    def __call__(self, *args: Any) -> Any:
        call = self.exact
        if call is self.kernel:
            out = call(*args)
        else:
            try:
                out = call(*args)
            except TypeError:  # an argument of another type than the warm-up's: dispatch it
                out = self.kernel(*args)
        return out if self._result is None else tuple.__new__(self._result, out)


def new_record(dtype: Any, count: int = 1) -> Any:
    """``count`` zeroed records of the numpy structured ``dtype`` (a kernel's memory or
    constants: one; the terms of a disturbance: any number), as a sequence: a kernel takes it
    and reads and writes the records' fields by name, in place (``memory[0].last_t``). With the
    JIT, a numpy record array: numba passes an array to compiled code as a pointer (0.1 us a
    call), where a bare record costs it 0.8 us (numpy's buffer protocol). With ``SITL_JIT=0``,
    :class:`PlainRecord`: CPython then runs the kernel on the Python numbers it always did (on
    numpy's scalars it is ten times slower). :func:`clear_record` zeroes it again."""
    if not ENABLED:
        return PlainRecord(dtype, count)
    import numpy as np

    return np.zeros(count, dtype).view(np.recarray)


class PlainRecord(list):  # type: ignore[type-arg]  # of SimpleNamespace
    """:func:`new_record` with ``SITL_JIT=0``: a list of namespaces with ``dtype``'s fields,
    each a Python bool, int or float, or (nested) lists of them for an array field."""

    def __init__(self, dtype: Any, count: int = 1) -> None:
        super().__init__([None] * count)
        self.dtype = dtype
        self.clear()

    def clear(self) -> None:
        fields = self.dtype.fields
        for i in range(len(self)):
            self[i] = SimpleNamespace(**{name: self._zero(fields[name][0]) for name in fields})

    @staticmethod
    def _zero(field: Any) -> Any:
        zero: Any = {"b": False, "i": 0}.get(field.base.kind, 0.0)
        for n in reversed(field.shape):
            zero = [copy.copy(zero) for _ in range(n)]
        return zero


def clear_record(record: Any) -> None:
    """Every field of ``record`` (:func:`new_record`) zero again."""
    if isinstance(record, PlainRecord):
        record.clear()
    else:
        record[...] = 0


@kernel
def _two_product(x: float, y: float) -> tuple[float, float]:
    """x * y as hi + lo exactly (Dekker's split: the same hi and lo as an fma gives)."""
    c = 134217729.0  # 2**27 + 1
    t = c * x
    hx = t - (t - x)
    tx = x - hx
    t = c * y
    hy = t - (t - y)
    ty = y - hy
    hi = x * y
    return hi, (((hx * hy - hi) + hx * ty) + tx * hy) + tx * ty


@kernel
def _fast_two_sum(a: float, b: float) -> tuple[float, float]:
    """a + b as hi + lo exactly, for |a| >= |b|."""
    hi = a + b
    return hi, b - (hi - a)


@kernel
def hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` as CPython 3.10+ computes it (Modules/mathmodule.c, vector_norm:
    power-of-two scaling, exact squares, compensated sum, a corrected square root), so that a
    kernel gives the same bits compiled and in CPython; libm's ``hypot``, which numba calls,
    rounds differently now and then. Subnormal inputs (below 2**-1022) take a plain square root."""
    x, y = abs(x), abs(y)
    if math.isinf(x) or math.isinf(y):
        return math.inf
    if math.isnan(x) or math.isnan(y):
        return math.nan
    top = x if x > y else y
    if top == 0.0:
        return top
    exponent = math.frexp(top)[1]
    if exponent < -1021:
        return math.sqrt(x * x + y * y)
    scale = math.ldexp(1.0, -exponent)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x * scale, y * scale):
        hi, lo = _two_product(v, v)
        csum, low = _fast_two_sum(csum, hi)
        frac1 += lo
        frac2 += low
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    csum, low = _fast_two_sum(csum, hi)
    frac1 += lo
    frac2 += low
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale
