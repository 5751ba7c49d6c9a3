"""Calling a compiled kernel every tick without numba's per-call type dispatch.

A numba dispatcher works out the types of its arguments on every call to pick the compiled
specialization for them (:mod:`sitl.common.jit`); for the controller's tick that is 0.5 us of
a 1.5 us call, for the trajectory spline's 0.2 of 0.4 us. The flight stack calls these kernels
with arguments of the same types every tick, so it can call the specialization's entry point
directly (:func:`entry_point`): the same compiled code. It converts each argument to the type
it was compiled for (an int to a float, as the kernel's float arithmetic would) and raises
TypeError for one it cannot convert (a list where a tuple of floats was compiled), where the
dispatcher would have compiled a new specialization. Callers catch that TypeError and call the
dispatcher instead, so any argument works as before. The buffers passed (``array('d')``) are
the callers' own, always of the compiled type. With ``SITL_JIT=0`` the kernel is a plain
function and is returned as it is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def entry_point(kernel: Callable[..., Any], *example: Any) -> Callable[..., Any]:
    """The compiled specialization of ``kernel`` for arguments of ``example``'s types, called
    without type dispatch; ``kernel`` itself if it is not compiled (``SITL_JIT=0``) or has no
    specialization for them yet (call it once with such arguments first)."""
    dispatcher: Any = getattr(kernel, "dispatcher", None) or kernel  # a jit._Kernel stand-in
    overloads = getattr(dispatcher, "overloads", None)
    if not overloads:
        return kernel
    compiled = overloads.get(tuple(dispatcher.typeof_pyval(a) for a in example))
    return getattr(compiled, "entry_point", None) or kernel
