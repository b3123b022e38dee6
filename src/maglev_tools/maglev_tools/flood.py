"""Malformed messages for every input topic of the stack (``maglev faults``' flood): byte
payloads, each of which no well-behaved publisher sends and every node must refuse, without a
crash and without changing what it does.

Pure (no rclpy): the payloads are CDR bytes, built with rosbags' typestore where they are
well-formed messages with bad contents (wrong length, NaN, inf, 1e300, values beyond the
limits, an empty or wrong layout, huge arrays, a quaternion that is no rotation, JSON that is no
event) and written by hand where they are no message at all (empty, truncated, random bytes,
another type's bytes, a string that is no UTF-8).

A payload that a node would accept is not malformed (nor one the middleware makes whole: it
pads a payload to a multiple of 4 bytes, so an array cut short by one byte arrives as a valid
one): a well-formed array within its limits
(whatever its layout), a unit-quaternion set-point within range, an event of another run (it
would replace the pending events), a clock or horizon of 8 bytes (any 8 bytes are a time) are
left out, so a flood changes nothing a run computes.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Dict, List, Tuple

import numpy as np
from rosbags.typesys import Stores, get_typestore

ARRAY = "std_msgs/msg/Float64MultiArray"
POSE = "geometry_msgs/msg/PoseStamped"
STRING = "std_msgs/msg/String"
CLOCK = "rosgraph_msgs/msg/Clock"

_STORE = get_typestore(Stores.ROS2_JAZZY)
_T = _STORE.types
_HEADER = b"\x00\x01\x00\x00"  # CDR, little endian


@dataclass(frozen=True)
class Target:
    """An input topic (relative to the stack's namespace, or absolute) and what it carries:
    ``kind`` array (``n`` values labelled ``label``, |v| ≤ ``limit``), pose, json or clock."""

    topic: str
    msgtype: str
    kind: str
    n: int = 0
    label: str = ""
    limit: float = math.inf


def _ser(msg, typename: str) -> bytes:
    return bytes(_STORE.serialize_cdr(msg, typename))


def _array(values, dims=None) -> bytes:
    layout = _T["std_msgs/msg/MultiArrayLayout"](
        dim=[_T["std_msgs/msg/MultiArrayDimension"](label=l, size=s, stride=s)
             for l, s in (dims or [])], data_offset=0)
    return _ser(_T[ARRAY](layout=layout, data=np.asarray(values, dtype=np.float64)), ARRAY)


def _string(text: str) -> bytes:
    return _ser(_T[STRING](data=text), STRING)


def _pose(xyz, quat_xyzw, frame="maglev_base") -> bytes:
    g = _T
    header = g["std_msgs/msg/Header"](stamp=g["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                      frame_id=frame)
    pose = g["geometry_msgs/msg/Pose"](position=g["geometry_msgs/msg/Point"](*xyz),
                                       orientation=g["geometry_msgs/msg/Quaternion"](*quat_xyzw))
    return _ser(g[POSE](header=header, pose=pose), POSE)


def _raw_garbage(seed: int) -> List[Tuple[str, bytes]]:
    """Bytes that are no message of any type: empty, too short, random, a wrong header."""
    rng = random.Random(seed)
    return [("empty", b""), ("one byte", b"\x00"), ("header only", _HEADER),
            ("header and 3 bytes", _HEADER + b"\x01\x02\x03"),
            ("random 64 bytes", _HEADER + bytes(rng.randrange(256) for _ in range(64))),
            ("length 2^31", _HEADER + (2 ** 31 - 1).to_bytes(4, "little") + b"\x00" * 8),
            ("not CDR", b"\xff\xff\xff\xff" + b"\x00" * 16)]


def array_payloads(t: Target, seed: int = 0) -> List[Tuple[str, bytes]]:
    """Malformed Float64MultiArray payloads for ``t`` (at least 50)."""
    n, lab = t.n, t.label
    ok = [0.1] * n  # a valid vector (never sent itself)
    dims = [(lab, n)]
    out: List[Tuple[str, bytes]] = []
    for k in sorted({0, 1, n - 1, n + 1, 2 * n, 100}):
        out.append((f"{k} values", _array([0.1] * k, [(lab, k)])))
        out.append((f"{k} values, empty layout", _array([0.1] * k)))
    bad = [("NaN", math.nan), ("+inf", math.inf), ("-inf", -math.inf), ("1e300", 1e300),
           ("-1e300", -1e300), ("max float", np.finfo(float).max)]
    if math.isfinite(t.limit):
        bad += [("beyond the limit", 1.5 * t.limit), ("just beyond the limit", t.limit * 1.0001),
                ("beyond the limit, negative", -1.5 * t.limit)]
    for name, v in bad:
        for at in (0, n - 1):
            vals = list(ok)
            vals[at] = v
            out.append((f"{name} at {at}", _array(vals, dims)))
        vals = list(ok)
        vals[n // 2] = v
        out.append((f"{name} at {n // 2}, empty layout", _array(vals)))
    out.append(("all NaN", _array([math.nan] * n, dims)))
    out.append(("huge: 100 000 values", _array(np.zeros(100_000), [(lab, 100_000)])))
    out.append(("huge: 20 000 values, empty layout", _array(np.zeros(20_000))))
    good = _array(ok, dims)
    # (by a whole word: the middleware pads a payload to 4 bytes, so a message short by one
    # byte arrives whole, its last byte zero: a valid message)
    out += [("truncated to half", good[:len(good) // 2]),
            ("truncated by 4 bytes", good[:-4]),
            ("a String", _string("0.1 " * n)),
            ("a PoseStamped", _pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))]
    out += _raw_garbage(seed)
    return out


def pose_payloads(t: Target, seed: int = 0) -> List[Tuple[str, bytes]]:
    """Malformed PoseStamped set-points (at least 50)."""
    unit = (0.0, 0.0, 0.0, 1.0)
    out: List[Tuple[str, bytes]] = []
    bad = [("NaN", math.nan), ("+inf", math.inf), ("-inf", -math.inf), ("1e300", 1e300),
           ("-1e300", -1e300)]
    for name, v in bad:
        for axis in range(3):
            xyz = [0.0, 0.0, 0.0]
            xyz[axis] = v
            out.append((f"position {'xyz'[axis]} {name}", _pose(xyz, unit)))
        for k in range(4):
            q = list(unit)
            q[k] = v
            out.append((f"orientation {'xyzw'[k]} {name}", _pose((0.0, 0.0, 0.0), q)))
    for name, q in (("zero quaternion", (0.0, 0.0, 0.0, 0.0)),
                    ("quaternion of norm 2", (0.0, 0.0, 0.0, 2.0)),
                    ("quaternion of norm 0.5", (0.0, 0.0, 0.5, 0.0))):
        out.append((name, _pose((0.0, 0.0, 0.0), q)))
    for axis, v in (("x", 0.01), ("y", -0.01), ("z", 0.01), ("z", -0.01), ("z", 1.0)):
        xyz = [0.0, 0.0, 0.0]
        xyz["xyz".index(axis)] = v
        out.append((f"{axis} = {v:g} m, beyond range", _pose(xyz, unit)))
    for frame in ("world", "map", "x" * 10_000):
        out.append((f"frame_id {frame[:8]!r}", _pose((0.0, 0.0, 0.0), unit, frame)))
    good = _pose((0.0, 0.0, 0.0), unit)
    out += [("truncated to half", good[:len(good) // 2]), ("truncated by 4 bytes", good[:-4]),
            ("an array", _array([0.0] * 7))]
    out += _raw_garbage(seed)
    return out


def json_payloads(t: Target, seed: int = 0) -> List[Tuple[str, bytes]]:
    """Malformed JSON-in-String payloads for the event and fault channels (at least 50)."""
    texts = ["", " ", "not json", "{", "}", "[", "null", "true", "0", "-1", "1e300", "NaN",
             '"a string"', "[]", "[1, 2, 3]", '["G"]', "{}" if t.topic.endswith("ack") else "[{}]",
             '{"id": NaN}', '{"id": Infinity}', '{"id": [1]}', '{"id": {"a": 1}}',
             '{"coils": "G"}', '{"coils": [1, 2]}', '{"coils": [null]}', '{"coils": {"G": 1}}',
             '{"coils": ["Z"]}', '{"text": 5}', '{"t_ns": "soon"}',
             '{"node": "controller"}', '{"node": "controller", "kind": "levitate"}',
             '{"run": 5, "id": 1, "node": "controller", "t_ns": 0, "kind": "levitate"}',
             '{"run": "r", "id": -1, "node": "controller", "t_ns": 0, "kind": "levitate"}',
             '{"run": "r", "id": 1, "node": "controller", "t_ns": -5, "kind": "levitate"}',
             '{"run": "r", "id": 1, "node": "controller", "t_ns": 1e400, "kind": "land"}',
             '{"run": "r", "id": 1, "node": "controller", "t_ns": 0, "kind": "explode"}',
             '{"run": "r", "id": 1, "node": "controller", "t_ns": 0, "kind": "parameter"}',
             '{"run": "r", "id": 1, "node": "plant", "t_ns": 0, "kind": "parameter", '
             '"name": 5, "value": 1}',
             '{"run": "r", "id": 1, "node": "controller", "t_ns": 0, "kind": "parameter", '
             '"name": "setpoint.z", "value": {"a": 1}}',
             '{"run": "r", "id": 1, "node": "driver", "t_ns": 0, "kind": "parameter", '
             '"name": "fault.coil.G", "value": [[1]]}',
             '{"extra": 1, "run": "r", "id": 1, "node": "controller", "t_ns": 0, '
             '"kind": "land"}',
             '{"id": 1, "coils": ["G"], "text": "x", "t_ns": 0, "extra": [1]}' if
             "coil_faults" in t.topic and not t.topic.endswith("ack") else '{"id": "1"}',
             "x" * 100_000, '{"a": ' * 500 + "1" + "}" * 500, "\u0000",
             '{"id": ' + "9" * 400 + "}"]
    out = [(f"text {s[:24]!r}", _string(s)) for s in texts]

    def cdr_string(raw: bytes) -> bytes:
        return _HEADER + (len(raw) + 1).to_bytes(4, "little") + raw + b"\x00"

    out += [("not UTF-8", cdr_string(b"\xff\xfe\xfd")),
            ("a lone surrogate", cdr_string(b"\xed\xa0\x80")),
            ("no terminating NUL", _HEADER + (3).to_bytes(4, "little") + b"abc"),
            ("length beyond the data", _HEADER + (1000).to_bytes(4, "little") + b"ab\x00"),
            ("an array", _array([1.0, 2.0]))]
    out += _raw_garbage(seed)
    return out


def clock_payloads(t: Target, seed: int = 0) -> List[Tuple[str, bytes]]:
    """rosgraph_msgs/Clock payloads that are no time: too short or no CDR (any 8 bytes after
    the header would be a time, so none of those)."""
    # at most 4 after the header: the middleware pads to a multiple of 4 bytes, so 5 to 7 would
    # arrive as 8, a time (seconds 0x04030201: a horizon the plant would run to)
    return [(f"{k} bytes after the header", _HEADER + bytes(range(1, k + 1))) for k in range(5)] \
        + [("empty", b""), ("one byte", b"\x00"), ("two bytes", b"\x00\x01"),
           ("three bytes", b"\x00\x01\x00"), ("big endian, short", b"\x00\x00\x00\x00\x01"),
           ("not CDR", b"\xff\xff\xff\xff"), ("not CDR, 4 more", b"\xff\xff\xff\xff\x01\x02\x03\x04")]


_BUILDERS = {"array": array_payloads, "pose": pose_payloads, "json": json_payloads,
             "clock": clock_payloads}


def payloads(t: Target, seed: int = 0) -> List[Tuple[str, bytes]]:
    """(description, bytes) of every malformed payload for ``t``, distinct, in a fixed order."""
    out, seen = [], set()
    for name, data in _BUILDERS[t.kind](t, seed):
        if data not in seen:
            seen.add(data)
            out.append((name, data))
    return out


def targets(hall_n: int, coil_n: int, hall_rail_v: float, command_reject_a: float,
            current_reject_a: float, lockstep: bool) -> List[Target]:
    """The stack's input topics (docs/interface.md): the loop's arrays, the set-point, the
    scenario events, the driver's coil faults and their acknowledgement, and in lockstep the
    plant's horizon. ``/clock`` is left out: any 8 bytes on it are a time."""
    out = [Target("hall_voltages", ARRAY, "array", hall_n, "hall", hall_rail_v),
           Target("coil_currents/command", ARRAY, "array", coil_n, "coil", command_reject_a),
           Target("coil_currents", ARRAY, "array", coil_n, "coil", current_reject_a),
           Target("setpoint", POSE, "pose"),
           Target("scenario/events", STRING, "json"),
           Target("driver/coil_faults", STRING, "json"),
           Target("driver/coil_faults/ack", STRING, "json")]
    if lockstep:
        out.append(Target("scenario/horizon", CLOCK, "clock"))
    return out


def count(plan: Dict[str, List[Tuple[str, bytes]]]) -> int:
    return sum(len(v) for v in plan.values())
