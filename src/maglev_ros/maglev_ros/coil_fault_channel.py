"""The driver's coil-fault channel (``driver/coil_faults`` and its ``/ack``, std_msgs/String
JSON, docs/interface.md): both ends' encoding and the checks that refuse anything else.

A report: ``{"id": n, "t_ns": t or null, "coils": [names], "text": "..."}`` (``id`` an integer
≥ 1, ``coils`` a non-empty list of known coil names); an acknowledgement: ``{"id": n}``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple


@dataclass(frozen=True)
class Report:
    id: int
    t_ns: Optional[int]
    coils: Tuple[str, ...]
    text: str


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _object(text: str, fields: Sequence[str]) -> dict:
    try:
        d = json.loads(text)
    except (TypeError, ValueError, RecursionError) as err:
        raise ValueError(f"not JSON ({str(err)[:80]})") from None
    if not isinstance(d, dict):
        raise ValueError(f"a JSON object expected, got {type(d).__name__}")
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"unknown fields {unknown[:5]}: allowed {list(fields)}")
    return d


def _id(d: dict) -> int:
    v = d.get("id")
    if not (_is_int(v) and 1 <= v < 2 ** 63):
        raise ValueError(f"id = {str(v)[:40]!r} is invalid: allowed an integer >= 1")
    return v


def encode_report(report: Report) -> str:
    return json.dumps({"id": report.id, "t_ns": report.t_ns, "coils": list(report.coils),
                       "text": report.text})


def decode_report(text: str, coil_names: Sequence[str]) -> Report:
    """The report in ``text``; ValueError saying why it is not one."""
    d = _object(text, ("id", "t_ns", "coils", "text"))
    t_ns = d.get("t_ns")
    if t_ns is not None and not (_is_int(t_ns) and 0 <= t_ns < 2 ** 63):
        raise ValueError(f"t_ns = {str(t_ns)[:40]!r} is invalid: allowed null or an integer "
                         ">= 0 (node-clock ns)")
    coils = d.get("coils")
    if not (isinstance(coils, list) and coils and all(c in coil_names for c in coils
                                                      if isinstance(c, str))
            and all(isinstance(c, str) for c in coils)):
        raise ValueError(f"coils = {str(coils)[:60]!r} is invalid: allowed a non-empty list of "
                         f"coil names {list(coil_names)}")
    words = d.get("text", "")
    if not isinstance(words, str):
        raise ValueError(f"text = {str(words)[:40]!r} is invalid: allowed a string")
    return Report(_id(d), t_ns, tuple(coils), words)


def encode_ack(report_id: int) -> str:
    return json.dumps({"id": report_id})


def decode_ack(text: str) -> int:
    """The id acknowledged in ``text``; ValueError saying why it is no acknowledgement."""
    return _id(_object(text, ("id",)))
