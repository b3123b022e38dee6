"""Scenario files: a timed experiment on plant time (docs/scenarios.md).

``load(path)`` reads and checks a scenario before anything starts: a malformed file raises
``ScenarioError`` with the line and the reason. The result is plain data (``Scenario``); running
it is ``maglev_tools.scenario_run``. No ROS here.

A scenario is a list of events, each at a plant time: ``at: T`` (from the start of the run) or
``after: D`` (from the previous event's time). ``wait_until`` holds the timeline until a
condition on the pose has held for its ``for`` (its time is the sample after that), ``end``
closes it;
``expect`` bounds the step-table metrics of the recorded run.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple

import yaml

from maglev_ros import events
from maglev_tools import units

AXES = ("x", "y", "z", "roll", "pitch", "yaw")
NODES = events.NODES
ACTIONS = ("levitate", "land", "step", "set", "wait_until", "record", "end")
#: The step-table metrics ``expect`` may bound (maglev_tools.plot.step_table, plus the largest
#: delivered coil current over the step's hold).
METRICS = ("rise_ms", "settling_ms", "overshoot_pct", "precision", "precision_true",
           "peak_current_a")
WAIT_TOPICS = ("pose/truth", "pose")
TOP_KEYS = ("scenario", "description", "parameters", "record", "events", "expect",
            "expect_for")
#: The control laws a scenario's ``expect_for`` may name (the controller's ``control_law``).
LAWS = ("ipd", "lqg")


class ScenarioError(ValueError):
    """A scenario file that is refused: ``line`` (1-based, None: the file as a whole)."""

    def __init__(self, path, line: Optional[int], reason: str):
        self.path, self.line, self.reason = str(path), line, reason
        super().__init__(f"{self.path}:{line}: {reason}" if line else f"{self.path}: {reason}")


@dataclass(frozen=True)
class Event:
    """One entry of the timeline: ``kind`` (ACTIONS), when (``at_s`` or ``after_s``), the
    checked arguments and the line it came from."""

    kind: str
    line: int
    at_s: Optional[float] = None
    after_s: Optional[float] = None
    axis: str = ""
    value: object = None          # step: SI value; set: the parameter's value
    node: str = ""                # set: the node
    name: str = ""                # set: the parameter
    topic: str = ""               # wait_until
    within: float = 0.0           # wait_until: band, SI
    of: Optional[float] = None    # wait_until: target, SI (None: the axis's set-point)
    hold_s: float = 0.0           # wait_until: how long the condition must hold
    timeout_s: float = 0.0        # wait_until
    recording: Optional[bool] = None  # record: True start, False stop


@dataclass(frozen=True)
class Bound:
    axis: str    # an axis, or "all"
    metric: str
    low: Optional[float]
    high: Optional[float]
    line: int


@dataclass
class Scenario:
    path: pathlib.Path
    name: str
    description: str = ""
    parameters: Dict[str, Dict[str, object]] = field(default_factory=dict)
    record: object = "all"   # "all", "none" or a list of topic names
    events: List[Event] = field(default_factory=list)
    expect: List[Bound] = field(default_factory=list)
    #: per control law, the bounds that replace ``expect`` when the controller runs that law
    expect_for: Dict[str, List[Bound]] = field(default_factory=dict)

    @property
    def law(self) -> str:
        """The control law the run's controller starts with (``parameters.controller
        .control_law``; the node's default otherwise)."""
        return str(self.parameters.get("controller", {}).get("control_law", "ipd"))

    def bounds(self) -> List[Bound]:
        """The bounds of the verdict: ``expect_for[law]`` if the file has it, else
        ``expect``."""
        return self.expect_for.get(self.law, self.expect)

    def with_law(self, law: str) -> "Scenario":
        """This scenario with the controller starting in ``law`` (ValueError for a law not in
        LAWS)."""
        if law not in LAWS:
            raise ValueError(f"control_law = {law!r} is invalid: allowed {', '.join(LAWS)}")
        params = {node: dict(values) for node, values in self.parameters.items()}
        params.setdefault("controller", {})["control_law"] = law
        return dataclasses.replace(self, parameters=params)

    def timeline(self, wait_times: Optional[Dict[int, float]] = None) -> List[Tuple[float, Event]]:
        """(time s, event) in order, up to the first ``wait_until`` whose time is not in
        ``wait_times`` ({index of the event: the time its condition gave}). The wait itself is
        listed at the time it starts."""
        out, t = [], 0.0
        for k, e in enumerate(self.events):
            t = e.at_s if e.at_s is not None else t + e.after_s
            out.append((t, e))
            if e.kind == "wait_until":
                if wait_times is None or k not in wait_times:
                    break
                t = wait_times[k]
        return out


