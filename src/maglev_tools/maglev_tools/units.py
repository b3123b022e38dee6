"""Quantities with units on the command line: ``100um``, ``0.1mm``, ``1mrad``, ``0.05deg``.

``parse(text, kind)`` returns SI (m, rad or s); a bare number is already SI. ``kind`` is
"length" (x, y, z), "angle" (roll, pitch, yaw) or "time"; a unit of another kind is refused."""

from __future__ import annotations

import math
import re

# a decimal exponent (exact: "50um" is 5e-05, not 50 * 1e-6) or a factor
LENGTH = {"m": 0, "mm": -3, "um": -6, "µm": -6, "nm": -9}
ANGLE = {"rad": 0, "mrad": -3, "urad": -6, "µrad": -6, "deg": math.pi / 180.0}
TIME = {"s": 0, "ms": -3, "us": -6, "µs": -6, "min": 60.0}
_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-zA-Zµ]*)\s*$")


def parse(text: str, kind: str) -> float:
    """SI value of ``text``; ValueError naming the text and the units allowed for ``kind``."""
    units = {"length": LENGTH, "angle": ANGLE, "time": TIME}[kind]
    m = _NUMBER.match(text)
    if not m:
        raise ValueError(f"{text!r} is not a number with a unit (e.g. 100um, 0.05deg)")
    number, unit = m.group(1), m.group(2)
    if unit == "":
        return float(number)
    if unit not in units:
        raise ValueError(f"{text!r}: {unit!r} is not a unit of {kind}; use one of "
                         f"{', '.join(units)}")
    scale = units[unit]
    if isinstance(scale, int):  # shift the decimal exponent: exact in decimal
        mantissa, _, exp = number.lower().partition("e")
        return float(f"{mantissa}e{int(exp or 0) + scale}")
    return float(number) * scale


def kind_of(axis: str) -> str:
    if axis in ("x", "y", "z"):
        return "length"
    if axis in ("roll", "pitch", "yaw"):
        return "angle"
    raise ValueError(f"axis {axis!r} is not one of x, y, z, roll, pitch, yaw")
