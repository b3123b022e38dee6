"""``maglev bag diff``: two bags compared message by message, field by field (decoded with
rosbags), exactly or with a float tolerance."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

from mcap.records import Schema

from maglev_tools.bag.info import info
from maglev_tools.bag.metadata import PathLike
from maglev_tools.bag.reader import _iter_bag
from maglev_tools.bag.schemas import typestore


@dataclass
class TopicDiff:
    """How one topic compares in two bags."""
    topic: str
    count_a: int
    count_b: int
    type_a: str = ""
    type_b: str = ""
    index: Optional[int] = None  #: the first differing message (0-based, log-time order)
    detail: str = ""  #: what differs in it

    @property
    def identical(self) -> bool:
        return (self.count_a == self.count_b and self.type_a == self.type_b
                and self.index is None)

    def describe(self, tolerance: Optional[float] = None) -> str:
        """One line: what differs first, or that every message is the same (byte for byte, or
        float for float within ``tolerance`` when one was given)."""
        same = "identical" if tolerance is None else f"equal within {tolerance:g}"
        if self.count_b == 0 and not self.type_b:
            return f"only in A ({self.count_a} messages)"
        if self.count_a == 0 and not self.type_a:
            return f"only in B ({self.count_b} messages)"
        if self.type_a != self.type_b:
            return f"types differ: {self.type_a} vs {self.type_b}"
        first = f"message {self.index} differs: {self.detail}" if self.index is not None else ""
        if self.count_a != self.count_b:
            common = min(self.count_a, self.count_b)
            return (f"counts differ: {self.count_a} vs {self.count_b}"
                    + (f"; {first}" if first else f" (the first {common} {same})"))
        if first:
            return first
        return f"{same} ({self.count_a} messages)"


@dataclass
class DiffResult:
    """The outcome of :func:`diff`: a :class:`TopicDiff` per compared topic."""
    topics: List[TopicDiff] = field(default_factory=list)
    tolerance: Optional[float] = None

    @property
    def identical(self) -> bool:
        return all(t.identical for t in self.topics)

    def format(self) -> str:
        width = max((len(t.topic) for t in self.topics), default=0)
        lines = [f"{t.topic:<{width}}  {t.describe(self.tolerance)}" for t in self.topics]
        differ = sum(not t.identical for t in self.topics)
        same = "identical" if self.tolerance is None else f"equal within {self.tolerance:g}"
        lines.append(f"{len(self.topics)} topics {same}" if not differ
                     else f"{differ} of {len(self.topics)} topics differ")
        return "\n".join(lines)


class _Decoder:
    """Decodes the CDR messages of one bag with rosbags, from the bag's own ``ros2msg``
    schemas (rosbags' Jazzy typestore for a type whose schema it cannot parse)."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore
        self.store = get_typestore(Stores.EMPTY)
        self._known: Dict[str, bool] = {}

    def decode(self, schema: Optional[Schema], data: bytes):
        """The message, or None if it cannot be decoded."""
        if schema is None:
            return None
        name = schema.name
        if name not in self._known:
            self._known[name] = self._register(schema)
        store = self.store if self._known[name] else typestore()
        try:
            return store.deserialize_cdr(data, name)
        except Exception:  # noqa: BLE001 -- bytes that are not the type, an unknown type
            return None

    def _register(self, schema: Schema) -> bool:
        from rosbags.typesys import get_types_from_idl, get_types_from_msg
        try:
            text = schema.data.decode()
            types = (get_types_from_idl(text) if schema.encoding == "ros2idl"
                     else get_types_from_msg(text, schema.name))
            self.store.register(types)
            return True
        except Exception:  # noqa: BLE001 -- a schema rosbags cannot parse
            return False


def _value_text(v) -> str:
    """A field value as the diff prints it: floats to the last digit, strings quoted."""
    return repr(v) if isinstance(v, (float, str)) else str(v)


def _difference(a, b, tolerance: float, where: str, store) -> Optional[str]:
    """The first field in which decoded messages ``a`` and ``b`` differ, as text, or None:
    floats within ``tolerance`` (absolute; NaN equals NaN), everything else exact."""
    import numpy as np

    if hasattr(a, "__msgtype__") and hasattr(b, "__msgtype__"):
        if a.__msgtype__ != b.__msgtype__:
            return f"{where or 'type'}: {a.__msgtype__} vs {b.__msgtype__}"
        for name, _ in store.fielddefs[a.__msgtype__][1]:
            d = _difference(getattr(a, name), getattr(b, name), tolerance,
                            f"{where}.{name}" if where else name, store)
            if d is not None:
                return d
        return None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return f"{where}: {len(a)} vs {len(b)} elements"
        if a.dtype.kind == "f" or b.dtype.kind == "f":
            fa, fb = a.astype(float), b.astype(float)
            bad = ~((np.abs(fa - fb) <= tolerance) | (np.isnan(fa) & np.isnan(fb)))
        else:
            bad = a != b
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            return f"{where}[{i}]: {_value_text(a[i].item())} vs {_value_text(b[i].item())}"
        return None
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return f"{where}: {len(a)} vs {len(b)} elements"
        for i, (x, y) in enumerate(zip(a, b)):
            d = _difference(x, y, tolerance, f"{where}[{i}]", store)
            if d is not None:
                return d
        return None
    if isinstance(a, float) and isinstance(b, float):
        if abs(a - b) <= tolerance or (math.isnan(a) and math.isnan(b)):
            return None
        return f"{where}: {_value_text(a)} vs {_value_text(b)}"
    if type(a) is not type(b) or a != b:
        return f"{where}: {_value_text(a)} vs {_value_text(b)}"
    return None


def _first_byte(a: bytes, b: bytes) -> int:
    return next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))


