"""The graph from outside: ``maglev topic list | echo | hz`` and ``maglev service list | call``
(ros2cli has no wheel).

Subscriptions here are best effort with a deep queue (reliable and transient local for a topic
whose publishers all are transient local: latched messages arrive), and drained by polling
(direct takes, no callback per message): a terminal that cannot keep up with a 1 kHz topic drops
lines instead of slowing the stack's reliable publishers, and ``hz`` costs a few percent of a
core.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from maglev_tools import interfaces
from maglev_ros import rclpy_adapter

#: Best effort, keep last 1000: compatible with every publisher, never back-pressures one.
OBSERVER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.BEST_EFFORT)

#: Float64MultiArray label -> the node parameter listing the element names.
NAMES_PARAMETER = {"hall": "sensor_names", "coil": "coil_names", "axis": "axis_names"}
#: How long ``echo`` and ``hz`` wait for a topic to be discovered when given no time limit [s]
#: (no daemon holds the graph: on a busy machine a publisher's endpoints take seconds to come).
DISCOVERY_WAIT_S = 10.0


class GraphError(Exception):
    """Unknown topic, service or type; shown to the user as one line."""


def resolve(name: str, namespace: str) -> str:
    """An absolute name: ``pose`` in ``/maglev`` is ``/maglev/pose``; ``/x`` stays."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


class Graph:
    """Queries and observers on a ``process.Client``'s node (rclpy initialised)."""

    def __init__(self, client):
        self.client = client
        self.node = client.node
        self._names: Dict[Tuple[str, str], Tuple[Optional[List[str]], float]] = {}

    def discover(self, min_s: float = 2.0, quiet_s: float = 2.0, max_s: float = 15.0) -> None:
        """Spin until discovery has filled the graph cache: at least ``min_s``, then until the
        topics and services have not changed for ``quiet_s`` (at most ``max_s``). There is no
        daemon holding the graph (ros2cli's ``--spin-time`` case): on a busy machine the
        endpoints of a node arrive over a few seconds."""
        start = last_change = time.monotonic()
        seen = None
        while True:
            now = time.monotonic()
            graph = (self.topics(), self.services())
            if graph != seen:
                seen, last_change = graph, now
            if now - start >= max_s or (now - start >= min_s and now - last_change >= quiet_s):
                return
            self.client.executor.spin_once(timeout_sec=0.05)

    def topics(self) -> List[Tuple[str, List[str]]]:
        return sorted(self.node.get_topic_names_and_types())

    def services(self) -> List[Tuple[str, List[str]]]:
        return sorted(self.node.get_service_names_and_types())

    def topic_type(self, topic: str, wait_s: float = DISCOVERY_WAIT_S) -> str:
        """The type of a published topic (waits up to ``wait_s`` for discovery)."""
        deadline = time.monotonic() + wait_s
        while True:
            types = dict(self.node.get_topic_names_and_types()).get(topic)
            if types:
                return types[0]
            if time.monotonic() > deadline:
                known = ", ".join(t for t, _ in self.topics()) or "none"
                raise GraphError(f"unknown topic {topic} (known: {known})")
            self.client.executor.spin_once(timeout_sec=0.05)

    def element_names(self, topic: str, label: str, wait_s: float = 5.0) -> Optional[List[str]]:
        """The names of a labelled array's elements, from a node parameter (``sensor_names``,
        ``coil_names``, ``axis_names``) of the publisher or a node of the topic's namespace.
        Discovery can lag the first message: tries for up to ``wait_s`` (each node at most
        twice); None if no node has them (then asked again after 10 s)."""
        key = (topic, label)
        param = NAMES_PARAMETER.get(label)
        cached = self._names.get(key)
        if param is None or (cached is not None and (cached[0] is not None
                                                     or time.monotonic() < cached[1])):
            return cached[0] if cached else None
        names, tried, attempts = None, set(), {}
        deadline = time.monotonic() + (wait_s if cached is None else 0.0)
        ns = topic.rsplit("/", 1)[0] or "/"
        while names is None:
            candidates = [(i.node_namespace, i.node_name)
                          for i in self.node.get_publishers_info_by_topic(topic)]
            candidates += [(n_ns, n) for n, n_ns in self.node.get_node_names_and_namespaces()
                           if n_ns == ns]
            for node_ns, name in candidates:
                full = f"{node_ns.rstrip('/')}/{name}"
                if full in tried:
                    continue
                try:
                    got = self.client.get_parameters(full, [param], timeout_s=1.0)
                except TimeoutError:  # not discovered yet, or a node without parameters
                    attempts[full] = attempts.get(full, 0) + 1
                    if attempts[full] >= 2:
                        tried.add(full)
                    continue
                tried.add(full)
                if isinstance(got.get(param), list):
                    names = [str(v) for v in got[param]]
                    break
            if names is None and time.monotonic() > deadline:
                break
            self.client.executor.spin_once(timeout_sec=0.05)
        self._names[key] = (names, time.monotonic() + 10.0)
        return names

    def observe(self, topic: str, raw: bool, wait_s: float = DISCOVERY_WAIT_S) -> "Observer":
        """Subscribe to ``topic`` (its type from the graph: waits up to ``wait_s`` for it)."""
        type_name = self.topic_type(topic, wait_s)
        try:
            cls = interfaces.message_type(type_name)
        except ValueError as err:
            raise GraphError(str(err)) from None
        offered = [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]
        qos = OBSERVER_QOS
        if offered and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered):
            # latched topics (low rate: reliable costs nothing there, and DDS delivers the
            # stored messages to a reliable late joiner only)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OBSERVER_QOS.depth,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        return Observer(self.client.rclpy, self.node.context, topic, cls, type_name, raw, qos)

    def call(self, service: str, type_name: str, request_yaml: str, timeout_s: float = 10.0):
        """Call ``service`` with a request from YAML; the response message."""
        try:
            cls = interfaces.service_type(type_name)
        except ValueError as err:
            raise GraphError(str(err)) from None
        try:
            data = yaml.safe_load(request_yaml) if request_yaml.strip() else {}
        except yaml.YAMLError as err:
            raise GraphError(f"bad YAML {request_yaml!r}: {str(err).splitlines()[0]}") from None
        try:
            request = interfaces.fill(cls.Request(), data or {})
        except ValueError as err:
            raise GraphError(str(err)) from None
        offered = dict(self.node.get_service_names_and_types()).get(service)
        if offered and type_name.replace("/srv/", "/") not in [
                t.replace("/srv/", "/") for t in offered]:
            raise GraphError(f"service {service} has type {offered[0]}, not {type_name}")
        return self.client.call(cls, service, request, timeout_s)


