"""``maglev scenario run``: a scenario (maglev_tools.scenario) played on the running stack.

The runner starts the three nodes, records the bag in this process, and sends each node its
events ahead of time, each with the node-clock time it takes effect at (maglev_ros.events).
Attached (``--attach``), it starts nothing: it plays in real time on the stack that runs
already (a ``maglev up`` of this host, or the domain it is told, on another host too), sets the
scenario's ``parameters`` on the running nodes and puts them back afterwards, and leaves the
stack running.

Lockstep (simulated time): event times are plant times. The plant runs with
``lockstep_horizon``: it senses and publishes no sample later than the newest time the runner
sends on ``scenario/horizon``. The runner keeps that horizon

- below every event not yet accepted by its node (an event is in the node's schedule before the
  sample of its time exists, so it lands on exactly that step);
- within ``LEAD_S`` of the last truth pose the recorder took (the recorder never falls more
  than a bounded number of steps behind, and loses nothing);
- during a ``wait_until``, no further than the next event's ``after`` beyond the last sample it
  judged (so the event after the wait can still be placed exactly);
- one step before ``end``.

Nothing on this path depends on the wall clock: a stall is reported (and the run fails with the
reason) but never changes what is computed. So one seed and one scenario give the same bytes on
every loop topic, run after run.

Real time: event times are wall times from a start ``REALTIME_START_S`` after the stack is
ready; the report says how late each event was applied (the node's clock at the cycle that
applied it, against the time it was given).

``record: stop`` / ``start`` choose what is written, not what is received: a loop message is
written when its sample's time is in a recorded span (the k-th message of an array topic is
sample k's in lockstep, where every sample is answered once; a pose by its stamp; anything else,
and everything in real time, by the time it was taken).
"""

from __future__ import annotations

import json
import math
import pathlib
import signal
import tempfile
import threading
import time
import uuid
from collections import deque
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from maglev_ros import cdr, contract, events as ev
from maglev_tools import bag, host, plot, process, scenario as sc, soak

#: Lockstep: how far the plant may run ahead of the recorder's last truth pose [s].
LEAD_S = 0.1
#: Real time: the scenario's time 0, after the stack is ready [s of wall time].
REALTIME_START_S = 1.0
#: Real time: the driver's watchdog timeout (the node's default is 0.02 s): the recorder shares
#: the two cores with the loop (docs/interface.md).
REALTIME_COMMAND_TIMEOUT_S = 0.1
#: How long the runner's thread waits for its own messages between looks at the poses [s]:
#: lockstep, short (each look may let the plant run on); real time, longer (the events go out
#: ahead with their times, and each wait of rclpy's executor costs CPU the recorder needs).
LOOK_S = {True: 0.002, False: 0.01}
#: Real time: the run starts once the recorder took the truth poses of this much wall time
#: [s] at least as fast as one every LOOP_RATE_SLACK plant periods (the controller refuses to
#: levitate a loop slower than 1.5 periods per sample over its last 100 samples).
LOOP_RATE_WINDOW_S = 0.2
LOOP_RATE_SLACK = 1.25
#: Wall time without progress after which a run is given up (the reason is reported) [s].
STALL_S = 30.0
#: The loop topics (relative): one message per sample each in lockstep, except the pose (one
#: per usable sample).
LOOP_TOPICS = (contract.HALL_VOLTAGES, contract.COIL_COMMAND, contract.COIL_CURRENTS,
               contract.POSE, contract.POSE_TRUTH, contract.REFERENCE, contract.AXIS_EFFORTS)
PER_SAMPLE = (contract.HALL_VOLTAGES, contract.COIL_COMMAND, contract.COIL_CURRENTS,
              contract.POSE_TRUTH, contract.REFERENCE, contract.AXIS_EFFORTS)
STAMPED = (contract.POSE, contract.POSE_TRUTH, contract.REFERENCE)
#: The nodes a run plays on; each takes the events and answers on the status topic.
NODES = tuple(name for _, name in process.NODES)
#: Exit codes of ``maglev scenario run``.
OK, EXPECT_FAILED, NOT_RUN = 0, 1, 2


class RunError(Exception):
    """The run could not complete (exit 2); the message says why."""


@dataclass
class Report:
    """What a run gives: the bag, the step table (with peak_current_a), the failed bounds, the
    events with the time each was applied, and what was recorded."""

    scenario: str
    bag: str
    lockstep: bool
    steps: List[Dict[str, object]] = field(default_factory=list)
    failures: List[str] = field(default_factory=list)
    events: List[Dict[str, object]] = field(default_factory=list)
    waits: List[Dict[str, object]] = field(default_factory=list)
    counts: Dict[str, int] = field(default_factory=dict)
    plant_time_s: float = 0.0
    png: str = ""
    bounds: int = 0
    t0_s: float = 0.0  # real time: the wall time (s since the epoch) of the scenario's 0
    #: real time: the loop's answers on time over the run (the plant's per-second
    #: /diagnostics, received during it) and the host's steal meanwhile (maglev_tools.host):
    #: a step response measured on a late loop says more about the machine than the controller
    loop_on_time_pct: Optional[float] = None
    loop_unanswered: Optional[int] = None
    host_steal_ms_per_s: Optional[float] = None

    @property
    def exit_code(self) -> int:
        return EXPECT_FAILED if self.failures else OK

    def as_dict(self) -> Dict[str, object]:
        return {"scenario": self.scenario, "bag": self.bag, "png": self.png,
                "lockstep": self.lockstep, "steps": self.steps, "failures": self.failures,
                "events": self.events, "waits": self.waits, "counts": self.counts,
                "plant_time_s": self.plant_time_s, "t0_s": self.t0_s,
                "loop_on_time_pct": self.loop_on_time_pct,
                "loop_unanswered": self.loop_unanswered,
                "host_steal_ms_per_s": self.host_steal_ms_per_s,
                "passed": not self.failures}


