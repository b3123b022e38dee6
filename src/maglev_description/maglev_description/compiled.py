"""Calling the loop's compiled functions without numba's type dispatch at every call.

A numba dispatcher finds the argument types at every call to choose the machine code; for a
record of arrays (the loop's state and constants are namedtuples) it does so in Python, and
that costs several times the compiled work of a control cycle. ``Bound(fn)`` finds the types
of the arguments of its first call once and keeps the machine code for them (``Dispatcher.compile(sig)``
returns its entry point; from numba's cache when it is there). A call then checks, in a few
comparisons, that each argument has the type it was bound with: the same record object (or,
once, a new one of the same type), an array of the same dtype, dimensions and layout, a scalar
of the same Python type. Any other argument goes through the dispatcher, which types it as
always (correct, only slower): the machine code is never handed an argument of another type.
Under ``NUMBA_DISABLE_JIT=1`` the function is plain Python and is called as it is.
"""

from __future__ import annotations

from typing import Callable, List, Optional

import numpy as np


def _array_check(example: np.ndarray, layout: str) -> Callable[[object], bool]:
    dtype, ndim, contiguous = example.dtype, example.ndim, layout == "C"

    def same(a) -> bool:
        return (type(a) is np.ndarray and a.dtype == dtype and a.ndim == ndim
                and (not contiguous or a.flags.c_contiguous))
    return same


class Bound:
    """``fn`` (a numba dispatcher, or a plain function), called as ``fn`` is; the first call
    binds it to the types of its arguments."""

    __slots__ = ("fn", "_entry", "_refs", "_checks", "_types", "_seen")

    def __init__(self, fn) -> None:
        self.fn = fn
        self._entry = None
        self._refs: List[object] = []
        self._checks: List[Optional[Callable[[object], bool]]] = []
        self._types: list = []
        self._seen: List[object] = []  # per record: the other object the last call passed

    @property
    def compiled(self) -> bool:
        """Whether calls go to the machine code directly (False: not bound yet, or plain
        Python)."""
        return self._entry is not None

    def _bind(self, args) -> None:
        from numba import typeof
        types = [typeof(a) for a in args]
        checks: List[Optional[Callable[[object], bool]]] = []
        for a, t in zip(args, types):
            if isinstance(a, np.ndarray):
                checks.append(_array_check(a, t.layout))
            elif type(a) in (bool, int, float):
                checks.append(lambda x, kind=type(a): type(x) is kind)
            else:  # a record: the same object, or one whose type is found equal
                checks.append(None)
        self._refs, self._checks, self._types = list(args), checks, types
        self._seen = [None] * len(args)
        self._entry = self.fn.compile(tuple(types))

    def _record_matches(self, k: int, a) -> bool:
        """Another record than the bound one: the dispatcher's call this time; when the same
        object comes twice in a row (a record that replaced the old one, e.g. the plan after a
        sensor failed), its type is found once: the bound one binds it, another sends it to
        the dispatcher from then on."""
        seen = self._seen[k]
        if seen is None or seen[0] is not a:
            self._seen[k] = (a, None)
            return False
        if seen[1] is False:
            return False
        from numba import typeof
        try:
            same = typeof(a) == self._types[k]
        except ValueError:  # a value numba cannot type: the dispatcher will say so
            same = False
        if same:
            self._refs[k] = a  # checked by identity from now on
            self._seen[k] = None
        else:
            self._seen[k] = (a, False)
        return same

    def __call__(self, *args):
        entry = self._entry
        if entry is None:
            if not hasattr(self.fn, "compile"):  # NUMBA_DISABLE_JIT: a Python function
                return self.fn(*args)
            result = self.fn(*args)  # compiles (or loads) it, and refuses bad arguments
            self._bind(args)
            return result
        if len(args) != len(self._refs):
            return self.fn(*args)
        refs, checks = self._refs, self._checks
        for k, a in enumerate(args):
            check = checks[k]
            if check is None:  # a record (its arrays keep their types: a namedtuple is fixed)
                if a is not refs[k] and not self._record_matches(k, a):
                    return self.fn(*args)
            elif not check(a):
                return self.fn(*args)
        return entry(*args)
