"""QoS profiles as rosbag2 writes them (``offered_qos_profiles``), and the recorder's
subscription QoS that matches what the publishers offer."""

from __future__ import annotations

from typing import Sequence

import yaml

from maglev_tools.bag.metadata import DEFAULT_DEPTH, _yaml


def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile as rosbag2 (metadata version 9) writes it: policy names in lower case,
    durations as {sec, nsec} (infinite = 9223372036 s 854775807 ns, RMW_DURATION_INFINITE)."""
    def duration(d):
        sec, nsec = divmod(int(d.nanoseconds), 10**9)
        return {"sec": sec, "nsec": nsec}

    return {"history": qos.history.name.lower(), "depth": int(qos.depth),
            "reliability": qos.reliability.name.lower(),
            "durability": qos.durability.name.lower(),
            "deadline": duration(qos.deadline), "lifespan": duration(qos.lifespan),
            "liveliness": qos.liveliness.name.lower(),
            "liveliness_lease_duration": duration(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}


def qos_yaml(profiles: Sequence[dict]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (a YAML sequence; '' if none)."""
    if not profiles:
        return ""
    return _yaml(list(profiles)).rstrip()


def _qos_list(text) -> list:
    """The offered QoS profiles of a channel's metadata string ([] if none or unreadable)."""
    try:
        out = yaml.safe_load(text or "") or []
    except yaml.YAMLError:
        return []
    return out if isinstance(out, list) else []


def subscription_qos(offered: Sequence, depth: int = DEFAULT_DEPTH):
    """A QoS that matches every offered profile (rosbag2's rule): reliable if all publishers are
    reliable, else best effort; transient local if all are, else volatile; keep last ``depth``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    transient = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable or not offered
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
        else DurabilityPolicy.VOLATILE)