# --- pure parts: the plan, the record spans, the wait condition ----------------------------

@dataclass(frozen=True)
class Action:
    """Something the caller does itself during the run (``maglev faults``: a flood, a refused
    request, a lost clock): ``do(run)`` is called once the run's time reaches ``t_s`` (lockstep:
    the recorder's newest truth pose; real time: the wall time since the scenario's 0). It
    may spin ``run.client``. Lockstep: the plant waits at the step before ``t_s`` while the
    action runs, so what it does lands between two exact steps."""

    t_s: float
    do: Callable[["_Run"], None]


@dataclass
class Planned:
    """A node event of the timeline: the scenario entry it came from and the node event."""

    index: int
    entry: sc.Event
    event: ev.Event


def node_events(run: str, index: int, entry: sc.Event, t_ns: int) -> List[ev.Event]:
    """The node events of scenario entry ``index`` at node time ``t_ns`` (none for the
    runner's own entries: record, wait_until, end)."""
    if entry.kind in ("levitate", "land"):
        return [ev.Event(run, index, "controller", t_ns, entry.kind)]
    if entry.kind == "step":
        return [ev.Event(run, index, "controller", t_ns, "parameter",
                         f"setpoint.{entry.axis}", float(entry.value))]
    if entry.kind == "set":
        return [ev.Event(run, index, entry.node, t_ns, "parameter", entry.name, entry.value)]
    return []


def on_grid(t_s: float, dt_ns: int) -> int:
    """Time ``t_s`` [s] as node-clock ns on the plant's step grid (the nearest step)."""
    return int(round(t_s * 1e9 / dt_ns)) * dt_ns


class Spans:
    """The recorded spans of time: recording from 0 until a ``record: stop``, again from a
    ``record: start``; ``open_until`` is how far the timeline is known."""

    def __init__(self) -> None:
        self.edges: List[Tuple[int, bool]] = []  # (t_ns, recording from then on)

    def set(self, t_ns: int, recording: bool) -> None:
        self.edges.append((t_ns, recording))

    def recording(self, t_ns: int) -> bool:
        on = True
        for t, state in self.edges:
            if t_ns >= t:
                on = state
            else:
                break
        return on


class CountRate:
    """Whether a stream runs at its rate, from a running count of its messages read at times of
    one's choosing: ``observe(t_s, count)`` is True once the last ``window_s`` [s] brought at
    least one message per ``slack`` periods ``period_s``. (The controller's LoopRate judges the
    times of its own samples; here only counts are known, so the window is one of time.)"""

    def __init__(self, period_s: float, window_s: float, slack: float) -> None:
        for name, v in (("period_s", period_s), ("window_s", window_s), ("slack", slack)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r} is invalid: allowed (0, inf)")
        self.period_s, self.window_s, self.slack = period_s, window_s, slack
        self._seen: deque = deque()  # (t_s, count)

    def observe(self, t_s: float, count: int) -> bool:
        seen = self._seen
        seen.append((t_s, count))
        while len(seen) > 1 and t_s - seen[1][0] >= self.window_s:
            seen.popleft()  # the oldest reading that still spans the window stays first
        t0, n0 = seen[0]
        span = t_s - t0
        return span >= self.window_s and (count - n0) * self.slack * self.period_s >= span


class Hold:
    """A ``wait_until`` judged sample by sample: ``feed(t_ns, value)`` returns the time the
    condition has held ``for`` without a break (None until then)."""

    def __init__(self, target: float, within: float, hold_ns: int) -> None:
        self.target, self.within, self.hold_ns = target, within, hold_ns
        self.since: Optional[int] = None

    def feed(self, t_ns: int, value: float) -> Optional[int]:
        if math.isfinite(value) and abs(value - self.target) <= self.within:
            if self.since is None:
                self.since = t_ns
            if t_ns - self.since >= self.hold_ns:
                return t_ns
        else:
            self.since = None
        return None


class Judge:
    """A ``wait_until`` on the poses of ``topic``: ``judge(topic, t_ns, pose6)`` gives the time
    the condition completed (None until then); ``horizon(limit)`` is how far the lockstep plant
    may run meanwhile: if the next sample completes the wait, the next event is ``gap_ns`` after
    the sample that follows it, and the plant must not have sensed that one yet."""

    def __init__(self, topic: str, axis: int, start_ns: int, hold: Hold, gap_ns: int,
                 deadline_ns: int, dt_ns: int) -> None:
        self.topic, self.axis, self.start_ns, self.hold = topic, axis, start_ns, hold
        self.gap_ns, self.deadline_ns, self.dt_ns = gap_ns, deadline_ns, dt_ns
        self.judged = start_ns - dt_ns  # the newest sample judged

    def __call__(self, topic: str, t_ns: int, pose) -> Optional[int]:
        if topic != self.topic:
            return None
        self.judged = max(self.judged, t_ns)
        return None if t_ns < self.start_ns else self.hold.feed(t_ns, float(pose[self.axis]))

    def horizon(self, limit: int) -> int:
        return min(limit, self.judged + self.dt_ns + self.gap_ns, self.deadline_ns)