# --- YAML with line numbers --------------------------------------------------------------------

class _Map(dict):
    line = 0
    key_lines: Dict[str, int]


class _Seq(list):
    line = 0
    item_lines: List[int]


class _Loader(yaml.SafeLoader):
    def construct_mapping(self, node, deep=False):
        m = _Map()
        m.line = node.start_mark.line + 1
        m.key_lines = {}
        for key_node, value_node in node.value:
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, str):
                raise ScenarioError("", key_node.start_mark.line + 1,
                                    f"key {key!r} is not a name")
            if key in m:
                raise ScenarioError("", key_node.start_mark.line + 1, f"{key!r} given twice")
            m[key] = self.construct_object(value_node, deep=True)
            m.key_lines[key] = key_node.start_mark.line + 1
        return m

    def construct_sequence(self, node, deep=False):
        s = _Seq(self.construct_object(child, deep=True) for child in node.value)
        s.line = node.start_mark.line + 1
        s.item_lines = [child.start_mark.line + 1 for child in node.value]
        return s


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                        _Loader.construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG,
                        _Loader.construct_sequence)


# --- checks --------------------------------------------------------------------------------------

class _Checker:
    def __init__(self, path):
        self.path = path

    def fail(self, line, reason) -> None:
        raise ScenarioError(self.path, line, reason)

    def mapping(self, v, line, what) -> _Map:
        if not isinstance(v, dict):
            self.fail(line, f"{what} must be a mapping, got {_kind(v)}")
        return v

    def keys(self, m: _Map, allowed, required=(), what="") -> None:
        for k in m:
            if k not in allowed:
                self.fail(m.key_lines.get(k, m.line),
                          f"unknown key {k!r}{' in ' + what if what else ''}; allowed: "
                          f"{', '.join(allowed)}")
        for k in required:
            if k not in m:
                self.fail(m.line, f"{what or 'this entry'} needs {k!r}")

    def quantity(self, v, kind, line, what, low=None) -> float:
        if isinstance(v, bool):
            self.fail(line, f"{what} = {v!r} is not a quantity")
        if isinstance(v, (int, float)):
            x = float(v)
        elif isinstance(v, str):
            try:
                x = units.parse(v, kind)
            except ValueError as err:
                self.fail(line, f"{what}: {err}")
        else:
            self.fail(line, f"{what} = {v!r} is not a quantity")
        if not math.isfinite(x):
            self.fail(line, f"{what} = {v!r} is not finite")
        if low is not None and x < low:
            self.fail(line, f"{what} = {v!r} is invalid: allowed >= {low:g}")
        return x


def _kind(v) -> str:
    return "nothing" if v is None else type(v).__name__


def _line(m, key) -> int:
    return m.key_lines.get(key, m.line) if isinstance(m, _Map) else 0


