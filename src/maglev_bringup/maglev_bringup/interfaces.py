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
        if element is None and not _fits(fields[key], value):
            raise ValueError(f"bad value {value!r} for field {where!r} ({fields[key]})")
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


_NUMBER = ("double", "float", "int", "uint", "byte", "octet", "char")


def _fits(field_type: str, value) -> bool:
    """Whether a plain value can be the value of a primitive field (the generated setters check
    only when ROS_PYTHON_CHECK_FIELDS is set)."""
    if field_type.startswith("sequence<") or field_type.endswith("]"):
        inner = re.sub(r"^sequence<([^,>]+).*$|\[\d*\]$", r"\1", field_type)
        return isinstance(value, (list, tuple)) and all(_fits(inner, v) for v in value)
    if field_type == "boolean":
        return isinstance(value, bool)
    if "string" in field_type:
        return isinstance(value, str)
    if field_type.startswith(("double", "float")):
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if field_type.startswith(_NUMBER):
        return isinstance(value, int) and not isinstance(value, bool)
    return True