def peak_currents(path, rows: List[Dict[str, object]], lockstep: bool,
                  responses: Optional[plot.Responses] = None) -> None:
    """Add ``peak_current_a`` to each step row: the largest |delivered coil current| from the
    step to the end of its hold (the k-th coil_currents message is sample k's in lockstep; in
    real time its place comes from the time the recorder took it, mapped onto the truth's stamps
    through the truth's own receive times: the message has no stamp, so it is placed only as
    closely as the recorder took messages, which it does in batches). ``responses``: the bag's
    ``plot.load`` when the caller has it already."""
    r = plot.load(path) if responses is None else responses
    ns = r.namespace
    currents, logs, truth_logs = [], [], []
    for topic, _, log_ns, raw in bag.read(path, topics=[f"{ns}/{contract.COIL_CURRENTS}",
                                                         f"{ns}/{contract.POSE_TRUTH}"],
                                          raw=True):
        if topic.endswith(contract.COIL_CURRENTS):
            try:
                values = cdr.decode_array(raw)[1]  # from the bytes, as plot.load reads
            except ValueError:  # a malformed message the bag kept
                continue
            currents.append(np.max(np.abs(np.asarray(values, dtype=float))))
            logs.append(log_ns)
        else:
            truth_logs.append(log_ns)
    peak = np.array(currents)
    if lockstep and len(peak) == len(r.t):
        t = r.t
    else:
        t = np.interp(np.array(logs, float), np.array(truth_logs, float), r.t)
    for row in rows:
        start = row["t_s"]
        end = start + row.get("hold_s", 0.5)
        sel = (t >= start) & (t < end)
        row["peak_current_a"] = float(peak[sel].max()) if sel.any() else math.nan


# --- the run ---------------------------------------------------------------------------------

