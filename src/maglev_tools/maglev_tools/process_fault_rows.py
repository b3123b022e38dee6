"""Process faults on the real-time stack (``maglev faults --realtime``): a node killed or
stopped while the body holds, the reaction read from a bag, then the recovery: the harness
restarts what it killed, re-activates the driver through its lifecycle where it deactivated
itself, and levitates again, without restarting any other process.

Rows: the controller killed (SIGKILL), the controller stopped for 10 ms (shorter than the
command timeout), 50 ms and 500 ms (SIGSTOP, then SIGCONT, timed by ``maglev_tools.stopper``),
the driver killed, the plant killed; then "stack stopped": SIGINT to every node, each exits 0.
The driver's command timeout is the node's default (20 ms; this process records only what it
judges, so it leaves the loop the cores): a stall shorter than it changes nothing, a longer one
trips the watchdog, which ramps the currents to zero (the body drops: its touchdown speed is the
baseline the controlled landings are measured against).

Nothing here runs on simulated time: a killed or stopped process has no meaning there.
"""

from __future__ import annotations

import pathlib
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Callable, List, Optional

import numpy as np

from maglev_ros import contract
from maglev_tools import bag, process
from maglev_tools.fault_verdict import Data, Row, landing, load, touchdown

#: How long the reaction is watched after the fault [s of wall time].
WATCH_S = 1.5
#: Levitated and settled: z within this of the set-point for SETTLE_S [m, s].
SETTLE_BAND = 5e-6
SETTLE_S = 0.3
#: The driver's command timeout (its parameter's default) [s].
COMMAND_TIMEOUT_S = 0.02
#: The row that follows the cases: the stack stopped with SIGINT, every node exits cleanly.
SHUTDOWN_ROW = "stack stopped"
#: After the watch, how long /diagnostics is still read for the row's reaction [s].
DIAG_GRACE_S = 1.0
#: Wall time allowed for a lift-off to settle, for a node to come back [s].
READY_S = 30.0


@dataclass(frozen=True)
class ProcessCase:
    name: str
    node: str
    stop_s: Optional[float] = None  # None: SIGKILL


CASES = (ProcessCase("controller killed", "controller"),
         ProcessCase("controller stopped 10 ms", "controller", 0.01),
         ProcessCase("controller stopped 50 ms", "controller", 0.05),
         ProcessCase("controller stopped 500 ms", "controller", 0.5),
         ProcessCase("driver killed", "driver"),
         ProcessCase("plant killed", "plant"))


