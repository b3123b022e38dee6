"""``maglev demo``: the main job. Starts the stack (real time, or lockstep), levitates, steps each
axis (+100 um on x, y, z, +1 mrad on roll, pitch, yaw; held, then back), lands, records every
topic into ``bags/<name>/``, prints the step metrics beside the paper's and writes a Fig. 15-style
PNG into the bag directory.

Holds are counted in plant steps (truth poses recorded), not wall time: in real time on a busy
machine the simulation runs slower than the wall clock (the plant waits for the loop's answer),
and a hold of 0.5 s of plant time is what the metrics need.
"""

from __future__ import annotations

import datetime
import json
import pathlib
import signal
import tempfile
import threading
import time
from typing import Callable, Dict, Optional

from maglev_sim import closed_loop

from maglev_tools import plot

from maglev_tools import bag

from maglev_tools import process
from maglev_ros import contract

AXES = plot.AXES
#: The real-time demo's driver watchdog timeout [s] (the node's default is 0.02 s).
REALTIME_COMMAND_TIMEOUT_S = 0.1
#: Topics the demo needs in the bag (relative to the namespace).
REQUIRED = (contract.HALL_VOLTAGES, contract.COIL_COMMAND, contract.COIL_CURRENTS, contract.POSE, contract.POSE_TRUTH,
            contract.REFERENCE, contract.AXIS_EFFORTS)


class DemoError(Exception):
    """The demo could not complete; the message says why."""


def bag_name(now: Optional[datetime.datetime] = None) -> str:
    """``demo_YYYY_MM_DD-HH_MM_SS`` (local time)."""
    return (now or datetime.datetime.now()).strftime("demo_%Y_%m_%d-%H_%M_%S")


