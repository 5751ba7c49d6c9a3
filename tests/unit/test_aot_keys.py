"""The ahead-of-time module's call matching (sitl_common/aot.py): a value's key, worked out
without numba, is the key of the type numba's ``typeof`` gives it, for every kind of value the
kernels take; anything else has no key (the call goes to numba)."""

from __future__ import annotations

from array import array
from typing import Any, NamedTuple

import numpy as np
import pytest

from autopilot.control.hsmo_controller import CONSTANTS, MEMORY
from sitl_common import aot, jit

numba = pytest.importorskip("numba")

RECORD = np.dtype([("a", np.float64), ("b", np.bool_), ("c", np.float64, (3,))])
_readonly = np.zeros(3)
_readonly.flags.writeable = False

VOCABULARY: list[Any] = [
    1.5, 2, -(2 ** 63), True, None,
    np.float64(1.0), np.float32(1.0), np.bool_(False), np.int64(3), np.int32(3),
    (1.0, 2.0, 3.0), (1.0, 2, True), ((1.0, 2.0), (3.0, (4.0, False))), (),
    np.zeros(4), np.zeros((2, 3)), np.zeros((2, 3), order="F"), np.zeros(6)[::2],
    np.zeros((3, 3))[:, :2], _readonly, np.zeros(3, np.int64),
    np.zeros(1, RECORD).view(np.recarray), np.zeros(2, RECORD),
    np.zeros(1, MEMORY).view(np.recarray), np.zeros(1, CONSTANTS).view(np.recarray),
    array("d", [1.0, 2.0]),
]


@pytest.mark.parametrize("value", VOCABULARY, ids=lambda v: f"{type(v).__name__}")
def test_a_values_key_is_the_key_of_its_numba_type(value: Any) -> None:
    key = aot.value_key(value)
    assert key is not None
    assert key == aot.type_key(numba.typeof(value))


def test_kernel_records_are_matched_as_their_numba_types() -> None:
    """The records the kernels take (jit.new_record: a record array's view) keyed as numba
    types them, fields, offsets and size."""
    if not jit.ENABLED:
        pytest.skip("SITL_JIT=0: records are plain lists")
    memory = jit.new_record(MEMORY)
    assert aot.value_key(memory) == aot.type_key(numba.typeof(memory))


@pytest.mark.parametrize("value", [[1.0, 2.0], "text", {"a": 1.0}, 2 ** 63, object(),
                                   (1.0, [2.0])], ids=lambda v: type(v).__name__)
def test_values_outside_the_kernels_vocabulary_have_no_key(value: Any) -> None:
    key = aot.value_key(value)
    assert key is None or (isinstance(key, tuple) and None in key)


def test_keys_tell_apart_what_numba_compiles_apart() -> None:
    """An int and a float, a tuple's length, a record's fields, an array's layout: each is a
    separate specialization of numba, so each a separate key."""
    keys = [aot.value_key(v) for v in (1.0, 1, (1.0, 2.0), (1.0, 2.0, 3.0), np.zeros(3),
                                       np.zeros(6)[::2], np.zeros(1, RECORD),
                                       np.zeros(1, MEMORY), _readonly)]
    assert len(set(keys)) == len(keys)


class _Pair(NamedTuple):
    a: float
    b: float


def test_named_tuples_are_left_to_numba_on_both_sides() -> None:
    """numba types a named tuple as its class (a specialization apart from a plain tuple's):
    neither its value nor its type has a key, so no export is filed under a plain tuple's."""
    assert aot.value_key(_Pair(1.0, 2.0)) is None
    assert aot.type_key(numba.typeof(_Pair(1.0, 2.0))) is None


def test_a_buffer_numpy_cannot_describe_has_no_key() -> None:
    assert aot.value_key(array("u", "ab")) is None
