"""Argument checks shared by the stack's frozen configuration dataclasses: each raises
ValueError naming the field, its value and what is allowed (the project's error style)."""

from __future__ import annotations

import math

import numpy as np


def fail(name: str, value: object, allowed: str) -> None:
    """Raise ValueError "<name> = <value> is invalid: <allowed>"."""
    raise ValueError(f"{name} = {value!r} is invalid: {allowed}")


def check(cond: bool, name: str, value: object, allowed: str) -> None:
    """ValueError "<name> = <value> is invalid: <allowed>" unless ``cond``."""
    if not cond:
        fail(name, value, allowed)


def is_number(value: object) -> bool:
    """A real number (Python or numpy), not a bool."""
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)))


def finite_positive(name: str, value: float) -> None:
    check(is_number(value) and math.isfinite(value) and value > 0,
          name, value, "must be a finite number > 0")


def finite(name: str, value: float) -> None:
    check(is_number(value) and math.isfinite(value), name, value, "must be a finite number")