class _Run:
    def __init__(self, scenario: sc.Scenario, out: pathlib.Path, lockstep: bool,
                 namespace: str, log_dir: pathlib.Path, write: Callable[[str], None],
                 actions: Sequence[Action] = (), attach: bool = False):
        if attach and lockstep:
            raise RunError("a running stack is played in real time: --attach takes no "
                           "--lockstep (a lockstep run starts its own stack)")
        self.s = scenario
        self.attach = attach
        self.actions = deque(sorted(actions, key=lambda a: a.t_s))
        self._progress_wall = time.monotonic()
        self.out = out
        self.lockstep = lockstep
        self.ns = "/" + namespace.strip("/")
        self.write = write
        self.t_wall0 = time.monotonic()
        self.token = uuid.uuid4().hex[:16]
        rate = float(scenario.parameters.get("plant", {}).get("rate_hz", 1000.0))
        self.dt_ns = int(round(1e9 / rate))
        params = {node: dict(values) for node, values in scenario.parameters.items()}
        if lockstep:
            params.setdefault("plant", {}).update(lockstep_horizon=True,
                                                  lockstep_wait_subscribers=1)
        elif not attach:  # a running stack keeps the watchdog its user gave it
            params.setdefault("driver", {}).setdefault("command_timeout_s",
                                                       REALTIME_COMMAND_TIMEOUT_S)
        #: attached: the scenario's parameters, set on the running nodes at the start, and the
        #: values they had, put back at the stop
        self.params = {node: values for node, values in params.items() if values}
        self.restore: Dict[str, Dict[str, object]] = {}
        self.stack: Optional[process.Stack] = None
        if attach:  # the user's domain, or the running `maglev up`'s
            self.domain_id = int(process.apply_ros_environment()["ROS_DOMAIN_ID"])
        else:
            self.domain_id = process.fresh_domain_id()
            process.apply_ros_environment(self.domain_id)
            self.stack = process.Stack(domain_id=self.domain_id, lockstep=lockstep,
                                       namespace=self.ns, log_dir=log_dir, params=params)
        self.log_dir = log_dir
        self.client = self.recorder = self.thread = None
        self.record_error: Optional[BaseException] = None
        self.statuses: Dict[Tuple[str, int], Dict[str, object]] = {}
        self._refusals: List[Tuple[str, int, str, Dict[str, object]]] = []  # refused or failed
        self._bound: Tuple[tuple, float] = ((), 0)  # _limit's bound of the unaccepted events
        self._rate: Optional[CountRate] = None  # _loop_at_rate
        self.diag: Dict[str, Tuple[int, str, Dict[str, str]]] = {}
        self.loop_seconds = soak.Seconds()  # the plant's per-second reports, by wall time [s]
        self.taps: deque = deque()
        self.spans = Spans()
        self.horizon_ns = -1
        self.t0_ns = 0  # real time: the wall time of the scenario's time 0
        self.topic = {t: f"{self.ns}/{t}" for t in LOOP_TOPICS}
        self.truth_ns = -1  # the newest truth pose taken by the recorder
        self.pose_ns = -1

    def say(self, text: str) -> None:
        self.write(f"[{time.monotonic() - self.t_wall0:5.1f} s] {text}")

    # -- ROS plumbing --
    def start(self) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        # the compiled pose conversions load before the nodes start, not in the first wait
        # (seconds of CPU with the interpreter held, while the recorder must keep up)
        cdr.read_raw_pose(cdr.PoseEncoder().encode((0.0,) * 6, 0, 0))
        if self.attach:
            self.say(f"scenario {self.s.name}: the running stack in {self.ns} (real time), "
                     f"ROS_DOMAIN_ID={self.domain_id}")
        else:
            mode = ("lockstep" if self.lockstep else
                    f"real time, driver watchdog {REALTIME_COMMAND_TIMEOUT_S * 1e3:.0f} ms")
            self.say(f"scenario {self.s.name}: plant, controller, driver in {self.ns} ({mode}), "
                     f"ROS_DOMAIN_ID={self.domain_id}")
            self.stack.start(("controller", "driver") if self.lockstep
                             else ("plant", "controller", "driver"))
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.client = process.Client("maglev_scenario", namespace=self.ns)
        if self.attach:
            self._attach()
        node = self.client.node
        self._events_pub = node.create_publisher(String, f"{self.ns}/{contract.SCENARIO_EVENTS}",
                                                 contract.EVENTS_QOS)
        self._horizon_pub = (node.create_publisher(Clock, f"{self.ns}/{contract.HORIZON}",
                                                   contract.HORIZON_QOS)
                             if self.lockstep else None)
        self._status_sub = node.create_subscription(
            String, f"{self.ns}/{contract.SCENARIO_STATUS}", self._on_status,
            contract.STATUS_QOS)
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                 10)
        record = self.s.record
        topics = () if record == "all" else (
            [self.topic[contract.POSE_TRUTH], self.topic[contract.POSE]]
            + ([] if record == "none" else list(record)))
        self._record_only = None if record == "all" else (
            set() if record == "none" else {self._full(t) for t in record})
        self.recorder = bag.Recorder(self.out, topics, all_topics=record == "all",
                                     namespace=self.ns, log=self.say,
                                     tap=self._tapped(),
                                     on_message=self._on_tap, gate=self._gate)
        self.thread = threading.Thread(target=self._record, name="recorder", daemon=True)
        self.thread.start()
        self.client.activate_driver(timeout_s=60.0)
        if self.stack is not None and self.lockstep:
            self.stack.start(("plant",))
        if not self.client.wait_for_nodes(NODES, timeout_s=60.0):
            raise RunError("the nodes did not all join the graph within 60 s")
        # every loop topic subscribed and matched before the first sample: a volatile topic's
        # messages reach only the readers its writer has matched
        want = {self.topic[t] for t in LOOP_TOPICS}
        if self._record_only is not None:
            want &= self._record_only | {self.topic[contract.POSE_TRUTH]}
        if not self._spin(lambda: want <= {t for t, n in self.recorder.matched().items() if n},
                          60.0):
            missing = sorted(want - {t for t, n in self.recorder.matched().items() if n})
            raise RunError(f"the recorder did not match {', '.join(missing)} within 60 s")
        # the events' link both ways: every node's reader matched with the events' writer, and
        # the status reader with every node's writer (a volatile status said before it was
        # matched is lost: across hosts one side's discovery can come seconds after the other's)
        if not self._spin(lambda: not self._events_unlinked(), 60.0):
            raise RunError("the scenario's events were not linked with every node within 60 s: "
                           + "; ".join(self._events_unlinked()))
        self.client.spin_until(lambda: False, 0.3)  # the writers' side of the matches
        if not self._spin(lambda: self._value("controller", "driver_state") == "active", 30.0):
            raise RunError("the controller did not see the driver active within 30 s (its "
                           f"last report: {self.report_of('controller')})")
        # real time: the plant publishes its samples at its rate only once the loop's own
        # links are matched (before, each waits for an answer that does not come); a levitate
        # sent earlier is refused by the controller ("the loop does not run at its rate")
        if not self.lockstep and not self._spin(self._loop_at_rate, 30.0):
            raise RunError("the loop did not run at its rate within 30 s: the plant's samples "
                           "came slower than every "
                           f"{LOOP_RATE_SLACK * self.dt_ns * 1e-6:.1f} ms (its last report: "
                           f"{self.report_of('plant')})")
        self.say(f"recording into {self.out}")

    def _events_unlinked(self) -> List[str]:
        """What the events' link still lacks (empty: linked): each node's reader of the events
        and writer of the status in the graph, and the runner's writer and reader matched
        with at least as many (its own recorder may read the events too)."""
        node, lacks = self.client.node, []
        for what, infos, matched in (
                ("events reader", node.get_subscriptions_info_by_topic(
                    f"{self.ns}/{contract.SCENARIO_EVENTS}"),
                 self._events_pub.get_subscription_count()),
                ("status writer", node.get_publishers_info_by_topic(
                    f"{self.ns}/{contract.SCENARIO_STATUS}"),
                 self._status_sub.get_publisher_count())):
            have = {i.node_name for i in infos if i.node_namespace == self.ns}
            missing = [n for n in NODES if n not in have]
            if missing:
                lacks.append(f"no {what} of {', '.join(missing)}")
            elif matched < len(NODES):
                lacks.append(f"the {what}s matched: {matched} of {len(NODES)}")
        return lacks

    def _loop_at_rate(self) -> bool:
        """Real time: whether the recorder took the truth poses (one per plant sample) of the
        last ``LOOP_RATE_WINDOW_S`` of wall time at least as fast as one every
        ``LOOP_RATE_SLACK`` periods (CountRate)."""
        if self._rate is None:
            self._rate = CountRate(self.dt_ns * 1e-9, LOOP_RATE_WINDOW_S, LOOP_RATE_SLACK)
        return self._rate.observe(time.monotonic(),
                                  self.recorder.received.get(self.topic[contract.POSE_TRUTH], 0))

    def _tapped(self) -> List[str]:
        """The topics whose poses the runner reads: the truth (the run's progress; lockstep:
        its time) and those a ``wait_until`` judges."""
        waits = {self.topic[e.topic] for e in self.s.events if e.kind == "wait_until"}
        return sorted({self.topic[contract.POSE_TRUTH]} | waits)

    def _full(self, topic: str) -> str:
        return topic if topic.startswith("/") else f"{self.ns}/{topic}"

    def _record(self) -> None:
        try:
            self.recorder.run()
        except BaseException as err:  # noqa: BLE001 -- reported by the main thread
            self.record_error = err

    def _on_status(self, msg) -> None:
        try:
            d = ev.status_from_json(msg.data)
        except ValueError:
            return
        if d.get("run") == self.token:  # not the answers to anyone else's (or malformed) events
            key = (str(d["node"]), d["id"] if d["id"] is not None else -1, str(d["status"]))
            self.statuses[key] = d
            if key[2] in ("refused", "failed"):
                self._refusals.append(key + (d,))

    def report_of(self, node: str) -> Optional[Tuple[int, str, Dict[str, str]]]:
        """The node's last /diagnostics status (named by its full name, maybe ``: <part>``)."""
        fqn = f"{self.ns}/{node}"
        for name, d in list(self.diag.items()):
            if name == fqn or name.startswith(fqn + ":"):
                return d
        return None

    def _on_diagnostics(self, msg) -> None:
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            self.diag[st.name] = (level, st.message, {kv.key: kv.value for kv in st.values})
            if st.name.startswith(f"{self.ns}/plant"):
                self.loop_seconds.add(time.monotonic(), self.diag[st.name][2])

    def _value(self, node: str, key: str) -> Optional[str]:
        d = self.report_of(node)
        return None if d is None else d[2].get(key)

    def _on_tap(self, topic: str, data: bytes) -> None:
        self.taps.append((topic, data))

    def _time_of(self, topic: str, index: int, data: bytes) -> int:
        if not self.lockstep:
            return time.time_ns() - self.t0_ns if self.t0_ns else 0
        rel = topic[len(self.ns) + 1:] if topic.startswith(self.ns + "/") else topic
        if rel in STAMPED:
            try:
                return cdr.read_raw_stamp(data)
            except ValueError:  # bytes too short for a header: placed as the unstamped are
                return self.truth_ns
        if rel in PER_SAMPLE:
            return index * self.dt_ns
        return self.truth_ns

    def _gate(self, topic: str, index: int, data: bytes) -> bool:
        if self._record_only is not None and topic not in self._record_only:
            return False
        return self.spans.recording(self._time_of(topic, index, data))

    def _spin(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        return self.client.spin_until(lambda: self._check() or condition(), timeout_s)

    def _check(self) -> bool:
        """RunError for a recorder that failed, a node that exited, a stall the plant reports,
        or an event a node refused or could not apply."""
        if self.record_error is not None:
            raise RunError(f"the recorder failed: {self.record_error!r}")
        for name, alive in (self.stack.alive() if self.stack is not None else {}).items():
            if not alive:
                raise RunError(f"the {name} node exited (see its log in {self.log_dir})")
        for node, event_id, status, d in self._refusals[:1]:
            raise RunError(f"{node} {status} event {event_id}: {d.get('reason')}")
        plant = self.report_of("plant")
        if plant is not None and plant[0] >= 2 and "stalled" in plant[1]:
            raise RunError(f"plant: {plant[1]}")
        return False

    def now_ns(self) -> int:
        """The run's time: the newest truth pose taken (lockstep), the wall time since the
        scenario's 0 (real time) [ns]."""
        if self.lockstep:
            return self.truth_ns
        return time.time_ns() - self.t0_ns if self.t0_ns else -1

    def _action_ns(self) -> Optional[int]:
        """The plant step of the next action (None: none left)."""
        return on_grid(self.actions[0].t_s, self.dt_ns) if self.actions else None

    def _do_actions(self) -> bool:
        """Do the actions that are due; whether any was."""
        # lockstep: once the sample before the action's step is in (the horizon holds the plant
        # there), so an action lands between two exact steps; real time: at its wall time
        done = False
        while self.actions and self.now_ns() >= self._action_ns() - (
                self.dt_ns if self.lockstep else 0):
            action = self.actions.popleft()
            action.do(self)
            self.progress()
            done = True
        return done

    def progress(self) -> None:
        """Note progress now (an action that held the run must not count as a stall)."""
        self._progress_wall = time.monotonic()

    def send(self, events: List[ev.Event]) -> None:
        from std_msgs.msg import String

        for e in events:
            msg = String()
            msg.data = e.to_json()
            self._events_pub.publish(msg)

    def accepted(self, e: ev.Event) -> bool:
        return (e.node, e.id, "accepted") in self.statuses

    def set_horizon(self, ns: int) -> None:
        from rosgraph_msgs.msg import Clock

        if ns > self.horizon_ns:
            self.horizon_ns = ns
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
            self._horizon_pub.publish(msg)

    def drain_taps(self, on_pose: Callable[[str, int, np.ndarray], None],
                   judged: Optional[str] = None) -> None:
        """Hand the poses of topic ``judged`` the recorder took to ``on_pose(topic, t_ns,
        pose6)`` (of the others only the truth's time is kept): those taken before this call
        (the recorder's thread goes on adding; draining until the queue is empty could then
        never end, and the caller would never look at what it found). The bytes are read as
        they are (``cdr.read_raw_pose``): on two cores shared with the 1 kHz loop a runner
        that built a message object for each pose fell behind its recorder."""
        truth = self.topic[contract.POSE_TRUTH]
        offset = 0 if self.lockstep else self.t0_ns
        for _ in range(len(self.taps)):
            topic, data = self.taps.popleft()
            # the pose's own time: its stamp (plant time; in real time the nodes stamp with the
            # system clock, the run's clock too), not when this process got to it
            try:
                t_ns = cdr.read_raw_stamp(data) - offset
            except ValueError:
                continue
            if topic == truth:
                self.truth_ns = max(self.truth_ns, t_ns)
            if topic == judged:
                try:
                    pose = cdr.read_raw_pose(data)
                except ValueError:
                    continue
                on_pose(topic, t_ns, pose)

    def stop(self) -> Optional[bag.RecordResult]:
        import rclpy

        result = None
        if self.recorder is not None:
            self.recorder.stop()
            if self.thread is not None:
                self.thread.join(timeout=60.0)
            if self.thread is None or not self.thread.is_alive():
                result = self.recorder.close()
        if self.client is not None and self.restore:
            self._put_back()
        if self.client is not None:
            self.client.close()
        rclpy.try_shutdown()
        if self.stack is None:
            self.say("the running stack left running")
            return result
        codes = self.stack.stop()
        self.say("stack stopped (" + ", ".join(f"{n} {c}" for n, c in codes.items()) + ")")
        return result

    def _attach(self) -> None:
        """Attached: the running stack's nodes in the graph; the law the verdict judges (the
        scenario's, else the controller's own); the scenario's parameters set on the nodes,
        each node's at once (a value a running node refuses, a read-only one among them, ends
        the run with its reason), their old values kept for ``_put_back``."""
        if not self.client.wait_for_nodes(NODES, timeout_s=30.0):
            raise RunError(f"no running stack in {self.ns} on ROS_DOMAIN_ID={self.domain_id} "
                           "answered within 30 s (`maglev up`; across hosts --domain-id and "
                           "--discovery as it was started)")
        if "control_law" not in self.params.get("controller", {}):
            law = self.client.get_parameters("controller", ["control_law"])["control_law"]
            if law != self.s.law:
                self.s = self.s.with_law(str(law))
        for node, values in self.params.items():
            old = self.client.get_parameters(node, sorted(values))
            ((ok, reason),) = self.client.set_parameters(node, values, atomic=True)
            if not ok:
                raise RunError(f"the running {node} refused the scenario's parameters "
                               f"{', '.join(sorted(values))}: {reason}")
            self.restore[node] = old
            self.say(f"{node}: " + ", ".join(f"{k} = {v!r}" for k, v in sorted(values.items()))
                     + " (put back after the run)")

    def _put_back(self) -> None:
        """Attached: the parameters ``_attach`` set, back at their old values (said if a node
        refuses or does not answer: the run's bag and report stand either way)."""
        for node, old in self.restore.items():
            try:
                ((ok, reason),) = self.client.set_parameters(node, old, atomic=True)
            except TimeoutError as err:
                ok, reason = False, str(err)
            if not ok:
                self.say(f"{node}: the parameters were not put back ({reason}): "
                         + ", ".join(f"{k} = {v!r}" for k, v in sorted(old.items())))

    # -- the timeline --
    def play(self) -> Tuple[List[Dict[str, object]], List[Dict[str, object]], int]:
        """Play the events; returns (events with their applied times, waits, end time ns)."""
        s = self.s
        entries = s.events
        planned: List[Planned] = []
        waits: List[Dict[str, object]] = []
        base_ns = 0      # the time ``after`` counts from
        k = 0            # the next entry to plan
        end_ns = None
        if not self.lockstep:
            self.t0_ns = time.time_ns() + int(REALTIME_START_S * 1e9)
        offset = 0 if self.lockstep else self.t0_ns
        while True:
            # plan every entry up to the next wait_until (or the end)
            wait: Optional[Tuple[int, sc.Event, int]] = None
            while k < len(entries) and wait is None and end_ns is None:
                e = entries[k]
                t_ns = on_grid(e.at_s, self.dt_ns) if e.at_s is not None else (
                    base_ns + on_grid(e.after_s, self.dt_ns))
                base_ns = t_ns
                if e.kind == "record":
                    self.spans.set(t_ns, bool(e.recording))
                elif e.kind == "wait_until":
                    wait = (k, e, t_ns)
                elif e.kind == "end":
                    end_ns = t_ns
                else:
                    new = node_events(self.token, k, e, offset + t_ns)
                    planned.extend(Planned(k, e, n) for n in new)
                    self.send(new)
                k += 1
            if wait is not None:
                base_ns = self._wait(wait, entries, planned, waits)
                continue
            break
        self._run_to(end_ns, planned, None)
        return self._applied(planned), waits, end_ns

    def _limit(self, planned: List[Planned], stop_ns: int, offset: int) -> int:
        """The newest sample the plant may publish now (lockstep)."""
        limit = min(stop_ns, max(self.truth_ns, 0) + int(LEAD_S * 1e9))
        if self.actions:
            limit = min(limit, self._action_ns() - self.dt_ns)
        # the events not yet accepted hold the plant before their time: found again only when
        # an event was planned or a status came (the loop asks at every look)
        key = (id(planned), len(planned), len(self.statuses), offset)
        if self._bound[0] != key:
            self._bound = (key, min((p.event.t_ns - offset - self.dt_ns for p in planned
                                     if not self.accepted(p.event)), default=math.inf))
        return min(limit, self._bound[1])

    def _run_to(self, end_ns: int, planned: List[Planned], until) -> Optional[int]:
        """Run until the recorder has every loop message up to ``end_ns`` (exclusive), or
        until ``until(t_ns, pose)`` (fed each pose taken) returns a time."""
        self._progress_wall = time.monotonic()
        last_truth = -2
        found: List[int] = []

        def on_pose(topic, t_ns, pose):
            if until is not None and not found:
                got = until(topic, t_ns, pose)
                if got is not None:
                    found.append(got)

        while True:
            self._check()
            self.drain_taps(on_pose, None if until is None else until.topic)
            self._do_actions()
            if found:
                return found[0]
            if self.lockstep:
                if until is None:
                    self.set_horizon(self._limit(planned, end_ns - self.dt_ns, 0))
                    if self._complete(end_ns):
                        self.client.spin_until(lambda: False, 0.05)  # a pose in flight
                        return None
                else:
                    if until.judged >= until.deadline_ns:  # judged up to the deadline: no
                        return None
                    self.set_horizon(until.horizon(self._limit(planned, end_ns, 0)))
            else:
                if until is None and time.time_ns() >= self.t0_ns + end_ns:
                    return None
            now = time.monotonic()
            if self.truth_ns != last_truth:
                last_truth = self.truth_ns
                self._progress_wall = now
            elif now - self._progress_wall > STALL_S:
                raise RunError(f"no progress for {STALL_S:g} s of wall time at "
                               f"{max(self.truth_ns, 0) * 1e-9:.3f} s of plant time (the "
                               f"nodes' logs are in {self.log_dir})")
            self.client.executor.spin_once(timeout_sec=LOOK_S[self.lockstep])

    def _complete(self, end_ns: int) -> bool:
        n = end_ns // self.dt_ns
        got = self.recorder.received
        return all(got.get(self.topic[t], 0) >= n for t in PER_SAMPLE
                   if self._record_only is None or self.topic[t] in self._record_only
                   or t == contract.POSE_TRUTH)

    def _wait(self, wait, entries, planned, waits) -> int:
        k, e, start_ns = wait
        topic = self.topic[e.topic]
        axis = sc.AXES.index(e.axis)
        target = e.of if e.of is not None else self._setpoint(e.axis, k)
        hold = Hold(target, e.within, on_grid(e.hold_s, self.dt_ns))
        nxt = entries[k + 1] if k + 1 < len(entries) else None
        gap_ns = on_grid(nxt.after_s, self.dt_ns) if nxt is not None and nxt.after_s else 0
        deadline = start_ns + on_grid(e.timeout_s, self.dt_ns)
        judge = Judge(topic, axis, start_ns, hold, gap_ns, deadline, self.dt_ns)
        self.say(f"wait_until {e.topic} {e.axis} within {e.within:g} of {target:g} "
                 f"for {e.hold_s:g} s (from {start_ns * 1e-9:.3f} s)")
        if self.lockstep:
            got = went = self._run_to(deadline + self.dt_ns, planned, judge)
        else:
            got, went = self._run_realtime_wait(judge, deadline)
        if got is None or got > deadline:
            raise RunError(f"wait_until (line {e.line}): {e.topic} {e.axis} was not within "
                           f"{e.within:g} of {target:g} for {e.hold_s:g} s by "
                           f"{deadline * 1e-9:.3f} s (timeout {e.timeout_s:g} s)")
        done = went + self.dt_ns
        waits.append({"line": e.line, "axis": e.axis, "from_s": start_ns * 1e-9,
                      "held_at_s": got * 1e-9, "next_s": done * 1e-9})
        self.say(f"wait_until (line {e.line}) held at {got * 1e-9:.3f} s")
        return done

    def _run_realtime_wait(self, until, deadline_ns: int) -> Tuple[Optional[int], int]:
        """Judge the poses as they come: (the pose time the wait held at, None if not by the
        deadline; the time the run goes on from). The verdict is the poses' own time: a runner
        that takes them late (its recorder shares the two cores with the loop) does not fail a
        wait that held in time, and does not give up before it has judged the poses up to the
        deadline (unless they stop coming for STALL_S of wall time). A pose's time is its
        stamp (``drain_taps``)."""
        found: List[int] = []

        def on_pose(topic, t_ns, pose):
            if not found:
                got = until(topic, t_ns, pose)
                if got is not None:
                    found.append(got)

        while not found:
            self._check()
            self.drain_taps(on_pose, until.topic)
            if found:
                break
            if self._do_actions():
                continue  # the poses that came meanwhile are judged before the deadline is
            late_ns = time.time_ns() - self.t0_ns - deadline_ns
            if late_ns > 0 and (until.judged >= deadline_ns or late_ns > STALL_S * 1e9):
                return None, 0
            self.client.executor.spin_once(timeout_sec=LOOK_S[self.lockstep])
        # the next events go out now: they are late by at least the hop from here
        return found[0], max(found[0], time.time_ns() - self.t0_ns)

    def _setpoint(self, axis: str, before: int) -> float:
        value = 0.0
        for e in self.s.events[:before]:
            if e.kind == "step" and e.axis == axis:
                value = float(e.value)
            elif e.kind == "set" and e.node == "controller" and e.name == f"setpoint.{axis}":
                value = float(e.value)
        return value

    def _applied(self, planned: List[Planned]) -> List[Dict[str, object]]:
        # the last statuses may still be on their way
        self.client.spin_until(lambda: all((p.event.node, p.event.id, "applied")
                                           in self.statuses for p in planned), 5.0)
        out = []
        offset = 0 if self.lockstep else self.t0_ns
        for p in planned:
            d = self.statuses.get((p.event.node, p.event.id, "applied"))
            applied = None if d is None else d.get("t_ns")
            late = None if applied is None else (applied - p.event.t_ns) * 1e-6
            out.append({"line": p.entry.line, "action": p.entry.kind, "node": p.event.node,
                        "kind": p.event.kind, "name": p.event.name, "value": p.event.value,
                        "t_s": (p.event.t_ns - offset) * 1e-9,
                        "applied_s": None if applied is None else (applied - offset) * 1e-9,
                        "late_ms": late})
        return out


def run(scenario: sc.Scenario, out_dir="bags", lockstep: bool = False,
        namespace: str = contract.NAMESPACE, name: Optional[str] = None, log_dir=None,
        write: Callable[[str], None] = lambda s: print(s, flush=True),
        png: bool = True, actions: Sequence[Action] = (), steps: bool = True,
        attach: bool = False) -> Report:
    """Play ``scenario`` on a new stack and evaluate it; the bag is ``out_dir/name`` (default
    ``<scenario>_<time>``); ``actions`` are done by the caller during the run; ``steps``: the
    step table (and ``expect``) from the bag. ``attach``: on the stack running in
    ``namespace`` (the ROS environment's domain) instead, in real time, the stack left
    running. RunError when the run could not complete (a stack of the run's own is stopped
    and the bag closed in every case)."""
    import datetime

    out = pathlib.Path(out_dir) / (name or datetime.datetime.now().strftime(
        f"{scenario.name}_%Y_%m_%d-%H_%M_%S"))
    if out.exists():
        raise FileExistsError(f"{out} exists already (a bag is never overwritten)")
    logs = tempfile.TemporaryDirectory(prefix="maglev-scenario-") if log_dir is None else None
    r = _Run(scenario, out, lockstep, namespace, pathlib.Path(log_dir or logs.name), write,
             actions, attach=attach)
    played = waits = None
    end_ns = 0
    steal = [None, None]
    try:
        r.start()
        steal[0], w0 = host.read_steal_s(), time.monotonic()
        played, waits, end_ns = r.play()
        steal[1], w1 = host.read_steal_s(), time.monotonic()
    except KeyboardInterrupt:
        raise RunError("interrupted; the bag so far is closed") from None
    finally:
        handlers = {sig: signal.signal(sig, signal.SIG_IGN)
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            result = r.stop()
        finally:
            for sig, handler in handlers.items():
                signal.signal(sig, handler)
            if logs is not None:
                logs.cleanup()
    scenario = r.s  # attached: judged by the law the running controller flies
    if r.record_error is not None:
        raise RunError(f"the recorder failed: {r.record_error!r}; the bag may be incomplete")
    if result is None:
        raise RunError("the recorder did not finish; the bag may be incomplete")
    report = Report(scenario.name, str(out), lockstep, events=played, waits=waits,
                    counts=result.counts, plant_time_s=end_ns * 1e-9,
                    bounds=len(scenario.bounds()), t0_s=r.t0_ns * 1e-9)
    if not lockstep:
        if None not in steal and w1 > w0:
            report.host_steal_ms_per_s = round(1e3 * (steal[1] - steal[0]) / (w1 - w0), 1)
        report.loop_on_time_pct, report.loop_unanswered = loop_timing(
            r.loop_seconds, w0, w1) if played is not None else (None, None)
    if scenario.record != "none" and steps:
        evaluate(scenario, report, png)
    (out / "scenario.json").write_text(json.dumps(report.as_dict(), indent=2) + "\n")
    return report


def loop_timing(seconds: soak.Seconds, t0_s: float, t1_s: float
                ) -> Tuple[Optional[float], Optional[int]]:
    """(the share of the plant's samples answered within their period [%], the unanswered
    ones) over the plant's per-second reports of a run from ``t0_s`` to ``t1_s``: each covers
    the second before it came, so those that came in [t0_s + 1, t1_s); (None, None) without
    one."""
    share = seconds.share(t0_s + 1.0, t1_s)
    if share is None:
        return None, None
    return round(share, 3), sum(row[2] for row in seconds.rows if t0_s + 1.0 <= row[0] < t1_s)


def evaluate(scenario: sc.Scenario, report: Report, png: bool = True) -> None:
    """The step table of the bag (with peak currents), the ``expect`` verdict, the PNG."""
    path = pathlib.Path(report.bag)
    try:
        responses = plot.load(path)
    except ValueError as err:
        report.failures = [f"no step table: {err}"] if scenario.bounds() else []
        return
    rows = plot.step_table(responses, hold_s=math.inf)
    steps = plot.find_steps(responses)
    for row, st in zip(rows, steps):
        row["hold_s"] = st.hold_s
    peak_currents(path, rows, report.lockstep, responses)
    report.steps = rows
    report.failures = sc.check_bounds(scenario, rows)
    if png and rows:
        report.png = str(plot.plot(path, responses=responses))


def late_loop(report: Report) -> bool:
    """Whether a real-time run's loop missed the real-time goal (99.9 % of the samples answered
    on time); where the plant's reports are missing, whether the host stole at least a tick
    per second (``host.QUIET_STEAL_MS``)."""
    if report.loop_on_time_pct is not None:
        return report.loop_on_time_pct < 99.9
    return (report.host_steal_ms_per_s is not None
            and report.host_steal_ms_per_s >= host.QUIET_STEAL_MS)


def _f(v, fmt: str) -> str:
    return "?" if v is None else fmt.format(v)


def format_report(report: Report) -> str:
    lines = ["", "Step responses (truth; precision: +-3 sigma over the last 200 ms of each "
                 "hold)", plot.format_table(report.steps) if report.steps else "  (no steps)"]
    if report.steps:
        lines.append("  peak coil current per step [A]: " + " ".join(
            f"{r['axis']} {r['peak_current_a']:.2f}" for r in report.steps))
    lines.append("")
    late = [e["late_ms"] for e in report.events if e["late_ms"] is not None]
    lines.append(f"events: {len(report.events)} applied"
                 + (f"; lateness max {max(late):.2f} ms, mean {sum(late) / len(late):.2f} ms"
                    if late and not report.lockstep else
                    " (each at its plant step)" if late else ""))
    missing = [e for e in report.events if e["applied_s"] is None]
    for e in missing:
        lines.append(f"  event on line {e['line']} ({e['action']}): no 'applied' status came")
    if report.loop_on_time_pct is not None or report.host_steal_ms_per_s is not None:
        lines.append(f"loop: {_f(report.loop_on_time_pct, '{:.2f}')} % of the samples answered "
                     f"on time, {_f(report.loop_unanswered, '{:d}')} unanswered (the plant's "
                     "/diagnostics); "
                     f"the host's steal {_f(report.host_steal_ms_per_s, '{:.1f}')} ms/s")
    lines.append(f"bag: {report.bag}  ({report.plant_time_s:.3f} s)")
    for topic, n in sorted(report.counts.items()):
        lines.append(f"  {topic:40s}{n:8d} msgs")
    if report.png:
        lines.append(f"plot: {report.png}")
    if report.failures:
        lines.append("expect: FAILED")
        lines.extend(f"  {f}" for f in report.failures)
        if late_loop(report):
            lines.append("  the loop itself was late in this run (\"loop:\" above): the step "
                         "responses show the late answers as much as the controller (on a "
                         "virtual machine, see the host's steal); `--lockstep` plays the same "
                         "on plant time")
    elif report.bounds:
        lines.append(f"expect: every bound holds ({report.bounds})")
    else:
        lines.append("expect: no bounds given")
    return "\n".join(lines)