class Harness:
    """One real-time stack, a recorder of truth, currents and diagnostics, and a client."""

    def __init__(self, out: pathlib.Path, log_dir: pathlib.Path,
                 write: Callable[[str], None]) -> None:
        self.out, self.log_dir, self.write = out, log_dir, write
        self.ns = contract.NAMESPACE
        domain = process.fresh_domain_id()
        process.apply_ros_environment(domain)
        self.stack = process.Stack(domain_id=domain, namespace=self.ns, log_dir=log_dir)
        self.client = self.recorder = self.thread = None
        self.truth: List[tuple] = []
        self.record_error: Optional[BaseException] = None

    def start(self) -> None:
        import rclpy

        self.stack.start()
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.client = process.Client("maglev_faults", namespace=self.ns)
        topics = [f"{self.ns}/{contract.POSE_TRUTH}", f"{self.ns}/{contract.COIL_CURRENTS}",
                  f"{self.ns}/{contract.COIL_COMMAND}", contract.DIAGNOSTICS]
        self.recorder = bag.Recorder(self.out, topics, namespace=self.ns, log=self.write,
                                     tap=[topics[0]], on_message=self._on_truth)
        self.thread = threading.Thread(target=self._record, name="recorder", daemon=True)
        self.thread.start()
        if not self.client.wait_for_nodes(("plant", "controller", "driver"), READY_S):
            raise RuntimeError("the nodes did not all join the graph")
        self.client.activate_driver(timeout_s=60.0)

    def _record(self) -> None:
        try:
            self.recorder.run()
        except BaseException as err:  # noqa: BLE001 -- reported by the main thread
            self.record_error = err

    def _on_truth(self, topic: str, data: bytes) -> None:
        z = np.frombuffer(data[-56:], dtype="<f8")[2]  # position.z of the CDR PoseStamped
        self.truth.append((time.monotonic(), float(z)))

    def stop(self) -> dict:
        """Stop the recorder, the client and the stack; the nodes' exit codes."""
        import rclpy

        if self.recorder is not None:
            self.recorder.stop()
            if self.thread is not None:
                self.thread.join(timeout=60.0)
            self.recorder.close()
        if self.client is not None:
            self.client.close()
        rclpy.try_shutdown()
        return self.stack.stop()

    def _recent(self) -> List[float]:
        """The true z of the truth poses taken in the last SETTLE_S [m]."""
        now = time.monotonic()
        return [z for t, z in self.truth[-2000:] if t >= now - SETTLE_S]

    def settled(self) -> bool:
        """The last SETTLE_S of truth poses within SETTLE_BAND of z = 0."""
        recent = self._recent()
        return len(recent) > 0.5 * SETTLE_S * 1000 and max(abs(z) for z in recent) <= SETTLE_BAND

    def unsettled(self) -> str:
        """Why ``settled`` is false now, in figures (a failed row's reason)."""
        recent = self._recent()
        worst = f", |z| up to {max(abs(z) for z in recent) * 1e6:.1f} um" if recent else ""
        return (f"levitated but did not settle: {len(recent)} truth poses in the last "
                f"{SETTLE_S:g} s (more than {0.5 * SETTLE_S * 1000:.0f} wanted){worst}, band "
                f"{SETTLE_BAND * 1e6:g} um")

    def levitate(self) -> str:
        """Levitate and wait until settled; '' or why not."""
        deadline = time.monotonic() + READY_S
        why = ""
        while time.monotonic() < deadline:
            try:
                state = self.client.lifecycle_state("driver", timeout_s=5.0)
                if state != "active":
                    self.client.activate_driver(timeout_s=10.0)
                res = self.client.trigger("controller/levitate", timeout_s=5.0)
            except (TimeoutError, RuntimeError) as err:
                why = str(err)
                self.client.spin_until(lambda: False, 0.5)
                continue
            if res.success:
                if self.client.spin_until(self.settled, READY_S):
                    return ""
                why = self.unsettled()
            else:
                why = res.message
            self.client.spin_until(lambda: False, 0.5)
        return why or "no answer"

    def inject(self, case: ProcessCase) -> Optional[float]:
        """Kill or stop the case's node; the stop's length as measured [s] (None: a kill)."""
        p = self.stack.processes[case.node]
        if case.stop_s is None:
            self.stack.kill(case.node, signal.SIGKILL)
            return None
        # timed by a process of its own (maglev_tools.stopper): this one's sleep ends late
        done = subprocess.run([sys.executable, "-m", "maglev_tools.stopper", str(p.pid),
                               repr(case.stop_s)], capture_output=True, text=True, timeout=60.0)
        if done.returncode != 0:
            raise RuntimeError(f"stopping the {case.node} node failed: {done.stderr.strip()}")
        return float(done.stdout)

    def recover(self, case: ProcessCase) -> None:
        if not self.stack.alive()[case.node]:
            self.stack.start((case.node,))
            self.client.wait_for_nodes((case.node,), READY_S)


def run(out_dir, write=lambda s: print(s, flush=True), log_dir=None,
        cases=CASES) -> List[Row]:
    """Play the process faults; one row each."""
    import tempfile

    from maglev_control.controller import ControllerConfig

    limit = ControllerConfig().current_limit_a
    out = pathlib.Path(out_dir) / "process_faults"
    logs = tempfile.TemporaryDirectory(prefix="maglev-faults-") if log_dir is None else None
    h = Harness(out, pathlib.Path(log_dir or logs.name), write)
    marks = []
    codes: dict = {}
    try:
        h.start()
        why = h.levitate()
        if why:
            raise RuntimeError(f"the first lift-off failed: {why}")
        for case in cases:
            write(f"{case.name}")
            t_wall = time.time()
            before = {n: a for n, a in h.stack.alive().items()}
            stopped_s = h.inject(case)
            h.client.spin_until(lambda: False, WATCH_S)
            crashed = [n for n, a in h.stack.alive().items() if before[n] and not a
                       and n != case.node]
            h.recover(case)
            why = h.levitate()
            marks.append((case, t_wall, time.time(), why, crashed, stopped_s))
    finally:
        try:
            codes = h.stop()
        finally:
            if logs is not None:
                logs.cleanup()
    data = load(out, lockstep=False)
    rows = []
    # resting on the z stop: the limit less the contact's compression by the weight
    from maglev_description.machine import DEFAULT, G0

    st = DEFAULT.stops
    rest_z = -(st.translation_m + DEFAULT.body.mass_kg * G0 / st.stiffness_n_per_m)
    drop = float(np.sqrt(2 * G0 * abs(rest_z)))
    for case, t0, t1, why, crashed, stopped_s in marks:
        rows.append(judge(case, data, t0, t1, why, crashed, rest_z, limit, drop, stopped_s))
    rows.append(shutdown_row(codes))
    return rows