def _compare(a_schema, a: bytes, b_schema, b: bytes, tolerance: Optional[float],
             decoders) -> Optional[str]:
    """None when message ``a`` equals ``b`` (the same bytes; with a tolerance, the same fields
    within it), else what differs first."""
    if a == b:
        return None
    ma, mb = decoders[0].decode(a_schema, a), decoders[1].decode(b_schema, b)
    if ma is None or mb is None:
        return (f"bytes differ from offset {_first_byte(a, b)} ({len(a)} vs {len(b)} bytes; "
                "not decodable)")
    store = decoders[0].store if a_schema.name in decoders[0].store.fielddefs else typestore()
    try:
        d = _difference(ma, mb, tolerance or 0.0, "", store)
    except (AttributeError, KeyError):  # the bags define the type differently
        d = f"bytes differ from offset {_first_byte(a, b)} (the definitions differ)"
    if d is not None:
        return d
    if tolerance is not None:
        return None
    return (f"bytes differ from offset {_first_byte(a, b)} ({len(a)} vs {len(b)} bytes; the "
            "decoded fields are equal)")


def diff(a: PathLike, b: PathLike, tolerance: Optional[float] = None,
         topics: Optional[Sequence[str]] = None, exclude: Sequence[str] = ()) -> DiffResult:
    """Compare bags ``a`` and ``b`` topic by topic: the same topics, and per topic the same
    type, the same number of messages and, in log-time order, byte-identical messages (log and
    publish times are not compared: they are when each run received them). ``tolerance``: the
    messages are decoded (rosbags, each bag's own definitions) and float fields may differ by up
    to it (absolute); integers (stamps included), strings, booleans and sequence lengths stay
    exact. ``topics``: only these (each must be in one of the bags); ``exclude``: not these.
    FileNotFoundError / ValueError for a missing or corrupt bag, a bad tolerance or topic."""
    if tolerance is not None and not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance {tolerance!r} is invalid: allowed a finite number >= 0")
    # the topics of both bags first: a missing or damaged bag is an error before any output
    infos = [info(a), info(b)]
    names = [{t["name"]: t["type"] for t in i["topics"]} for i in infos]
    every = sorted(set(names[0]) | set(names[1]))
    if topics:
        unknown = [t for t in topics if t not in every]
        if unknown:
            raise ValueError(f"topic {unknown[0]!r} is in neither bag (topics: "
                             f"{', '.join(every) or 'none'})")
        chosen = sorted(set(topics))
    else:
        chosen = every
    chosen = [t for t in chosen if t not in set(exclude)]
    # bag A's messages per topic in memory, bag B's compared as they come
    a_msgs: Dict[str, list] = {t: [] for t in chosen}
    for _, schema, channel, message in _iter_bag(a, chosen) if chosen else ():
        a_msgs[channel.topic].append((schema, message.data))
    result = {t: TopicDiff(t, len(a_msgs[t]), 0, names[0].get(t, ""), names[1].get(t, ""))
              for t in chosen}
    decoders = (_Decoder(), _Decoder())
    for _, schema, channel, message in _iter_bag(b, chosen) if chosen else ():
        d = result[channel.topic]
        i = d.count_b
        d.count_b += 1
        if d.index is None and i < d.count_a and d.type_a == d.type_b:
            a_schema, a_data = a_msgs[channel.topic][i]
            detail = _compare(a_schema, a_data, schema, message.data, tolerance, decoders)
            if detail is not None:
                d.index, d.detail = i, detail
    return DiffResult([result[t] for t in chosen], tolerance)
