"""maglev_description.compiled.Bound: a compiled function called without numba's per-call
dispatch gives what the dispatcher gives, for the arguments it was bound to and for any others
(which go through the dispatcher: the machine code never gets an argument of another type)."""

from collections import namedtuple

import numpy as np
from numba import njit

from maglev_description.compiled import Bound

Rec = namedtuple("Rec", ("gain", "offset"))


@njit
def affine(rec, x, scale, flag):
    """sum(gain * x + offset) * scale, negated when flag (a record, an array, two scalars)."""
    s = 0.0
    for i in range(x.shape[0]):
        s += rec.gain[i] * x[i] + rec.offset[i]
    s *= scale
    return -s if flag else s


#: Whether numba compiles here (under NUMBA_DISABLE_JIT=1 every call is plain Python).
JIT = hasattr(affine, "compile")


def by_hand(rec, x, scale, flag):
    s = float(sum(g * v + o for g, v, o in zip(rec.gain, x, rec.offset))) * scale
    return -s if flag else s


def rec_of(dtype=np.float64):
    return Rec(np.array([1.0, 2.0, 3.0], dtype=dtype), np.array([0.5, 0.0, -1.0], dtype=dtype))


def test_the_bound_call_is_the_machine_code_and_gives_the_functions_result():
    rec, x = rec_of(), np.array([1.0, -2.0, 4.0])
    f = Bound(affine)
    assert not f.compiled
    assert f(rec, x, 2.0, False) == by_hand(rec, x, 2.0, False)  # the first call binds it
    assert f.compiled == JIT
    for k in range(5):
        x = np.arange(3.0) * k  # a new array of the bound type each call, as a sample is
        assert f(rec, x, 0.5, k % 2 == 1) == by_hand(rec, x, 0.5, k % 2 == 1)


def test_arguments_of_other_types_go_through_the_dispatcher_and_give_its_result():
    rec, x = rec_of(), np.array([1.0, -2.0, 4.0])
    f = Bound(affine)
    f(rec, x, 2.0, False)
    xi = np.array([1, -2, 4], dtype=np.int64)  # another dtype: read as floats it would be junk
    assert f(rec, xi, 2.0, False) == by_hand(rec, xi, 2.0, False)
    assert f(rec, x, 2, False) == by_hand(rec, x, 2, False)  # an int scale
    xs = np.array([[1.0, 9.0], [-2.0, 9.0], [4.0, 9.0]])[:, 0]  # not contiguous
    assert f(rec, xs, 1.0, True) == by_hand(rec, xs, 1.0, True)
    rec32 = rec_of(np.float32)  # a record of another type, passed again and again
    for _ in range(3):
        assert f(rec32, x, 1.0, False) == by_hand(rec32, x, 1.0, False)
    assert f(rec, x, 1.0, False) == by_hand(rec, x, 1.0, False)


def test_a_new_record_of_the_bound_type_takes_the_old_ones_place():
    f = Bound(affine)
    x = np.array([1.0, -2.0, 4.0])
    f(rec_of(), x, 1.0, False)
    new = Rec(np.array([2.0, 2.0, 2.0]), np.zeros(3))  # e.g. the plan after a sensor failed
    for _ in range(4):
        assert f(new, x, 1.0, False) == by_hand(new, x, 1.0, False)
    assert f.compiled == JIT


def test_a_python_function_is_called_as_it_is():
    f = Bound(by_hand)
    rec, x = rec_of(), np.array([1.0, -2.0, 4.0])
    assert f(rec, x, 2.0, True) == by_hand(rec, x, 2.0, True) and not f.compiled
