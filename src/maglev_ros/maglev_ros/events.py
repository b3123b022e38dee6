"""Scenario events: what a node is told to do at a given time of its own clock (docs/scenarios.md).

A scenario (``maglev scenario run``) sends each node its events ahead of time, each with the
node-clock time it takes effect at: plant time on simulated time (lockstep), wall time in real
time. The node applies an event in the cycle of that time - the plant before it senses the
sample of time t, the controller before it computes the command for that sample, the driver
before it drives the command - so that in lockstep an event lands on exactly one step, whatever
the machine's load, without an extra message per cycle.

This module is the pure part: the event record, its JSON text (the payload of a
std_msgs/String on ``scenario/events``; the status a node answers with on ``scenario/status``),
and ``Schedule``, the pending events of one node. No ROS, no clock.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Dict, List, Optional

from maglev_description.validation import fail

#: What an event does. ``parameter``: set a parameter of the node (its own checks apply);
#: ``levitate`` / ``land``: the controller's services of the same names.
KINDS = ("parameter", "levitate", "land")
NODES = ("plant", "controller", "driver")
#: Largest node-clock time an event may have [ns] (int64).
MAX_T_NS = 2 ** 63 - 1


@dataclass(frozen=True)
class Event:
    """One event: the scenario ``run`` it belongs to (a token), its ``id`` (unique within the
    run), the ``node`` it is for, the node-clock time ``t_ns`` it takes effect at, its
    ``kind``, and for ``parameter`` the ``name`` and ``value`` (JSON: bool, int, float, str or a
    list of one of them)."""

    run: str
    id: int
    node: str
    t_ns: int
    kind: str
    name: str = ""
    value: object = None

    def __post_init__(self) -> None:
        check(self)

    def to_json(self) -> str:
        return json.dumps({"run": self.run, "id": self.id, "node": self.node, "t_ns": self.t_ns,
                           "kind": self.kind, "name": self.name, "value": self.value},
                          sort_keys=True, allow_nan=False)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _valid_value(v) -> bool:
    if isinstance(v, (bool, str)) or _is_int(v):
        return True
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, list) and v:
        kinds = {type(x) for x in v}
        return len(kinds) == 1 and all(_valid_value(x) and not isinstance(x, list) for x in v)
    return False


def check(e: Event) -> None:
    """ValueError naming the field and what is allowed, for an event that is not well formed."""
    if not (isinstance(e.run, str) and 0 < len(e.run) <= 64 and e.run.isprintable()):
        fail("run", e.run, "allowed a printable token of 1-64 characters")
    if not (_is_int(e.id) and e.id >= 0):
        fail("id", e.id, "allowed an integer >= 0")
    if e.node not in NODES:
        fail("node", e.node, f"allowed one of {NODES}")
    if not (_is_int(e.t_ns) and 0 <= e.t_ns <= MAX_T_NS):
        fail("t_ns", e.t_ns, f"allowed an integer in [0, {MAX_T_NS}] (node-clock ns)")
    if e.kind not in KINDS:
        fail("kind", e.kind, f"allowed one of {KINDS}")
    if e.kind == "parameter":
        if not (isinstance(e.name, str) and e.name.strip() == e.name and e.name):
            fail("name", e.name, "allowed the non-empty name of a parameter of the node")
        if not _valid_value(e.value):
            fail("value", e.value, "allowed a finite number, a bool, a string or a non-empty "
                  "list of one of them")
    else:
        if e.node != "controller":
            fail("kind", e.kind, "levitate and land are the controller's")
        if e.name != "" or e.value is not None:
            fail("name/value", (e.name, e.value), f"{e.kind} takes none")


def from_json(text: str) -> Event:
    """The event of a ``scenario/events`` message; ValueError saying why it is not one."""
    try:
        d = json.loads(text)
    except (TypeError, ValueError) as err:
        raise ValueError(f"scenario event: not JSON ({err})") from None
    if not isinstance(d, dict):
        raise ValueError(f"scenario event: a JSON object expected, got {type(d).__name__}")
    unknown = set(d) - {"run", "id", "node", "t_ns", "kind", "name", "value"}
    if unknown:
        raise ValueError(f"scenario event: unknown fields {sorted(unknown)}")
    try:
        return Event(d.get("run"), d.get("id"), d.get("node"), d.get("t_ns"), d.get("kind"),
                     d.get("name", ""), d.get("value"))
    except ValueError as err:
        raise ValueError(f"scenario event {d.get('id')!r}: {err}") from None


def status_json(node: str, run: Optional[str], event_id: Optional[int], status: str,
                t_ns: Optional[int] = None, reason: str = "") -> str:
    """A node's answer on ``scenario/status``: ``accepted`` / ``refused`` when an event arrives,
    ``applied`` (at node-clock ``t_ns``) / ``failed`` when its time came."""
    return json.dumps({"node": node, "run": run, "id": event_id, "status": status,
                       "t_ns": t_ns, "reason": reason}, sort_keys=True)


def status_from_json(text: str) -> Dict[str, object]:
    d = json.loads(text)
    if not isinstance(d, dict) or d.get("status") not in ("accepted", "refused", "applied",
                                                          "failed"):
        raise ValueError(f"not a scenario status: {text[:200]!r}")
    return d


class Schedule:
    """The pending events of one node, in order of (time, id), for one scenario run at a time.
    ``add`` takes an event once (the same id again is ignored: a resent event; a different event
    under a known id is refused); an event of another run replaces the pending events (a new
    run); ``due(now_ns)`` hands out, once each, the events whose time has come."""

    def __init__(self, node: str) -> None:
        if node not in NODES:
            fail("node", node, f"allowed one of {NODES}")
        self.node = node
        self.run: Optional[str] = None
        self._pending: List[Event] = []
        self._known: Dict[int, Event] = {}
        self.applied = 0

    def __len__(self) -> int:
        return len(self._pending)

    @property
    def next_t_ns(self) -> Optional[int]:
        return self._pending[0].t_ns if self._pending else None

    def add(self, event: Event) -> bool:
        """True if ``event`` is new; False if it is a copy of one already known."""
        if event.node != self.node:
            fail("node", event.node, f"this schedule is {self.node!r}'s")
        if event.run != self.run:
            self.clear()
            self.run = event.run
        known = self._known.get(event.id)
        if known is not None:
            if known != event:
                fail("id", event.id, "already used by another event of this run")
            return False
        self._known[event.id] = event
        self._pending.append(event)
        self._pending.sort(key=lambda e: (e.t_ns, e.id))
        return True

    def due(self, now_ns: int) -> List[Event]:
        """The events with ``t_ns <= now_ns``, oldest first, removed from the schedule."""
        if not self._pending or self._pending[0].t_ns > now_ns:
            return []
        k = 0
        while k < len(self._pending) and self._pending[k].t_ns <= now_ns:
            k += 1
        out, self._pending = self._pending[:k], self._pending[k:]
        self.applied += len(out)
        return out

    def clear(self) -> int:
        """Forget every pending event (a new run); returns how many there were."""
        n = len(self._pending)
        self._pending = []
        self._known = {}
        return n
