"""``maglev faults``: the fault matrix. Each fault is injected into the levitated body, and
the reaction is read back from the bag: when the fault was named, what the stack did, the
largest current, how the body came down (or stayed up), its speed at touchdown, the lateral
excursion, and whether ``levitate`` works again once the fault is cleared.

One stack plays the whole matrix as one scenario (maglev_tools.scenario_run): in lockstep
(default) every fault lands on an exact plant step and the matrix repeats exactly; with
``realtime`` the same scenario runs on wall time. Faults without a parameter (the malformed
flood, a set-point beyond range, a lost ``/clock``) are the runner's actions.

Rows (``Case``): a Hall sensor stuck, dead, noisy or jumping (the plant's ``fault.hall.*``),
one coil open or its amplifier stuck (the driver's ``fault.coil.*``), the flood, the set-point,
in lockstep the clock, in real time the process faults (maglev_tools.process_fault_rows). Each
sensor and coil row: lift-off, hold (z within 2 µm for 0.2 s), the fault; a sensor row then
waits 0.9 s (the fault landing), a coil row steps z, x, y and yaw (COIL_STEPS: every coil then
carries current) and back, on the coils left, and lands; then the fault is cleared and the next
row lifts off (its lift-off is the previous row's recovery; the last row gets one of its own).

Criteria (the faults issue, docs/faults.md): detected; named at ERROR in /diagnostics within
20 ms of the detection; a sensor or coil fault drawn failed on the plant's ``markers`` (from
what the stack reported); no command beyond the current limit; a sensor or coil fault ends in a
controlled landing or stays levitated, touchdown at ≤ 20 mm/s and ≤ 1/5 of the free-fall drop
from the levitation height; recovered; no node crashed.
"""

from __future__ import annotations

import fnmatch
import math
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from maglev_ros import contract
from maglev_tools import flood, process_fault_rows, scenario as sc, scenario_run
from maglev_tools.fault_verdict import (REJECT_A, Data, Row, impact_bound, landing, load,
                                        touchdown)

SENSOR_MODES = ("stuck", "dead", "noisy", "jump")
COIL_MODES = ("open", "stuck")
#: A fault must be named at ERROR this soon after it was detected [s].
NAMED_WITHIN_S = 0.020
#: A probe (flood, set-point, clock) keeps the body levitated: z within this of the set-point.
LEVITATED_BAND = 20e-6
#: A set-point beyond the reachable range (the probe's request) [m].
SETPOINT_BEYOND = 5e-3
#: Wall time between two payloads of the flood [s] (the nodes' input queues hold 200).
FLOOD_GAP_S = 0.002
#: Wall time an action waits for a node's report [s].
REPORT_WAIT_S = 10.0
#: The steps of a coil row after the fault, then back: each coil must carry current for its
#: failure to show (an open coil that is not asked for current delivers what it is asked).
COIL_STEPS = (("z", "100um"), ("x", "300um"), ("y", "300um"), ("yaw", "5mrad"))
#: Times of the probes while the first lift-off holds [s of the run's clock].
PROBES_T = {"flood": 1.3, "setpoint": 1.7, "clock": 2.0}
PROBES_END_S = 2.6


@dataclass(frozen=True)
class Case:
    """One row: ``kind`` sensor, coil, flood, setpoint, clock or process; ``target`` the sensor,
    the coil or the process fault's name; ``mode`` the sensor's or coil's failure."""

    kind: str
    target: str = ""
    mode: str = ""

    @property
    def name(self) -> str:
        if self.kind == "sensor":
            return f"hall {self.target} {self.mode}"
        if self.kind == "coil":
            return f"coil {self.target} {self.mode}"
        if self.kind == "process":
            return self.target
        return {"flood": "malformed messages", "setpoint": "set-point beyond range",
                "clock": "/clock lost"}[self.kind]


def matrix(lockstep: bool) -> List[Case]:
    """Every row: each sensor in each mode, each coil open and stuck, the probes."""
    from maglev_description.machine import COIL_NAMES, DEFAULT

    rows = [Case("sensor", s, m) for s in DEFAULT.sensor_names for m in SENSOR_MODES]
    rows += [Case("coil", c, m) for c in COIL_NAMES for m in COIL_MODES]
    rows += [Case("flood"), Case("setpoint")] + ([Case("clock")] if lockstep else [])
    if not lockstep:
        rows += [Case("process", c.name) for c in process_fault_rows.CASES]
    return rows


