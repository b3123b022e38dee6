"""One parameter table per node, from which its declaration, ranges, validation and the YAML
defaults come (the idea of generate_parameter_library, without generated code).

A node's ``ParameterSpec`` lists its ``Parameter`` rows: name, default, unit, description,
allowed values (a closed or half-open numeric range, or a set of choices) and when it may
change (any time, start-up only, or never: read-only element names). ``declare(node)`` declares
them with descriptors that carry the ranges (ROS tools show them; rclpy refuses out-of-range
sets itself); ``value(name, v)`` checks a value and raises ValueError naming it and what is
allowed; ``read(node)`` returns every declared value, checked; ``yaml_defaults()`` is the
node's section of ``maglev_bringup/config/maglev.yaml`` (a test compares the file with it).
"""

from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Tuple

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

#: When a parameter may change: at run time, only at start-up (configure, for the driver), or
#: never (read-only names of array elements).
RUNTIME, STARTUP, READ_ONLY = "run time", "start-up only", "read only"


def _fmt(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Parameter:
    """One row of a node's table. ``low``/``high``: inclusive bounds of a number (``low_open``:
    the lower one excluded, as for "> 0"); ``choices``: the allowed strings; ``integer``: an
    int parameter."""

    name: str
    default: object
    description: str
    unit: str = ""
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    choices: Tuple[str, ...] = ()
    when: str = RUNTIME

    @property
    def integer(self) -> bool:
        return isinstance(self.default, int) and not isinstance(self.default, bool)

    def allowed(self) -> str:
        """What is allowed, as the refusal messages say it."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        kind = "an integer" if self.integer else (
            "true or false" if isinstance(self.default, bool) else
            "a string" if isinstance(self.default, str) else
            "a list" if isinstance(self.default, list) else "a finite number")
        if self.low is None and self.high is None:
            return kind
        lo = "-inf" if self.low is None else _fmt(self.low)
        hi = "inf" if self.high is None else _fmt(self.high)
        interval = f"{'(' if self.low_open else '['}{lo}, {hi}{')' if self.high is None else ']'}"
        return (f"{kind} in " if self.integer else "") + interval + (
            f" {self.unit}" if self.unit else "")

    def check(self, value):
        """``value`` if it is allowed, else ValueError naming it and what is allowed."""
        d = self.default
        ok = True
        if isinstance(d, bool):
            ok = isinstance(value, bool)
        elif self.integer:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(d, float):
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)
                  and math.isfinite(value))
            if ok:
                value = float(value)
        elif isinstance(d, str):
            ok = isinstance(value, str) and (not self.choices or value in self.choices)
        elif isinstance(d, list):
            # rclpy hands a double or integer array over as array.array
            ok = isinstance(value, (list, tuple, array.array))
            value = list(value) if ok else value
        if ok and (self.low is not None or self.high is not None):
            lo_ok = self.low is None or (value > self.low if self.low_open else value >= self.low)
            ok = lo_ok and (self.high is None or value <= self.high)
        if not ok:
            raise ValueError(f"{self.name} = {value!r} is invalid: allowed {self.allowed()}")
        return value

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description + (
            f" [{self.unit}]" if self.unit and f"[{self.unit}]" not in self.description else ""),
            read_only=self.when == READ_ONLY)
        d.additional_constraints = f"{self.allowed()}; {self.when}"
        if self.low is not None and self.high is not None and not self.low_open:
            if self.integer:
                d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high),
                                                step=1)]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(
                    from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return d


class ParameterSpec:
    """A node's parameter table (module docstring)."""

    def __init__(self, rows: Iterable[Parameter]) -> None:
        self.rows: Dict[str, Parameter] = {}
        for row in rows:
            if row.name in self.rows:
                raise ValueError(f"parameter {row.name!r} is listed twice")
            row.check(row.default)  # a default must itself be allowed
            self.rows[row.name] = row

    def __getitem__(self, name: str) -> Parameter:
        return self.rows[name]

    def __contains__(self, name: str) -> bool:
        return name in self.rows

    def names(self, when: Optional[str] = None) -> Tuple[str, ...]:
        return tuple(n for n, r in self.rows.items() if when is None or r.when == when)

    def defaults(self) -> Dict[str, object]:
        return {n: r.default for n, r in self.rows.items()}

    def yaml_defaults(self) -> Dict[str, object]:
        """The node's section of the parameter file: every parameter but the read-only ones."""
        return {n: r.default for n, r in self.rows.items() if r.when != READ_ONLY}

    def declare(self, node) -> None:
        """Declare every parameter on ``node`` (read-only ones ignore overrides: a parameter
        file cannot make the element names lie)."""
        for name, row in self.rows.items():
            node.declare_parameter(name, row.default, row.descriptor(),
                                   ignore_override=row.when == READ_ONLY)

    def value(self, name: str, value):
        """``value`` of parameter ``name`` checked (ValueError naming it and the range)."""
        return self.rows[name].check(value)

    def read(self, node) -> Dict[str, object]:
        """Every parameter's value on ``node``, checked (ValueError for the first bad one)."""
        return {n: self.value(n, node.get_parameter(n).value) for n in self.rows}