class Observer:
    """A polled best-effort subscription on a node of its own (not in any executor)."""

    def __init__(self, rclpy, context, topic: str, cls, type_name: str, raw: bool,
                 qos: QoSProfile = OBSERVER_QOS):
        self.topic, self.type_name, self.cls = topic, type_name, cls
        self.node = rclpy.create_node(f"maglev_observer_{id(self):x}", context=context,
                                      enable_rosout=False, start_parameter_services=False)
        self.sub = self.node.create_subscription(cls, topic, lambda _m: None, qos,
                                                 raw=raw)

    def take(self) -> Iterator[Tuple[object, int]]:
        """Every message waiting now, with its receive time [ns]."""
        for msg, info in rclpy_adapter.take_all(self.sub):
            yield msg, int(info.get("received_timestamp", time.time_ns()))

    def close(self) -> None:
        self.node.destroy_node()


def format_message(msg, names: Optional[Sequence[str]] = None) -> str:
    """A message as YAML (like ``ros2 topic echo``); a labelled array's data as name: value."""
    data = interfaces.to_data(msg)
    if names is not None and isinstance(data, dict) and len(data.get("data", ())) == len(names):
        data["data"] = dict(zip(names, data["data"]))
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=100).rstrip()


def echo(graph: Graph, topic: str, write: Callable[[str], None], count: Optional[int] = None,
         timeout_s: Optional[float] = None, poll_s: float = 0.01) -> int:
    """Print ``count`` messages (all, if None) of ``topic``; returns how many were printed.
    ``timeout_s`` ends the echo after that much wall time, the wait for the topic to be
    discovered included (without it, that wait is ``DISCOVERY_WAIT_S``)."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    obs = graph.observe(topic, raw=False,
                        wait_s=DISCOVERY_WAIT_S if timeout_s is None else timeout_s)
    printed = 0
    try:
        while count is None or printed < count:
            for msg, _ in obs.take():
                names = None
                dims = getattr(getattr(msg, "layout", None), "dim", None)
                if dims:
                    names = graph.element_names(topic, dims[0].label)
                write(format_message(msg, names) + "\n---")
                printed += 1
                if count is not None and printed >= count:
                    break
            if deadline is not None and time.monotonic() > deadline:
                break
            graph.client.executor.spin_once(timeout_sec=poll_s)
    finally:
        obs.close()
    return printed


def rate_report(stamps_ns: Sequence[int]) -> Optional[Dict[str, float]]:
    """Rate statistics of receive times [ns] (None with fewer than two)."""
    if len(stamps_ns) < 2:
        return None
    gaps = [(b - a) * 1e-9 for a, b in zip(stamps_ns, stamps_ns[1:])]
    mean = (stamps_ns[-1] - stamps_ns[0]) * 1e-9 / len(gaps)
    return {"rate_hz": 1.0 / mean if mean > 0 else math.inf, "min_s": min(gaps),
            "max_s": max(gaps), "std_s": statistics.pstdev(gaps), "window": len(stamps_ns)}


def format_rate(r: Dict[str, float]) -> str:
    return (f"average rate: {r['rate_hz']:.3f}\n\tmin: {r['min_s']:.6f}s max: {r['max_s']:.6f}s "
            f"std dev: {r['std_s']:.6f}s window: {r['window']}")


def hz(graph: Graph, topic: str, write: Callable[[str], None], window: int = 10000,
       duration_s: Optional[float] = None, period_s: float = 1.0) -> Optional[Dict[str, float]]:
    """Print the receive rate of ``topic`` every ``period_s`` (over the last ``window``
    messages) until ``duration_s`` (forever if None); returns the last report."""
    if window < 2:
        raise ValueError(f"window = {window!r} is invalid: allowed an integer >= 2")
    obs = graph.observe(topic, raw=True)
    stamps: List[int] = []
    report = None
    start = next_print = time.monotonic()
    next_print += period_s
    fresh = False  # messages since the last line
    try:
        while duration_s is None or time.monotonic() - start < duration_s:
            new = [t for _, t in obs.take()]
            stamps.extend(new)
            fresh |= bool(new)
            del stamps[:-window]
            if time.monotonic() >= next_print:
                next_print += period_s
                report = rate_report(stamps) if fresh else None
                write(format_rate(report) if report else "no new messages")
                fresh = False
            graph.client.executor.spin_once(timeout_sec=0.01)
        new = [t for _, t in obs.take()]
        stamps.extend(new)
        del stamps[:-window]
        if fresh or new:
            final = rate_report(stamps)
            if final is not None and final != report:
                report = final
                write(format_rate(report))
    finally:
        obs.close()
    return report
