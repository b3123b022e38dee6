"""argparse types shared by the verbs: each refuses a value with a message naming it and the
allowed range (argparse prints it and exits 2)."""

from __future__ import annotations

import argparse
import math
from typing import Callable


def positive_number(unit: str = "") -> Callable[[str], float]:
    """The type of an option that takes a finite number > 0 (``unit``, if given, is named in
    the refusal)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{text!r} is invalid: allowed a finite number > 0"
                                             + (f" ({unit})" if unit else ""))
        return value
    return parse