def select(rows: Sequence[Case], only: Sequence[str]) -> List[Case]:
    """The rows whose name matches one of the glob patterns ``only`` (all without any);
    ValueError naming a pattern that matches none."""
    if not only:
        return list(rows)
    out = []
    for pattern in only:
        hit = [r for r in rows if fnmatch.fnmatch(r.name, pattern)]
        if not hit:
            raise ValueError(f"--only {pattern!r} matches no fault: the rows are "
                             + ", ".join(r.name for r in rows))
        out += [r for r in hit if r not in out]
    return [r for r in rows if r in out]


# --- the scenario --------------------------------------------------------------------------

HOLD = ("  - {when}\n    levitate: {{}}\n"
        "  - after: 0.3s\n    wait_until: {{axis: z, within: 2um, for: 0.2s, timeout: 3s}}\n")


def _set(node: str, name: str, value: str, after: str) -> str:
    return f"  - after: {after}\n    set: {{node: {node}, name: {name}, value: {value}}}\n"


def scenario_text(rows: Sequence[Case], name: str = "faults") -> str:
    """The scenario that plays ``rows`` one after the other (the probes first, while the
    first lift-off holds)."""
    probes = [r for r in rows if r.kind in PROBES_T]
    faults = [r for r in rows if r.kind not in PROBES_T]
    text = f"scenario: {name}\ndescription: maglev faults ({len(rows)} rows)\nevents:\n"
    text += "  - at: 0.2s\n    levitate: {}\n"
    if probes:
        # (a long timeout: in real time the probes hold the runner for a few seconds)
        text += (f"  - at: {PROBES_END_S}s\n    wait_until: {{axis: z, within: 2um, for: 0.2s, "
                 "timeout: 20s}\n")
        text += "  - after: 0.1s\n    land: {}\n"
        first = "after: 1.0s"
    else:
        first = None
    for k, r in enumerate(faults):
        if first is None:  # the lift-off at 0.2 s
            text += "  - after: 0.3s\n    wait_until: {axis: z, within: 2um, for: 0.2s, " \
                    "timeout: 3s}\n"
            first = ""
        else:
            text += HOLD.format(when=first if k == 0 else "after: 0.1s")
        if r.kind == "sensor":
            text += _set("plant", f"fault.hall.{r.target}", r.mode, "0.1s")
            text += _set("plant", f"fault.hall.{r.target}", "none", "0.9s")
        else:
            coil = r.target.replace("'", "_prime")
            text += _set("driver", f"fault.coil.{coil}", r.mode, "0.1s")
            for k, (axis, size) in enumerate(COIL_STEPS):  # each coil carries current
                text += (f"  - after: {'0.25s' if k == 0 else '0.2s'}\n"
                         f"    step: {{axis: {axis}, value: {size}}}\n")
            for axis, _ in COIL_STEPS:
                text += f"  - after: 0.15s\n    step: {{axis: {axis}, value: 0}}\n"
            text += "  - after: 0.3s\n    land: {}\n"
            text += _set("driver", f"fault.coil.{coil}", "none", "0.8s")
    if faults or probes:  # the last row's recovery (after the probes' land: when idle again)
        text += HOLD.format(when="after: 0.1s" if faults else "after: 1.0s")
    text += "  - after: 0.1s\n    end: {}\n"
    return text


# --- the probes: actions of the runner -----------------------------------------------------

@dataclass
class Probe:
    """What an action found: the sent payloads per topic, when its fault was named (the run's
    clock), what the node answered."""

    sent: Dict[str, int] = field(default_factory=dict)
    named_ns: Optional[int] = None
    wall_ms: Optional[float] = None
    reaction: str = ""
    ok: bool = True
    problems: List[str] = field(default_factory=list)