def shutdown_row(codes: dict) -> Row:
    """The last row: every node of the stack (restarted ones too) ends cleanly when the harness
    stops it with SIGINT; a node ended by a signal (a crash while shutting down) fails it."""
    row = Row(SHUTDOWN_ROW, detected=True, recovered=True, landing="dropped")
    crashed = {n: c for n, c in codes.items() if c < 0}
    row.crashes = len(crashed)
    for name, code in crashed.items():
        try:
            sig = signal.Signals(-code).name
        except ValueError:
            sig = f"signal {-code}"
        row.failures.append(f"the {name} node ended by {sig} when stopped with SIGINT")
    row.reaction = ("SIGINT to every node; exit codes "
                    + ", ".join(f"{n} {c}" for n, c in codes.items())
                    if codes else "no node was running")
    return row


def judge(case: ProcessCase, data: Data, t0: float, t1: float, why: str,
          crashed: List[str], rest_z: float, limit: float, drop: float,
          stopped_s: Optional[float] = None) -> Row:
    """The row of a process fault injected at wall time ``t0`` (recovered by ``t1``, when the
    next row's fault may follow); ``stopped_s``: how long a stopped node was stopped, as
    measured [s]. What the nodes name is read from ``t0`` until DIAG_GRACE_S after the watch,
    and never past ``t1``: a stall that changes nothing recovers at once, and the next fault
    (a 50 ms stop after the 10 ms one) came inside that grace and was counted as its trip."""
    row = Row(case.name, crashes=len(crashed))
    if crashed:
        row.failures.append(f"{', '.join(crashed)} exited")
    if stopped_s is not None and case.stop_s < COMMAND_TIMEOUT_S <= stopped_s:
        row.failures.append(f"the harness stopped the {case.node} for {stopped_s * 1e3:.1f} ms, "
                            f"not {case.stop_s * 1e3:g} ms (beyond the command timeout)")
    until = min(t0 + WATCH_S + DIAG_GRACE_S, t1)
    others = [(t, name, lv, m) for t, name, lv, m, _ in data.diag
              if t0 <= t <= until and not name.endswith(f"/{case.node}")
              and not name.startswith(f"{contract.NAMESPACE}/{case.node}:")]
    errors = [(t, name, m) for t, name, lv, m in others if lv >= 2]
    stall = case.stop_s is not None and case.stop_s < COMMAND_TIMEOUT_S
    if stall:  # shorter than the command timeout: nothing to name, nothing changes
        row.detected = True
        warned = [f"{name}: {m}" for _, name, lv, m in others if lv == 1]
        row.reaction = ("shorter than the driver's command timeout: nothing changes"
                        + (f" ({warned[0]})" if warned else ""))
        if errors:
            row.failures.append(f"a stall shorter than the command timeout: {errors[0][2]}")
    elif errors:
        row.detected = True
        row.detection_ms = round((errors[0][0] - t0) * 1e3, 1)
        row.reaction = f"{errors[0][1]}: {errors[0][2]}"
    else:
        row.failures.append("no other node named it at ERROR in /diagnostics")
    if stopped_s is not None:
        row.reaction += f" (stopped for {stopped_s * 1e3:.1f} ms)"
    window = (data.command_t >= t0) & (data.command_t <= t0 + WATCH_S)
    if window.any():
        row.max_current_a = round(float(max(data.command_max[window].max(),
                                            data.current_max[window].max())), 4)
    if row.max_current_a > limit + 1e-9:
        row.failures.append(f"{row.max_current_a:g} A beyond the {limit:g} A limit")
    down = touchdown(data, t0, t0 + WATCH_S, rest_z)
    if down is not None:
        row.impact_velocity_mm_s = round(down[1] * 1e3, 1)
        row.landing = landing(down[1], drop)
    elif case.node == "plant":
        row.landing = "dropped"  # the simulated body is gone; it restarts on its stops
    if stall and row.landing != "levitated":
        row.failures.append("a stall shorter than the command timeout made the body land")
    row.recovered = not why
    if why:
        row.failures.append(f"levitate after the recovery: {why}")
    return row