def _event(c: _Checker, item, line: int) -> Event:
    m = c.mapping(item, line, "an event")
    when = [k for k in ("at", "after") if k in m]
    actions = [k for k in m if k in ACTIONS]
    c.keys(m, ("at", "after") + ACTIONS, what="an event")
    if len(when) != 1:
        c.fail(m.line, "an event needs exactly one of 'at' (plant time from the start) or "
                       "'after' (time after the previous event)")
    if len(actions) != 1:
        c.fail(m.line, f"an event needs exactly one action of {', '.join(ACTIONS)}")
    kind = actions[0]
    t = c.quantity(m[when[0]], "time", _line(m, when[0]), when[0], low=0.0)
    at = t if when[0] == "at" else None
    after = t if when[0] == "after" else None
    args = m[kind]
    aline = _line(m, kind)
    if kind in ("levitate", "land", "end"):
        if args not in (None, {}):
            c.fail(aline, f"{kind} takes no arguments ({kind}: {{}})")
        return Event(kind, m.line, at, after)
    if kind == "record":
        if args not in ("start", "stop"):
            c.fail(aline, f"record = {args!r} is invalid: allowed start or stop")
        return Event(kind, m.line, at, after, recording=args == "start")
    a = c.mapping(args, aline, kind)
    if kind == "step":
        c.keys(a, ("axis", "value"), ("axis", "value"), "step")
        axis = a["axis"]
        if axis not in AXES:
            c.fail(_line(a, "axis"), f"axis = {axis!r} is invalid: allowed {', '.join(AXES)}")
        value = c.quantity(a["value"], units.kind_of(axis), _line(a, "value"), "value")
        return Event(kind, m.line, at, after, axis=axis, value=value)
    if kind == "set":
        c.keys(a, ("node", "name", "value"), ("node", "name", "value"), "set")
        if a["node"] not in NODES:
            c.fail(_line(a, "node"), f"node = {a['node']!r} is invalid: allowed "
                                     f"{', '.join(NODES)}")
        if not (isinstance(a["name"], str) and a["name"].strip()):
            c.fail(_line(a, "name"), f"name = {a['name']!r} is not a parameter name")
        value = a["value"]
        if isinstance(value, _Seq):
            value = list(value)
        try:  # what the node will take: the event's own check (maglev_ros.events)
            events.Event("check", 0, a["node"], 0, "parameter", a["name"], value)
        except ValueError as err:
            c.fail(_line(a, "value" if "value =" in str(err) else "name"), str(err))
        return Event(kind, m.line, at, after, node=a["node"], name=a["name"], value=value)
    # wait_until
    c.keys(a, ("topic", "axis", "within", "of", "for", "timeout"), ("axis", "within", "timeout"),
           "wait_until")
    topic = a.get("topic", "pose/truth")
    if topic not in WAIT_TOPICS:
        c.fail(_line(a, "topic"), f"topic = {topic!r} is invalid: allowed "
                                  f"{', '.join(WAIT_TOPICS)}")
    axis = a["axis"]
    if axis not in AXES:
        c.fail(_line(a, "axis"), f"axis = {axis!r} is invalid: allowed {', '.join(AXES)}")
    kind_u = units.kind_of(axis)
    within = c.quantity(a["within"], kind_u, _line(a, "within"), "within", low=0.0)
    of = (None if a.get("of", "setpoint") == "setpoint"
          else c.quantity(a["of"], kind_u, _line(a, "of"), "of"))
    hold = c.quantity(a.get("for", 0.0), "time", _line(a, "for"), "for", low=0.0)
    timeout = c.quantity(a["timeout"], "time", _line(a, "timeout"), "timeout", low=0.0)
    if timeout <= 0:
        c.fail(_line(a, "timeout"), "timeout must be > 0")
    return Event(kind, m.line, at, after, axis=axis, topic=topic, within=within, of=of,
                 hold_s=hold, timeout_s=timeout)


def _expect(c: _Checker, v, line: int, what: str = "expect") -> List[Bound]:
    m = c.mapping(v, line, what)
    out = []
    for axis, metrics in m.items():
        aline = _line(m, axis)
        if axis not in AXES + ("all",):
            c.fail(aline, f"expect: {axis!r} is not an axis ({', '.join(AXES)}) or 'all'")
        mm = c.mapping(metrics, aline, f"expect.{axis}")
        for metric, bounds in mm.items():
            mline = _line(mm, metric)
            if metric not in METRICS:
                c.fail(mline, f"expect.{axis}: {metric!r} is not a metric; allowed: "
                              f"{', '.join(METRICS)}")
            b = c.mapping(bounds, mline, f"expect.{axis}.{metric}")
            c.keys(b, ("min", "max"), what=f"expect.{axis}.{metric}")
            if not b:
                c.fail(mline, f"expect.{axis}.{metric} needs min and/or max")
            lo = hi = None
            for key in b:
                x = b[key]
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    c.fail(_line(b, key), f"expect.{axis}.{metric}.{key} = {x!r} is not a "
                                          "finite number")
                if key == "min":
                    lo = float(x)
                else:
                    hi = float(x)
            if lo is not None and hi is not None and lo > hi:
                c.fail(mline, f"expect.{axis}.{metric}: min {lo:g} > max {hi:g}")
            out.append(Bound(axis, metric, lo, hi, mline))
    return out