class _Run:
    """One demo run: the stack, a client node, and the recorder on a thread of its own."""

    def __init__(self, out: pathlib.Path, lockstep: bool, namespace: str, log_dir, write):
        self.write = write
        self.t0 = time.monotonic()
        self.ns = namespace
        domain = process.fresh_domain_id()
        process.apply_ros_environment(domain)
        # lockstep: the plant's first step waits for the recorder, so the bag has every step.
        # Real time: the driver's watchdog at 100 ms instead of the default 20 ms, as in the
        # real-time integration tests: the demo's recorder shares the two cores with the loop,
        # and a stall of its process (a flush, a collection) briefly holds up the stack's
        # reliable publishers (README, "Interface notes").
        params = ({"plant": {"lockstep_wait_subscribers": 1}} if lockstep
                  else {"driver": {"command_timeout_s": REALTIME_COMMAND_TIMEOUT_S}})
        self.stack = process.Stack(domain_id=domain, lockstep=lockstep, namespace=namespace,
                                 log_dir=log_dir, params=params)
        self.out = out
        self.client = self.recorder = self.thread = None
        self.record_error: Optional[BaseException] = None
        self.truth_topic = f"{namespace}/{contract.POSE_TRUTH}"

    def say(self, text: str) -> None:
        self.write(f"[{time.monotonic() - self.t0:5.1f} s] {text}")

    def start(self) -> None:
        import rclpy

        self.say(f"starting plant, controller, driver in {self.ns} "
                 + ("(lockstep" if self.stack.lockstep else
                    f"(real time, driver watchdog {REALTIME_COMMAND_TIMEOUT_S * 1e3:.0f} ms")
                 + f"), ROS_DOMAIN_ID={self.stack.domain_id}")
        # lockstep: the plant last, so that its first sample finds the loop ready; real time:
        # all at once, the driver activated while samples (and so commands) flow, or its
        # watchdog would trip before the first command
        lockstep = self.stack.lockstep
        self.stack.start(("controller", "driver") if lockstep else ("plant", "controller",
                                                                    "driver"))
        # no rclpy signal handlers: Ctrl-C / SIGTERM raise KeyboardInterrupt (cli) and the
        # demo stops the stack and closes the bag itself
        rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.client = process.Client("maglev_demo", namespace=self.ns)
        self.recorder = bag.Recorder(self.out, all_topics=True, namespace=self.ns,
                                     log=self.say)
        self.thread = threading.Thread(target=self._record, name="recorder", daemon=True)
        self.thread.start()
        self.client.activate_driver(timeout_s=60.0)
        if lockstep:
            self.stack.start(("plant",))
        if not self.client.wait_for_nodes(("plant", "controller", "driver"), timeout_s=60.0):
            raise DemoError("the nodes did not all join the graph within 60 s")
        want = {f"{self.ns}/{t}" for t in REQUIRED}
        if not self._wait(lambda: want <= {n for n, c in self.counts().items() if c}, 60.0):
            missing = sorted(want - {n for n, c in self.counts().items() if c})
            raise DemoError(f"no messages on {', '.join(missing)} within 60 s")
        self.say(f"recording every topic into {self.out}")

    def _record(self) -> None:
        try:
            self.recorder.run()
        except BaseException as err:  # noqa: BLE001 -- reported by the main thread
            self.record_error = err

    def counts(self) -> Dict[str, int]:
        return {t.name: t.count for t in list(self.recorder.bag.topics.values())}

    def _wait(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        if self.record_error is not None:
            raise DemoError(f"the recorder failed: {self.record_error!r}")
        for name, alive in self.stack.alive().items():
            if not alive:
                raise DemoError(f"the {name} node exited (see its log)")
        return self.client.spin_until(condition, timeout_s)

    def plant_steps(self, n: int) -> None:
        """Wait until ``n`` more plant steps (truth poses) are recorded."""
        start = self.counts().get(self.truth_topic, 0)
        if not self._wait(lambda: self.counts().get(self.truth_topic, 0) >= start + n,
                          30.0 + 0.02 * n):
            raise DemoError(f"the plant made fewer than {n} steps in {30.0 + 0.02 * n:.0f} s")

    def check_levitating(self, what: str) -> None:
        """DemoError if the driver is no longer active (its watchdog tripped)."""
        state = self.client.lifecycle_state("driver", timeout_s=30.0)
        if state != "active":
            raise DemoError(
                f"the driver went {state} during {what}: its watchdog saw no command for "
                "command_timeout_s and released the coils (a machine too busy for the real-time "
                "loop; `maglev demo --lockstep` does not depend on the wall clock)")

    def trigger(self, service: str, settle_s: float = 10.0) -> None:
        """Call a controller Trigger. Refusals of a stack still starting are retried for
        ``settle_s``: the controller learns the driver's lifecycle state from its events and a
        0.25 s poll, so just after the activation it may still see the driver inactive."""
        deadline = time.monotonic() + settle_s
        while True:
            r = self.client.trigger(f"controller/{service}", timeout_s=30.0)
            starting = r.message.startswith(("driver is", "no usable Hall sample", "the loop"))
            if r.success or not starting or time.monotonic() > deadline:
                break
            self.client.spin_until(lambda: False, 0.1)
        if not r.success:
            raise DemoError(f"{service} refused: {r.message}")
        self.say(f"{service}: {r.message}")

    def setpoint(self, axis: str, value: float) -> None:
        ((ok, reason),) = self.client.set_parameters("controller", {f"setpoint.{axis}": value})
        if not ok:
            raise DemoError(f"setpoint.{axis} = {value} refused: {reason}")

    def stop(self) -> Optional[bag.RecordResult]:
        import rclpy

        result = None
        if self.recorder is not None:
            self.recorder.stop()
            if self.thread is not None:
                self.thread.join(timeout=60.0)
            if self.thread is None or not self.thread.is_alive():
                result = self.recorder.close()  # never under a thread still writing
            if self.record_error is not None:
                self.say(f"the recorder failed: {self.record_error!r}")
        if self.client is not None:
            self.client.close()
        rclpy.try_shutdown()
        codes = self.stack.stop()
        self.say("stack stopped (" + ", ".join(f"{n} {c}" for n, c in codes.items()) + ")")
        return result


def run(out_dir="bags", lockstep: bool = False, hold_s: float = 0.5,
        namespace: str = contract.NAMESPACE, log_dir=None, name: Optional[str] = None,
        write: Callable[[str], None] = lambda s: print(s, flush=True)) -> Dict[str, object]:
    """The demo; returns {bag, png, steps (plot.step_table rows), counts, rates_hz}; the bag is
    ``out_dir/name`` (default ``demo_<time>``). DemoError if a step of it fails (the stack is
    stopped and the bag closed in every case)."""
    if not 0.1 <= hold_s <= 10.0:
        raise ValueError(f"hold_s = {hold_s!r} is invalid: allowed [0.1, 10] s")
    out = pathlib.Path(out_dir) / (name or bag_name())
    if out.exists():
        raise FileExistsError(f"{out} exists already (a bag is never overwritten)")
    hold = int(round(hold_s * 1000))
    logs = tempfile.TemporaryDirectory(prefix="maglev-demo-") if log_dir is None else None
    demo = _Run(out, lockstep, namespace, log_dir or pathlib.Path(logs.name), write)
    try:
        demo.start()
        demo.trigger("levitate")
        demo.plant_steps(1000)
        demo.check_levitating("lift-off")
        for axis in AXES:
            size = closed_loop.STEP_SIZES[axis]
            unit, f = plot.UNITS[axis]
            demo.say(f"step {axis} {size * f:+.0f} {unit}, hold {hold_s:g} s, and back")
            demo.setpoint(axis, size)
            demo.plant_steps(hold)
            demo.setpoint(axis, 0.0)
            demo.plant_steps(hold)
            demo.check_levitating(f"the {axis} step")
        demo.trigger("land")
        demo.plant_steps(800)
    except KeyboardInterrupt:
        raise DemoError("interrupted; the bag so far is closed") from None
    finally:
        handlers = {sig: signal.signal(sig, signal.SIG_IGN)  # cleanup must not be cut short
                    for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            result = demo.stop()
        finally:
            for sig, handler in handlers.items():
                signal.signal(sig, handler)
        if logs is not None:
            logs.cleanup()
    if demo.record_error is not None:
        raise DemoError(f"the recorder failed: {demo.record_error!r}")
    if result is None:
        raise DemoError("the recorder did not finish; the bag may be incomplete")
    rates = topic_rates(out)
    responses = plot.load(out)
    rows = plot.step_table(responses, hold_s)
    if len(rows) != 2 * len(AXES):
        raise DemoError(f"found {len(rows)} of the {2 * len(AXES)} set-point steps in {out}")
    png = plot.plot(out)
    report = {"bag": str(out), "png": str(png), "steps": rows, "counts": result.counts,
              "rates_hz": rates, "plant_time_s": float(responses.t[-1]),
              "lockstep": lockstep}
    (out / "demo.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


def topic_rates(path) -> Dict[str, float]:
    """Messages per second of each topic of a bag, over the span of its own messages [Hz]."""
    span: Dict[str, list] = {}
    for topic, _, t_ns, _ in bag.read(path, raw=True):
        s = span.setdefault(topic, [t_ns, t_ns, 0])
        s[1], s[2] = t_ns, s[2] + 1
    return {topic: (n - 1) / ((t1 - t0) * 1e-9) if n > 1 and t1 > t0 else 0.0
            for topic, (t0, t1, n) in span.items()}


def format_report(report: Dict[str, object]) -> str:
    """The step table beside the paper's, then what the bag holds (rates over each topic's own
    span of messages)."""
    lines = ["", "Step responses of the running stack (truth; precision: +-3 sigma over the last "
                 "200 ms of each hold)", plot.format_table(report["steps"]), "",
             f"bag: {report['bag']}  ({report['plant_time_s']:.2f} s of plant time)"]
    for name, n in sorted(report["counts"].items()):
        rate = report["rates_hz"].get(name, 0.0)
        lines.append(f"  {name:36s}{n:8d} msgs" + (f"  {rate:7.1f} Hz" if n >= 10 else ""))
    lines.append(f"plot: {report['png']}")
    return "\n".join(lines)
