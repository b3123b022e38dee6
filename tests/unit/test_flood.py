"""The flood of ``maglev faults``: at least 50 distinct payloads per input topic, and none of
them a message the stack would take. Checked with a second decoder (rosbags' typestore, not
the nodes' maglev_ros.cdr) and the contract's limits (docs/interface.md)."""

import json
import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from maglev_tools import flood

STORE = get_typestore(Stores.ROS2_JAZZY)
TARGETS = flood.targets(6, 14, 18.0, 10.0, 10.0, lockstep=True)


def decode(data: bytes, msgtype: str):
    """The message the bytes arrive as, or None if they are not one (an independent CDR
    decoder, after the middleware's padding to a multiple of 4 bytes)."""
    data = data + b"\x00" * (-len(data) % 4)
    try:
        return STORE.deserialize_cdr(data, msgtype)
    except Exception:  # noqa: BLE001 -- any failure: not a message of this type
        return None


def acceptable_array(msg, t) -> bool:
    data = np.asarray(msg.data, dtype=float)
    return len(data) == t.n and bool(np.all(np.isfinite(data))) and np.abs(data).max() <= t.limit


def acceptable_pose(msg) -> bool:
    p, o = msg.pose.position, msg.pose.orientation
    vals = [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
    if not all(math.isfinite(v) for v in vals):
        return False
    norm = math.hypot(o.x, o.y, o.z, o.w)
    in_range = abs(p.x) <= 1e-3 and abs(p.y) <= 1e-3 and abs(p.z) <= 1e-3
    return abs(norm - 1) <= 1e-3 and in_range and msg.header.frame_id in ("", "maglev_base")


def acceptable_json(text: str, topic: str) -> bool:
    """A well-formed event, coil-fault report or acknowledgement (docs/interface.md)."""
    try:
        d = json.loads(text)
    except (ValueError, RecursionError):
        return False
    if not isinstance(d, dict):
        return False
    is_int = lambda v: isinstance(v, int) and not isinstance(v, bool)  # noqa: E731
    if topic.endswith("ack"):
        return set(d) <= {"id"} and is_int(d.get("id")) and 1 <= d["id"] < 2 ** 63  # int64
    if topic.endswith("coil_faults"):
        coils = d.get("coils")
        return (set(d) <= {"id", "t_ns", "coils", "text"} and is_int(d.get("id"))
                and d["id"] >= 1 and isinstance(coils, list) and bool(coils)
                and all(isinstance(c, str) and c in "A A' B B' C C' D D' E F G H I J".split()
                        for c in coils) and isinstance(d.get("text", ""), str))
    if set(d) - {"run", "id", "node", "t_ns", "kind", "name", "value"}:
        return False
    if not (isinstance(d.get("run"), str) and is_int(d.get("id")) and d["id"] >= 0
            and d.get("node") in ("plant", "controller", "driver") and is_int(d.get("t_ns"))
            and d["t_ns"] >= 0 and d.get("kind") in ("parameter", "levitate", "land")):
        return False
    if d["kind"] == "parameter":
        return isinstance(d.get("name"), str) and bool(d["name"]) and isinstance(
            d.get("value"), (bool, int, float, str))
    return d.get("name", "") == "" and d.get("value") is None and d["node"] == "controller"


@pytest.mark.parametrize("target", TARGETS, ids=lambda t: t.topic)
def test_every_input_topic_gets_at_least_fifty_distinct_malformed_payloads(target):
    payloads = flood.payloads(target)
    datas = [d for _, d in payloads]
    assert len(set(datas)) == len(datas)  # distinct
    if target.kind != "clock":
        assert len(payloads) >= 50, len(payloads)
    else:  # the only bytes that are no time: fewer than 8 after the header
        assert len(payloads) >= 10


@pytest.mark.parametrize("target", TARGETS, ids=lambda t: t.topic)
def test_no_payload_is_a_message_the_stack_would_take(target):
    """Most payloads are messages of the topic's type, so the node must judge their content;
    none of those passes the contract's limits."""
    decoded = 0
    for name, data in flood.payloads(target):
        msg = decode(data, target.msgtype)
        if msg is None:
            continue  # not even the type
        decoded += 1
        if target.kind == "array":
            assert not acceptable_array(msg, target), name
        elif target.kind == "pose":
            assert not acceptable_pose(msg), name
        elif target.kind == "json":
            assert not acceptable_json(msg.data, target.topic), name
        else:
            pytest.fail(f"{name}: decodes as a Clock (a time the plant would run to)")
    assert decoded >= (30 if target.kind != "clock" else 0), decoded


def test_the_flood_has_the_kinds_the_faults_issue_names():
    """Wrong length, NaN, +-inf, 1e300, an empty layout, a wrong type and huge arrays."""
    names = " | ".join(n for n, _ in flood.payloads(TARGETS[0]))
    for kind in ("0 values", "7 values", "NaN", "+inf", "-inf", "1e300", "empty layout",
                 "a String", "a PoseStamped", "huge", "truncated"):
        assert kind in names, kind