def _wait_report(run, node: str, test, timeout_s: float = REPORT_WAIT_S):
    """Spin until ``test(level, message, values)`` holds for ``node``'s last status."""
    found = []

    def ready():
        d = run.report_of(node)
        if d is not None and test(*d):
            found.append(d)
            return True
        return False

    run.client.spin_until(ready, timeout_s)
    return found[0] if found else None


def _flood_plan(lockstep: bool) -> List[Tuple[flood.Target, List[Tuple[str, bytes]]]]:
    from maglev_description.machine import COIL_NAMES, DEFAULT

    targets = flood.targets(len(DEFAULT.sensor_names), len(COIL_NAMES), DEFAULT.hall.rail_v,
                            REJECT_A, REJECT_A, lockstep)
    return [(t, flood.payloads(t)) for t in targets]


def _FLOOD_QOS():
    """Reliable and transient local: matches every subscription of the stack (and a recorder
    that joins later sees the same)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def flood_action(probe: Probe, lockstep: bool):
    def do(run) -> None:
        import importlib

        qos = _FLOOD_QOS()
        node = run.client.node
        pubs = []
        for target, payloads in _flood_plan(lockstep):
            pkg, _, typ = target.msgtype.split("/")
            cls = getattr(importlib.import_module(f"{pkg}.msg"), typ)
            topic = target.topic if target.topic.startswith("/") else f"{run.ns}/{target.topic}"
            pubs.append((target, node.create_publisher(cls, topic, qos), payloads))
        run.client.spin_until(lambda: all(p.get_subscription_count() > 0 for _, p, _ in pubs),
                              REPORT_WAIT_S)
        for target, pub, payloads in pubs:
            for _, data in payloads:
                pub.publish(data)  # bytes: published as they are
                time.sleep(FLOOD_GAP_S)
            probe.sent[target.topic] = len(payloads)
        run.client.spin_until(lambda: False, 1.0)  # let every node take its share
        for _, pub, _ in pubs:
            node.destroy_publisher(pub)
        probe.reaction = f"{sum(probe.sent.values())} malformed messages on {len(pubs)} topics"
    return do


def setpoint_action(probe: Probe):
    def do(run) -> None:
        from geometry_msgs.msg import PoseStamped

        (ok, reason), = run.client.set_parameters("controller", {"setpoint.z": SETPOINT_BEYOND})
        if ok:
            probe.ok = False
            probe.problems.append(f"setpoint.z = {SETPOINT_BEYOND:g} m was accepted")
        pub = run.client.node.create_publisher(PoseStamped, f"{run.ns}/{contract.SETPOINT}",
                                               _FLOOD_QOS())
        run.client.spin_until(lambda: pub.get_subscription_count() > 0, REPORT_WAIT_S)
        msg = PoseStamped()
        msg.header.frame_id = contract.FRAME_ID
        msg.pose.position.z = SETPOINT_BEYOND
        msg.pose.orientation.w = 1.0
        pub.publish(msg)
        probe.sent[contract.SETPOINT] = 1
        run.client.spin_until(lambda: False, 0.3)
        run.client.node.destroy_publisher(pub)
        probe.named_ns = run.now_ns()
        probe.reaction = f"refused: {reason}"
    return do


def clock_action(probe: Probe):
    def do(run) -> None:
        t0 = time.monotonic()
        (ok, reason), = run.client.set_parameters("plant", {"fault.clock": "lost"})
        if not ok:
            probe.ok = False
            probe.problems.append(f"fault.clock refused: {reason}")
            return
        if run.lockstep:  # let the next sample out (the plant waits at the action's step)
            run.set_horizon(max(run.truth_ns, 0) + 3 * run.dt_ns)
        got = _wait_report(run, "controller", lambda lv, m, v: lv >= 2 and "/clock" in m)
        stall = _wait_report(run, "plant", lambda lv, m, v: lv >= 2 and "stalled" in m)
        probe.wall_ms = (time.monotonic() - t0) * 1e3
        if got is None:
            probe.ok = False
            probe.problems.append("the controller did not report the lost /clock")
        else:
            probe.reaction = f"controller: {got[1]}"
        if stall is not None:
            probe.reaction += f"; plant: {stall[1]}"
        probe.named_ns = run.now_ns()
        (ok, reason), = run.client.set_parameters("plant", {"fault.clock": "none"},
                                                  timeout_s=REPORT_WAIT_S)
        if not ok:
            probe.ok = False
            probe.problems.append(f"clearing fault.clock refused: {reason}")
        if _wait_report(run, "plant", lambda lv, m, v: lv < 2) is None:
            probe.ok = False
            probe.problems.append("the plant still reports a stall after the clock came back")
    return do


# --- the rows judged (the evidence and the criteria: maglev_tools.fault_verdict) ---

def names_fault(case: Case, message: str) -> bool:
    if case.kind == "sensor":
        return f"Hall sensor {case.target} " in message
    if case.kind == "coil":
        return f"coil {case.target} " in message
    return False


def judge_fault(case: Case, data: Data, t_fault: float, t_end: float, t_land: Optional[float],
                rest_z: float, limit_a: float, drop: float,
                t_steps: Optional[float] = None) -> Row:
    """The row of a sensor or coil fault injected at ``t_fault``; the window ends at ``t_end``
    (the fault cleared); ``t_land`` the planned land (coil rows) or None; ``t_steps`` the first
    commanded step (coil rows: the lateral excursion is measured until then, a step's own
    transient is not the fault's)."""
    row = Row(case.name)
    named = [(t, lv, m) for t, _, lv, m, _ in data.diag
             if t >= t_fault - 1e-9 and t <= t_end and lv >= 2 and names_fault(case, m)]
    evidence = [t for t, _, _ in named]
    if case.kind == "coil":
        evidence += [t for t, d in data.coil_reports if t_fault - 1e-9 <= t <= t_end
                     and case.target in d.get("coils", ())]
    if case.kind == "sensor":  # the fault landing starts with the finding
        r = data.ref
        sel = np.nonzero((r[:, 0] >= t_fault) & (r[:, 0] <= t_end)
                         & (np.diff(r[:, 3], prepend=r[0, 3]) < 0))[0] if len(r) else []
        if len(sel):
            evidence.append(float(r[sel[0], 0]))
    if evidence:
        detected = max(min(evidence), t_fault)  # evidence is taken from the fault's step on
        row.detected = True
        row.detection_ms = round((detected - t_fault) * 1e3, 3) + 0.0
        if named:
            row.named_ms = round((named[0][0] - t_fault) * 1e3, 3)
            row.reaction = named[0][2]
            if named[0][0] - detected > NAMED_WITHIN_S + 1e-9:
                row.failures.append(f"named at ERROR {(named[0][0] - detected) * 1e3:.1f} ms "
                                    f"after the detection (allowed {NAMED_WITHIN_S * 1e3:g} ms)")
        else:
            row.failures.append("never named at ERROR in /diagnostics")
    else:
        row.failures.append("not detected")
    # the display shows what the stack named: the plant's markers draw the target failed
    drawn = [t for t, names in data.drawn_failed if t_fault - 1e-9 <= t <= t_end
             and case.target in names]
    if drawn:
        row.drawn_failed_ms = round((drawn[0] - t_fault) * 1e3, 3)
    elif row.detected:
        row.failures.append(f"never drawn failed on the markers ({len(data.drawn_failed)} "
                            "markers messages in the bag)")
    window = (data.command_t >= t_fault) & (data.command_t < t_end)
    if window.any():
        row.max_current_a = round(float(max(data.command_max[window].max(),
                                            data.current_max[window].max())), 4)
    if row.max_current_a > limit_a + 1e-9:
        row.failures.append(f"{row.max_current_a:g} A beyond the {limit_a:g} A limit")
    down = touchdown(data, t_fault, t_land if t_land is not None else t_end, rest_z)
    t = data.truth[:, 0]
    until = down[0] if down else (t_land if t_land is not None else t_end)
    if t_steps is not None:
        until = min(until, t_steps)
    flying = (t >= t_fault) & (t <= until)
    if flying.any():  # off the reference (a coil row steps x and y on purpose)
        r = data.ref
        off = [data.truth[flying, k] - np.interp(t[flying], r[:, 0], r[:, k]) for k in (1, 2)]
        row.max_lateral_um = round(float(np.abs(off).max()) * 1e6, 2)
    if down is not None:
        speed = down[1]
        row.impact_velocity_mm_s = round(speed * 1e3, 2)
        row.touchdown_ms = round((down[0] - t_fault) * 1e3, 3)
        row.landing = landing(speed, drop)
        if row.landing == "dropped":
            row.failures.append(f"touchdown at {speed * 1e3:.1f} mm/s (allowed "
                                f"{impact_bound(drop) * 1e3:.1f})")
    return row


def judge_probe(case: Case, probe: Probe, data: Data, t_probe: float, t_end: float,
                setpoint_z: float, limit_a: float) -> Row:
    """The row of a probe done at about ``t_probe`` (the body must stay up until ``t_end``)."""
    row = Row(case.name, reaction=probe.reaction)
    row.failures += probe.problems
    t = data.truth[:, 0]
    sel = (t >= t_probe - 0.2) & (t <= t_end)
    if sel.any():
        dz = np.abs(data.truth[sel, 3] - setpoint_z).max()
        row.max_lateral_um = round(float(np.abs(data.truth[sel, 1:3]).max()) * 1e6, 2)
        if dz > LEVITATED_BAND:
            row.landing = "dropped"
            row.failures.append(f"z moved {dz * 1e6:.1f} um from the set-point during the probe")
    window = (data.command_t >= t_probe - 0.2) & (data.command_t < t_end)
    if window.any():
        row.max_current_a = round(float(max(data.command_max[window].max(),
                                            data.current_max[window].max())), 4)
    if row.max_current_a > limit_a + 1e-9:
        row.failures.append(f"{row.max_current_a:g} A beyond the {limit_a:g} A limit")
    if case.kind == "flood":
        got = refusals(data)
        expected = expected_refusals(probe.sent)
        errors = sum(int(v.get("callback_errors", 0) or 0) for v in _last_values(data).values())
        refused = sum(got.get(k, 0) for k in expected)
        reached = sum(expected.values())
        row.detected = refused > 0 and all(got.get(k, 0) > 0 for k in expected)
        row.reaction += (f"; {refused} of {reached} deliveries refused by the nodes (the rest "
                         "dropped by the middleware: bytes that are not the topic's type): "
                         + ", ".join(f"{k} {got.get(k, 0)}/{n}" for k, n in expected.items())
                         + f"; {errors} callback errors")
        over = [k for k, n in expected.items() if got.get(k, 0) > n]
        if over:
            row.failures.append("more refusals than messages sent: " + ", ".join(over))
        if errors:
            row.failures.append(f"{errors} callback errors")
        # nothing was taken for a loop message (lockstep, where the loop is one to one): no more
        # commands than samples, and no message waited for a /clock of its own (a sample or
        # command at a time already answered)
        if data.lockstep and len(data.command_max) > len(data.truth):
            row.failures.append(f"{len(data.command_max)} commands for {len(data.truth)} "
                                "samples: a malformed message was taken for a loop message")
        before = _last_values(data, until_s=PROBES_T["clock"] - 0.05)  # not the clock probe's
        waited = {n: v.get("clock_wait_timeouts") for n, v in before.items()
                  if v.get("clock_wait_timeouts") not in (None, "0")}
        if waited and data.lockstep:
            row.failures.append("a malformed message was taken for a loop message (it waited "
                                f"for a /clock of its own: {waited})")
        r = data.ref
        sel = (r[:, 0] >= t_probe - 0.2) & (r[:, 0] <= t_end)
        if sel.any() and np.abs(r[sel, 1:]).max() > 1e-12:
            row.failures.append("the reference moved: a set-point of the flood was taken")
        row.detection_ms = None
    else:
        row.detected = probe.ok and probe.named_ns is not None
        row.detection_ms = 0.0 if row.detected else None
        if case.kind == "setpoint":
            r = data.ref
            sel = (r[:, 0] >= t_probe - 0.2) & (r[:, 0] <= t_end)
            if sel.any() and np.abs(r[sel, 3] - setpoint_z).max() > 1e-12:
                row.failures.append("the reference moved")
        if case.kind == "clock" and probe.wall_ms is not None:
            row.reaction += f" (named within {probe.wall_ms:.0f} ms of wall time; no plant " \
                            "time passed)"
    if not row.detected and not row.failures:
        row.failures.append("not detected")
    return row


def _last_values(data: Data, until_s: float = math.inf) -> Dict[str, Dict[str, str]]:
    """Each node's last /diagnostics values (stamped before ``until_s``)."""
    last: Dict[str, Dict[str, str]] = {}
    for t, name, _, _, values in data.diag:
        if t < until_s:
            last[name] = values
    return last


#: Which node counts which refusal: (node, diagnostics key) per flooded topic.
REFUSED_BY = {
    "hall_voltages": [("controller", "rejected.hall_voltages")],
    "setpoint": [("controller", "rejected.setpoint")],
    "driver/coil_faults": [("controller", "rejected.coil_faults")],
    "coil_currents/command": [("driver", "rejected_commands")],
    "driver/coil_faults/ack": [("driver", "rejected.coil_faults/ack")],
    "coil_currents": [("plant", "rejected_messages")],
    "scenario/events": [("plant", "events_refused"), ("controller", "events_refused"),
                        ("driver", "events_refused")],
    "scenario/horizon": [],  # typed: bytes that are no Clock never reach the plant
}


def expected_refusals(sent: Dict[str, int]) -> Dict[str, int]:
    out: Dict[str, int] = {}
    for topic, n in sent.items():
        for node, key in REFUSED_BY.get(topic, ()):
            out[f"{node} {key}"] = out.get(f"{node} {key}", 0) + n
    return out


def refusals(data: Data) -> Dict[str, int]:
    """The largest count of each refusal counter per node over the run."""
    out: Dict[str, int] = {}
    for _, name, _, _, values in data.diag:
        node = name.split(":")[0].rsplit("/", 1)[-1]
        for key, value in values.items():
            if key.startswith("rejected") or key == "events_refused":
                try:
                    n = int(value)
                except ValueError:
                    continue
                k = f"{node} {key}"
                out[k] = max(out.get(k, 0), n)
    return out


# --- the run --------------------------------------------------------------------------------

@dataclass
class Result:
    clock: str
    drop_impact_velocity_mm_s: float
    rows: List[Row]
    bag: str = ""
    error: str = ""

    @property
    def passed(self) -> bool:
        return not self.error and all(r.passed for r in self.rows)

    def as_dict(self) -> Dict[str, object]:
        return {"clock": self.clock, "drop_impact_velocity_mm_s": self.drop_impact_velocity_mm_s,
                "passed": self.passed, "bag": self.bag, "error": self.error,
                "faults": [r.as_dict() for r in self.rows]}


def run(rows: Sequence[Case], out_dir, lockstep: bool = True, name: str = "faults",
        write=lambda s: print(s, flush=True), log_dir=None, processes: bool = False) -> Result:
    """Play ``rows`` on one stack and judge each from the bag; with ``processes`` (real time)
    the process faults follow on a stack of their own (maglev_tools.process_fault_rows)."""
    played = [r for r in rows if r.kind != "process"]
    result = _run_scenario(played, out_dir, lockstep, name, write, log_dir) if played else \
        Result("plant" if lockstep else "wall", math.nan, [])
    chosen = [r.target for r in rows if r.kind == "process"]
    if processes and chosen and not result.error:

        cases = [c for c in process_fault_rows.CASES if c.name in chosen]
        try:
            result.rows += process_fault_rows.run(out_dir, write=write, log_dir=log_dir,
                                              cases=cases)
        except (RuntimeError, TimeoutError, ValueError) as err:
            result.error = f"process faults: {err}"
    return result


def _run_scenario(rows: Sequence[Case], out_dir, lockstep: bool, name: str, write,
                  log_dir) -> Result:
    from maglev_control.controller import ControllerConfig

    cfg = ControllerConfig()
    text = scenario_text(rows, name)
    scenario = sc.parse(text, f"<{name}>")
    probes: Dict[str, Probe] = {r.kind: Probe() for r in rows if r.kind in PROBES_T}
    makers = {"flood": lambda p: flood_action(p, lockstep), "setpoint": setpoint_action,
              "clock": clock_action}
    actions = [scenario_run.Action(PROBES_T[k], makers[k](p)) for k, p in probes.items()]
    result = Result("plant" if lockstep else "wall", math.nan, [])
    crashed = 0
    try:
        report = scenario_run.run(scenario, out_dir, lockstep=lockstep, name=name,
                                  write=write, png=False, actions=actions, log_dir=log_dir,
                                  steps=False)
    except scenario_run.RunError as err:
        result.error = str(err)
        crashed = int("exited" in str(err))
        result.rows = [Row(r.name, failures=[f"the run did not complete: {err}"],
                           crashes=crashed) for r in rows]
        return result
    result.bag = report.bag
    result.rows = judge(rows, report.as_dict(),
                        load(report.bag, lockstep, t0_s=0.0 if lockstep else report.t0_s),
                        probes, cfg.current_limit_a, result)
    return result


def judge(rows: Sequence[Case], report: Dict[str, object], data: Data,
          probes: Dict[str, Probe], limit_a: float, result: Result) -> List[Row]:
    """The rows of a played matrix: ``report`` the scenario report (its events and waits)."""
    rest_z = float(data.truth[data.truth[:, 0] < 0.2, 3].mean())  # on the stops
    # the baseline: free fall from the set-point (z = 0) onto the stops, sqrt(2 g h)
    drop = math.sqrt(2 * 9.80665 * abs(rest_z))
    result.drop_impact_velocity_mm_s = round(drop * 1e3, 1)
    events = report["events"]
    waits = report["waits"]
    faults = [r for r in rows if r.kind not in PROBES_T]
    sets = [e for e in events if e["action"] == "set"]
    lands = [e for e in events if e["action"] == "land"]
    out: List[Row] = []
    for case in rows:
        if case.kind in PROBES_T:
            p = probes[case.kind]
            out.append(judge_probe(case, p, data, PROBES_T[case.kind], PROBES_END_S, 0.0,
                                   limit_a))
            out[-1].recovered = out[-1].passed
            continue
        k = faults.index(case)
        inject, clear = sets[2 * k], sets[2 * k + 1]
        t_fault, t_end = inject["applied_s"], clear["applied_s"]
        t_land = t_steps = None
        if case.kind == "coil":
            t_land = next(e["applied_s"] for e in lands if e["applied_s"] > t_fault)
            t_steps = next(e["applied_s"] for e in events
                           if e["action"] == "step" and e["applied_s"] > t_fault)
        row = judge_fault(case, data, t_fault, t_end, t_land, rest_z, limit_a, drop, t_steps)
        # recovered: the next lift-off held (each row's lift-off is the previous one's)
        row.recovered = any(w["from_s"] > t_end for w in waits)
        if not row.recovered:
            row.failures.append("levitate did not hold after the fault was cleared")
        out.append(row)
    return out


def format_result(result: Result) -> str:
    lines = [f"fault matrix on the {result.clock} clock: {len(result.rows)} rows; free-fall "
             f"drop from the levitation height {result.drop_impact_velocity_mm_s:.0f} mm/s",
             f"  {'fault':24s}{'det.':>6s}{'ms':>8s}{'I max':>7s}  {'landing':11s}"
             f"{'mm/s':>7s}{'lat um':>8s}  rec  verdict"]
    for r in result.rows:
        ms = "-" if r.detection_ms is None else f"{r.detection_ms:.0f}"
        v = "-" if r.impact_velocity_mm_s is None else f"{r.impact_velocity_mm_s:.1f}"
        lines.append(f"  {r.name:24s}{'yes' if r.detected else 'NO':>6s}{ms:>8s}"
                     f"{r.max_current_a:7.2f}  {r.landing:11s}{v:>7s}{r.max_lateral_um:8.1f}  "
                     f"{'yes' if r.recovered else 'NO ':3s}  "
                     f"{'ok' if r.passed else 'FAILED: ' + '; '.join(r.failures)}")
    if result.error:
        lines.append(f"run: {result.error}")
    lines.append(f"bag: {result.bag}" if result.bag else "no bag")
    lines.append("every row meets its criterion" if result.passed else "FAILED")
    return "\n".join(lines)