def parse(text: str, path="<scenario>") -> Scenario:
    """The scenario in ``text``; ScenarioError with the line and the reason."""
    c = _Checker(path)
    try:
        doc = yaml.load(text, Loader=_Loader)  # noqa: S506 -- a SafeLoader with line marks
    except ScenarioError as err:
        raise ScenarioError(path, err.line, err.reason) from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        raise ScenarioError(path, mark.line + 1 if mark else None,
                            f"not YAML: {getattr(err, 'problem', None) or err}") from None
    m = c.mapping(doc, 1, "a scenario")
    c.keys(m, TOP_KEYS, ("events",), "a scenario")
    name = m.get("scenario", pathlib.Path(str(path)).stem)
    if not isinstance(name, str) or not name.strip():
        c.fail(_line(m, "scenario"), f"scenario = {name!r} is not a name")
    description = m.get("description", "")
    if not isinstance(description, str):
        c.fail(_line(m, "description"), "description must be text")
    params: Dict[str, Dict[str, object]] = {}
    if "parameters" in m:
        pm = c.mapping(m["parameters"], _line(m, "parameters"), "parameters")
        for node, values in pm.items():
            if node not in NODES:
                c.fail(_line(pm, node), f"parameters: {node!r} is not a node "
                                        f"({', '.join(NODES)})")
            vm = c.mapping(values, _line(pm, node), f"parameters.{node}")
            params[node] = {k: (list(v) if isinstance(v, list) else v) for k, v in vm.items()}
    record = m.get("record", "all")
    if isinstance(record, list):
        if not all(isinstance(t, str) and t.strip() for t in record) or not record:
            c.fail(_line(m, "record"), "record: a list of topic names, all, or none")
        record = list(record)
    elif record not in ("all", "none"):
        c.fail(_line(m, "record"), f"record = {record!r} is invalid: allowed all, none or a "
                                   "list of topic names")
    items = m["events"]
    if not isinstance(items, list) or not items:
        c.fail(_line(m, "events"), "events must be a non-empty list")
    events = [_event(c, item, items.item_lines[k]) for k, item in enumerate(items)]
    t = 0.0
    for k, e in enumerate(events):
        if e.at_s is not None:
            if e.at_s < t and not any(p.kind == "wait_until" for p in events[:k]):
                c.fail(e.line, f"at {e.at_s:g} s is before the previous event ({t:g} s): the "
                               "events are in time order")
            t = e.at_s
        else:
            t += e.after_s
        if e.kind == "end" and k != len(events) - 1:
            c.fail(e.line, "end must be the last event")
    if events[-1].kind != "end":
        c.fail(events[-1].line, "the last event must be end (end: {})")
    if any(e.at_s is not None for k, e in enumerate(events)
           if any(p.kind == "wait_until" for p in events[:k])):
        first = next(e for k, e in enumerate(events) if e.at_s is not None
                     and any(p.kind == "wait_until" for p in events[:k]))
        c.fail(first.line, "after a wait_until, times are relative: use 'after'")
    recording = True
    for e in events:
        if e.kind == "record":
            if e.recording == recording:
                c.fail(e.line, f"record: {'start' if recording else 'stop'} while already "
                               f"{'recording' if recording else 'stopped'}")
            recording = e.recording
    if record == "none" and any(e.kind == "record" for e in events):
        c.fail(_line(m, "record"), "record: none, but the events start or stop a recording")
    expect = _expect(c, m["expect"], _line(m, "expect")) if "expect" in m else []
    expect_for: Dict[str, List[Bound]] = {}
    if "expect_for" in m:
        em = c.mapping(m["expect_for"], _line(m, "expect_for"), "expect_for")
        for law, block in em.items():
            if law not in LAWS:
                c.fail(_line(em, law), f"expect_for: {law!r} is not a control law "
                                       f"({', '.join(LAWS)})")
            expect_for[law] = _expect(c, block, _line(em, law), f"expect_for.{law}")
    law = params.get("controller", {}).get("control_law", "ipd")
    if law not in LAWS:
        c.fail(_line(m, "parameters"), f"parameters.controller.control_law = {law!r} is "
                                       f"invalid: allowed {', '.join(LAWS)}")
    return Scenario(pathlib.Path(str(path)), name.strip(), description, params, record, events,
                    expect, expect_for)


def load(path) -> Scenario:
    """The scenario file at ``path``; ScenarioError (line, reason) if it is refused."""
    p = pathlib.Path(path)
    try:
        text = p.read_text()
    except OSError as err:
        raise ScenarioError(p, None, f"cannot read it: {err.strerror or err}") from None
    return parse(text, p)


def check_bounds(scenario: Scenario, rows: List[dict]) -> List[str]:
    """The ``expect`` bounds that the step table ``rows`` (one per step: axis and metrics)
    break, as sentences; [] when every one holds. An axis with a bound but no step fails. The
    bounds are those of the controller's law (``Scenario.bounds``)."""
    failures = []
    for b in scenario.bounds():
        axes = AXES if b.axis == "all" else (b.axis,)
        steps = [r for r in rows if r["axis"] in axes]
        if not steps:
            if b.axis != "all":
                failures.append(f"expect.{b.axis}.{b.metric} (line {b.line}): no step of "
                                f"{b.axis} in the run")
            continue
        for r in steps:
            v = r.get(b.metric)
            where = f"the {r['axis']} step at {r['t_s']:.3f} s"
            if v is None or not math.isfinite(v):
                failures.append(f"expect.{b.axis}.{b.metric} (line {b.line}): {where} has no "
                                f"{b.metric}")
            elif b.low is not None and v < b.low:
                failures.append(f"expect.{b.axis}.{b.metric} (line {b.line}): {where}: "
                                f"{v:.4g} < min {b.low:g}")
            elif b.high is not None and v > b.high:
                failures.append(f"expect.{b.axis}.{b.metric} (line {b.line}): {where}: "
                                f"{v:.4g} > max {b.high:g}")
    return failures
