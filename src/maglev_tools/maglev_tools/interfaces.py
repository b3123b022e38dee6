"""ROS interface types by name, and messages to and from plain data (no rosidl_runtime_py wheel
exists): ``message_type("std_msgs/msg/Float64MultiArray")`` imports ``std_msgs.msg``."""

from __future__ import annotations

import array
import importlib
import re
from typing import Any, Dict, Optional

import numpy as np


_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_WORD = {"msg": "message", "srv": "service"}


def split_type(name: str, kind: str = "msg"):
    """(package, kind, Type) of ``pkg/<kind>/Type`` or ``pkg/Type``; ValueError if malformed."""
    parts = name.strip("/").split("/")
    if len(parts) == 2:
        parts = [parts[0], kind, parts[1]]
    if len(parts) != 3 or not all(re.fullmatch(_NAME, p) for p in parts):
        raise ValueError(f"invalid {_WORD[kind]} type name {name!r}: expected 'pkg/{kind}/Type'")
    return parts[0], parts[1], parts[2]


def interface_type(name: str, kind: str = "msg"):
    """The class of ``pkg/<kind>/Type`` (``pkg/Type`` is accepted too); ValueError if unknown."""
    word = _WORD[kind]
    pkg, got_kind, typ = split_type(name, kind)
    if got_kind != kind:
        raise ValueError(f"{name!r} is not a {word} type (expected pkg/{kind}/Type)")
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ImportError:
        raise ValueError(f"unknown {word} type {name!r}: no Python {word} package {pkg!r} "
                         "is installed") from None
    cls = getattr(module, typ, None)
    if not isinstance(cls, type) or not hasattr(
            cls, "get_fields_and_field_types" if kind == "msg" else "Request"):
        raise ValueError(f"unknown {word} type {name!r}: {pkg}.{kind} has no {word} {typ!r}")
    return cls


def message_type(name: str):
    return interface_type(name, "msg")


def service_type(name: str):
    return interface_type(name, "srv")


def to_data(msg) -> Any:
    """A message as nested dicts and lists of plain Python values (field order kept)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: to_data(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple, array.array, np.ndarray)):
        return [to_data(v) for v in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    if isinstance(msg, bytes):  # an octet field is one byte; a byte array is a sequence
        return msg[0] if len(msg) == 1 else list(msg)
    return msg


def fill(msg, data: Dict[str, Any], path: str = ""):
    """Set the fields of ``msg`` from a mapping (nested for nested messages); ValueError naming
    the field for an unknown field or a value of the wrong type. Returns ``msg``."""
    if not isinstance(data, dict):
        raise ValueError(f"{path or 'the message'} needs a mapping of fields, got {data!r}")
    fields = msg.get_fields_and_field_types()
    for key, value in data.items():
        where = f"{path}.{key}" if path else str(key)
        if key not in fields:
            raise ValueError(f"no field {where!r} in {type(msg).__name__} "
                             f"(fields: {', '.join(fields) or 'none'})")
        current = getattr(msg, key)
        if hasattr(current, "get_fields_and_field_types"):
            fill(current, value, where)
            continue
        element = _element_type(fields[key])
        if element is not None:  # a sequence or array of messages: one mapping each
            if not isinstance(value, list):
                raise ValueError(f"field {where!r} ({fields[key]}) needs a list, got {value!r}")
            value = [fill(element(), v, f"{where}[{i}]") for i, v in enumerate(value)]
        if element is None:
            value = _coerce(fields[key], value, where)
        try:
            setattr(msg, key, value)
        except (AssertionError, TypeError, ValueError) as err:
            raise ValueError(f"bad value {value!r} for field {where!r} "
                             f"({fields[key]}): {err}") from None
    return msg


def _element_type(field_type: str):
    """The message class of a field typed ``sequence<pkg/Type>`` or ``pkg/Type[N]``."""
    m = re.search(r"([A-Za-z0-9_]+)/([A-Za-z0-9_]+)", field_type)
    if m is None or not ("sequence<" in field_type or "[" in field_type):
        return None
    return message_type(f"{m.group(1)}/msg/{m.group(2)}")


def refusal(response) -> Optional[str]:
    """The reason a service response says no (``success: false``, a parameter result with
    ``successful: false``), or None when it does not."""
    if getattr(response, "success", True) is False:
        return getattr(response, "message", "") or "no reason given"
    results = getattr(response, "results", None)
    result = getattr(response, "result", None)
    for r in ([result] if result is not None else []) + list(results or []):
        if getattr(r, "successful", True) is False:
            return getattr(r, "reason", "") or "no reason given"
    return None


_INT_BOUNDS = {f"{'u' if u else ''}int{b}": ((0, 2**b - 1) if u else (-2**(b - 1), 2**(b - 1) - 1))
               for b in (8, 16, 32, 64) for u in (False, True)}
_INT_BOUNDS.update({"char": (0, 255), "byte": (0, 255)})


def _coerce(field_type: str, value, where: str):
    """``value`` as the value of a field of ``field_type`` (rosidl's names: ``double``, ``uint8``,
    ``string<5>``, ``double[36]``, ``sequence<int32, 3>``...); ValueError naming the field and
    the allowed values otherwise. The generated setters check nothing unless
    ROS_PYTHON_CHECK_FIELDS is set, and an int out of range would be wrapped on the wire."""
    def bad(allowed):
        return ValueError(f"bad value {value!r} for field {where!r} ({field_type}): {allowed}")
    m = re.fullmatch(r"sequence<(.+?)(?:, (\d+))?>", field_type)
    if m or re.fullmatch(r".+\[\d+\]", field_type):
        if m:
            inner, bound, exact = m.group(1), m.group(2), None
        else:
            inner, exact = re.fullmatch(r"(.+)\[(\d+)\]", field_type).groups()
            bound = None
        if not isinstance(value, (list, tuple)):
            raise bad("needs a list")
        if exact is not None and len(value) != int(exact):
            raise bad(f"needs exactly {exact} elements, got {len(value)}")
        if bound is not None and len(value) > int(bound):
            raise bad(f"allows at most {bound} elements, got {len(value)}")
        return [_coerce(inner, v, f"{where}[{k}]") for k, v in enumerate(value)]
    if field_type == "boolean":
        if not isinstance(value, bool):
            raise bad("needs true or false")
        return value
    m = re.fullmatch(r"w?string(?:<(\d+)>)?", field_type)
    if m:
        if not isinstance(value, str):
            raise bad("needs a string")
        if m.group(1) is not None and len(value) > int(m.group(1)):
            raise bad(f"allows at most {m.group(1)} characters")
        return value
    if field_type in ("double", "float", "float32", "float64"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("needs a number")
        return float(value)
    if field_type in _INT_BOUNDS or field_type == "octet":
        lo, hi = _INT_BOUNDS.get(field_type, (0, 255))
        if field_type == "octet" and isinstance(value, bytes) and len(value) == 1:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(f"needs an integer in [{lo}, {hi}]")
        if not lo <= value <= hi:
            raise bad(f"allowed [{lo}, {hi}]")
        return bytes([value]) if field_type == "octet" else value
    return value
