"""The per-step kernels' compiler switch: numba when it is on, plain Python when it is off.

The scalar kernels of the physics and the controllers (``plant/rigid_body.py``,
``autopilot/control/``) are written in one style that CPython runs and numba compiles unchanged:
functions of floats and tuples of floats that return tuples, no objects, no generators. With the
JIT (the default) each is compiled once and cached on disk (``__pycache__``, numba's
``cache=True``), so a process pays the compile once per source change and then only loads it.
``SITL_JIT=0`` in the environment runs the same source in CPython (the reference: tests run the
kernels both ways and hold them equal bit for bit).

Two operations differ between CPython and LLVM in the last bit, and the kernels avoid them so the
compiled flight is today's flight exactly:

* ``x ** 2``: CPython calls libm ``pow`` (not always ``x * x``), numba multiplies. Kernels call
  :func:`square`, which is libm ``pow`` in both.
* ``math.hypot``: CPython 3.11 has its own algorithm. Kernels use ``sqrt(x * x + y * y)``.

numba is compiled with fastmath off, so the other operations (``+ - * /``, ``sqrt``, ``sin``,
``atan2``, ``pow`` with a non-constant exponent, float ``%``) are the same IEEE operations in
the same order as CPython's.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

ENABLED = os.environ.get("SITL_JIT", "1").strip().lower() not in ("0", "false", "no", "off")


def square(x: float) -> float:
    """``x ** 2`` as CPython computes it (libm ``pow``, which rounds differently from
    ``x * x`` once in about a thousand values): the compiled kernels call the same ``pow``."""
    return x ** 2


if ENABLED:
    import numba
    from llvmlite import ir
    from numba.extending import intrinsic, overload

    @intrinsic
    def _libm_pow(typingctx, x, y):  # type: ignore[no-untyped-def]  # numba's signature
        """libm ``pow`` declared ``nobuiltin``, so LLVM calls it instead of folding
        pow(x, 2.0) into x * x."""
        signature = numba.types.float64(numba.types.float64, numba.types.float64)

        def codegen(context, builder, sig, args):  # type: ignore[no-untyped-def]
            function = builder.module.globals.get("pow")
            if function is None:
                double = ir.DoubleType()
                function = ir.Function(builder.module, ir.FunctionType(double, [double, double]),
                                       name="pow")
                function.attributes.add("nobuiltin")
            return builder.call(function, args)

        return signature, codegen

    @overload(square)
    def _square_compiled(x):  # type: ignore[no-untyped-def]  # numba's overload signature
        return lambda x: _libm_pow(x, 2.0)

    def kernel(function: F) -> F:
        """Compile ``function`` with numba (nopython, fastmath off, cached on disk)."""
        return numba.njit(cache=True, fastmath=False)(function)  # type: ignore[return-value]

else:

    def kernel(function: F) -> F:
        """``SITL_JIT=0``: the kernel runs as written, in CPython."""
        return function


def python_version(function: Callable[..., Any]) -> Callable[..., Any]:
    """The uncompiled source of a kernel (itself when the JIT is off), for tests that hold the
    two equal."""
    return getattr(function, "py_func", function)
