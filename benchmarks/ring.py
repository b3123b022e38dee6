"""The baseline for ``maglev bench``: the raw cost of three rclpy hops.

Three processes pass the same 14-double ``std_msgs/Float64MultiArray`` (label "coil", as the
stack's messages) around a ring ``ring0 -> relay 1 -> ring1 -> relay 2 -> ring2 -> origin``
with the stack's QoS: its publishers' (``contract.QOS``: reliable, keep-last 10) and its loop
inputs' readers (``contract.input_qos``: best effort on wall time, reliable in the ``lockstep``
shape, as the lockstep stack reads; ``ring_qos``). The origin publishes,
waits for the message to come back, records the round trip (``time.perf_counter_ns``) and
publishes again at once: one round trip = three publishes, three takes, three wake-ups, the
same as one control cycle of the stack (sample -> command -> delivered current) without the
numerics and without the stack's extra topics.

Four ways to pass it (``--executor``):
- ``raw`` (default, the baseline): the leanest rclpy path, one ``WaitSet`` with one raw
  subscription, ``wait``, ``take_message`` of the CDR bytes, ``publish`` of those bytes -- what
  the stack's nodes do on the loop path (``maglev_ros.rclpy_adapter`` per callback,
  ``maglev_ros.cdr``);
- ``lean``: the same wait, with message objects (rclpy deserializes each message it takes and
  serializes each one it publishes);
- ``stock``: ``rclpy.executors.SingleThreadedExecutor.spin_once`` with a subscription callback,
  message objects;
- ``events``: ``rclpy.experimental.EventsExecutor.spin_once`` with a callback of a raw
  subscription (the CDR bytes, as ``raw``).

Three shapes of one round trip (``--shape``), to measure what bounds the stack's figures:
- ``ring`` (default): the three hops alone;
- ``stack``: each process also publishes what the stack's node in its place publishes every
  cycle, with the same types, sizes and QoS, to topics nobody subscribes to (as in the bench's
  stack): the origin (the plant) ``pose/truth``, relay 1 (the controller) ``pose``,
  ``reference`` and ``axis_efforts``; relay 2 (the driver) nothing more. Seven publishes, three
  takes, three wake-ups: the stack's cycle without numerics and without Python of its own;
- ``lockstep``: ``stack``, and the origin publishes a ``rosgraph_msgs/Clock`` before each
  message, which both relays take before their ring message (the lockstep stack's ``/clock`` to
  the controller and the driver, ``use_sim_time``): five deliveries per round trip.

``run_ring(seconds)`` starts the two relays and the origin as processes (in their own
ROS_DOMAIN_ID, localhost discovery) and returns the origin's figures.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from typing import Dict, List, Optional

N_VALUES = 14
TOPICS = ("ring0", "ring1", "ring2")
SHAPES = ("ring", "stack", "lockstep")
EXECUTORS = ("raw", "lean", "stock", "events")
CLOCK_TOPIC = "ring_clock"
#: The paced origin's first line on stdout: connected, the ticks begin.
TICKING = "ticking"


def _percentile(sorted_values: List[float], q: float) -> float:
    if not sorted_values:
        return float("nan")
    k = min(len(sorted_values) - 1, max(0, int(round(q / 100.0 * (len(sorted_values) - 1)))))
    return sorted_values[k]


def ring_qos(shape: str):
    """The QoS of the ring's readers: the stack's loop inputs' in that shape (best effort on
    wall time, reliable in lockstep: ``contract.input_qos``)."""
    from maglev_ros import contract
    if shape not in SHAPES:
        raise ValueError(f"shape {shape!r}: one of {SHAPES}")
    return contract.input_qos(simulated=shape == "lockstep")


def _node(name: str, context):
    import rclpy
    return rclpy.create_node(name, context=context, start_parameter_services=False,
                             enable_rosout=False)


def _publisher(node, topic: str):
    from rclpy.event_handler import PublisherEventCallbacks
    from std_msgs.msg import Float64MultiArray

    from maglev_ros import contract
    return node.create_publisher(Float64MultiArray, topic, contract.QOS, event_callbacks=(
        PublisherEventCallbacks(use_default_callbacks=False)))


class _Extras:
    """What the stack's node in a ring position publishes every cycle besides the ring's
    message (``shape`` "stack" / "lockstep"; nothing for "ring"), as CDR bytes of the stack's
    types and sizes, and, at the origin of "lockstep", the clock before the message."""

    def __init__(self, node, position: int, shape: str) -> None:
        from builtin_interfaces.msg import Time
        from geometry_msgs.msg import PoseStamped
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.serialization import serialize_message
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray

        from maglev_ros import cdr, contract
        if shape not in SHAPES:
            raise ValueError(f"shape {shape!r}: one of {SHAPES}")
        pose = serialize_message(cdr.pose_msg([1e-6] * 6, Time(sec=1, nanosec=2)))
        kinds = {0: [("pose/truth", PoseStamped, pose)],
                 1: [("pose", PoseStamped, pose), ("reference", PoseStamped, pose),
                     ("axis_efforts", Float64MultiArray,
                      serialize_message(cdr.array_msg([0.1] * 6, "axis")))],
                 2: []}[position] if shape != "ring" else []
        no_events = PublisherEventCallbacks(use_default_callbacks=False)
        self.pubs = [(node.create_publisher(t, f"ring_extra/{name}", contract.QOS,
                                            event_callbacks=no_events), data)
                     for name, t, data in kinds]
        self.clock = None
        if shape == "lockstep" and position == 0:
            self.clock = node.create_publisher(Clock, CLOCK_TOPIC, contract.QOS,
                                               event_callbacks=no_events)
            self.clock_data = serialize_message(Clock())

    def before(self) -> None:
        if self.clock is not None:
            self.clock.publish(self.clock_data)

    def after(self) -> None:
        for pub, data in self.pubs:
            pub.publish(data)


class _Waiter:
    """Take the next message of one subscription (lean wait set or the stock executor)."""

    def __init__(self, node, topic: str, executor: str, context, qos, msg_type=None):
        from rclpy.event_handler import SubscriptionEventCallbacks
        from std_msgs.msg import Float64MultiArray

        from maglev_ros import rclpy_adapter
        self.kind = executor
        self.context = context
        self._got: List = []
        self.sub = node.create_subscription(
            msg_type or Float64MultiArray, topic, self._got.append, qos,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
            raw=executor in ("raw", "events"))  # raw: the CDR bytes
        if executor in ("lean", "raw"):
            self.wait = rclpy_adapter.SubscriptionWait(self.sub, context)
            self._take = rclpy_adapter.take
        elif executor == "events":
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor(context=context)
            self.executor.add_node(node)
        else:
            from rclpy.executors import SingleThreadedExecutor
            self.executor = SingleThreadedExecutor(context=context)
            self.executor.add_node(node)

    def take(self, timeout_s: float):
        """The next message, or None after ``timeout_s``."""
        if self.kind in ("lean", "raw"):
            taken = self._take(self.sub)
            if taken is None:
                self.wait.wait(timeout_s)
                taken = self._take(self.sub)
            return None if taken is None else taken[0]
        if not self._got:
            self.executor.spin_once(timeout_sec=timeout_s)
        return self._got.pop(0) if self._got else None


def _priority(priority: int) -> None:
    """The nodes' scheduling (maglev_ros.scheduling): this thread at ``priority``, the
    middleware's other threads below the lowest loop (``node_main.middleware_priority``; 0: the
    normal scheduler)."""
    if priority:
        from maglev_ros import node_main, scheduling
        ok, what = scheduling.apply_priority(priority, node_main.middleware_priority(priority))
        if not ok:
            print(f"ring: {what}", file=sys.stderr)


def _normal(priority: int) -> None:
    """Back on the normal scheduler for the stop, as a node's (``scheduling.normal_scheduler``:
    Fast DDS's participant destruction may spin, never preempted at SCHED_FIFO)."""
    if priority:
        from maglev_ros import scheduling
        scheduling.normal_scheduler()


class _Sender:
    """The origin's publish of one round trip: by the shape, the clock before the message and
    the plant's other topic after it."""

    def __init__(self, node, msg, shape: str) -> None:
        self.pub = _publisher(node, TOPICS[0])
        self.extras = _Extras(node, 0, shape)
        self.msg = msg

    def matched(self) -> bool:
        return (self.pub.get_subscription_count() >= 1
                and (self.extras.clock is None or self.extras.clock.get_subscription_count() >= 2))

    def send(self) -> None:
        self.extras.before()
        self.pub.publish(self.msg)
        self.extras.after()


def _connect(sender: _Sender, waiter, take_timeout_s: float, within_s: float = 60.0) -> None:
    """Wait until every hop has matched (the relays' publishers and subscriptions), then send
    until one copy came all the way round."""
    deadline = time.monotonic() + within_s
    while not sender.matched() or waiter.sub.get_publisher_count() < 1:
        if time.monotonic() > deadline:
            raise TimeoutError(f"the ring did not connect within {within_s:g} s")
        time.sleep(0.01)
    while True:
        sender.send()
        if waiter.take(take_timeout_s) is not None:
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"no round trip within {within_s:g} s")


def relay(index: int, executor: str = "raw", priority: int = 0, shape: str = "ring") -> int:
    """Relay ``index`` (1 or 2): take from ring(index-1), publish the same message on
    ring(index) (and, by ``shape``, what the stack's node in its place publishes; in
    "lockstep" it takes the origin's clock first)."""
    import rclpy
    from maglev_ros import contract
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _node(f"ring_relay{index}", context)
    pub = _publisher(node, TOPICS[index])
    waiter = _Waiter(node, TOPICS[index - 1], executor, context, ring_qos(shape))
    extras = _Extras(node, index, shape)
    clock = None
    if shape == "lockstep":
        from rosgraph_msgs.msg import Clock
        clock = _Waiter(node, CLOCK_TOPIC, executor, context, contract.QOS, Clock)
    _priority(priority)
    try:
        while context.ok():
            if clock is not None and clock.take(0.2) is None:
                continue
            msg = waiter.take(0.2)
            if msg is not None:
                pub.publish(msg)
                extras.after()
    except KeyboardInterrupt:
        pass
    finally:
        _normal(priority)
        rclpy.try_shutdown(context=context)
    return 0


def origin(seconds: float, warmup_s: float = 1.0, executor: str = "raw",
           timeout_s: float = 0.5, shape: str = "ring") -> Dict[str, object]:
    """Publish on ring0, wait for ring2, again, for ``warmup_s`` + ``seconds``; the figures of
    the measured part. A round trip that does not come back within ``timeout_s`` (a message
    lost while the ring connects) is counted and the message is sent again."""
    import rclpy
    from maglev_ros import cdr
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _node("ring_origin", context)
    waiter = _Waiter(node, TOPICS[2], executor, context, ring_qos(shape))
    msg = cdr.array_msg([0.768] * N_VALUES, "coil")
    if executor == "raw":  # the bytes go round: what the relays take is what they publish
        from rclpy.serialization import serialize_message
        msg = serialize_message(msg)
    sender = _Sender(node, msg, shape)
    try:
        _connect(sender, waiter, timeout_s)  # then warm up
        rtts: List[int] = []
        lost = 0
        t_warm = time.monotonic() + warmup_s
        while time.monotonic() < t_warm:
            sender.send()
            if waiter.take(timeout_s) is None:
                lost += 1
        lost = 0
        cpu0 = time.process_time()
        t0 = time.perf_counter_ns()
        end = t0 + int(seconds * 1e9)
        now = t0
        while now < end:
            sender.send()
            got = waiter.take(timeout_s)
            t1 = time.perf_counter_ns()
            if got is None:
                lost += 1
            else:
                rtts.append(t1 - now)
            now = t1
        wall = (now - t0) * 1e-9
        cpu = time.process_time() - cpu0
    finally:
        rclpy.try_shutdown(context=context)
    us = sorted(r * 1e-3 for r in rtts)
    return {"executor": executor, "shape": shape, "seconds": wall, "round_trips": len(rtts), "lost": lost,
            "round_trips_per_s": len(rtts) / wall if wall > 0 else 0.0,
            "latency_p50_us": _percentile(us, 50), "latency_p99_us": _percentile(us, 99),
            "latency_max_us": us[-1] if us else float("nan"),
            "origin_cpu_pct": 100.0 * cpu / wall if wall > 0 else 0.0,
            # one publish + one take + one wake-up: the CPU of one hop in one process
            "origin_cpu_us_per_round_trip": 1e6 * cpu / len(rtts) if rtts else None}


def paced(seconds: float, rate_hz: float, timing_file: str, priority: int = 0,
          answer_timeout_s: float = 0.02, shape: str = "ring") -> Dict[str, object]:
    """The paced baseline: one round trip per tick of ``rate_hz``, as the plant paces its loop
    (a tick waits for the last round trip at most ``answer_timeout_s``, then sends anew), for
    ``seconds``; every tick's publish time (time.time_ns) and round trip [ns] (-1: none) are
    saved to ``timing_file`` (numpy, n x 2 int64), the plant's format. No numerics: what the
    middleware and the machine give a 1 kHz loop of three processes."""
    import numpy as np
    import rclpy
    from maglev_ros import cdr
    from rclpy.serialization import serialize_message
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _node("ring_origin", context)
    waiter = _Waiter(node, TOPICS[2], "raw", context, ring_qos(shape))
    sender = _Sender(node, serialize_message(cdr.array_msg([0.768] * N_VALUES, "coil")), shape)
    period_ns = int(round(1e9 / rate_hz))
    rec: List[tuple] = []
    try:
        _connect(sender, waiter, 0.5)
        _priority(priority)
        print(TICKING, flush=True)  # PacedRing.wait_ticking
        end = time.monotonic_ns() + int(seconds * 1e9)
        tick = time.monotonic_ns()
        while tick < end:
            now = time.monotonic_ns()
            if now < tick:
                time.sleep((tick - now) * 1e-9)
            while waiter.take(0.0) is not None:
                pass  # a round trip that came back after its timeout answers no later tick
            t_pub = time.time_ns()
            t0 = time.monotonic_ns()
            sender.send()
            got = waiter.take(answer_timeout_s)
            t1 = time.monotonic_ns()
            rec.append((t_pub, t1 - t0 if got is not None else -1))
            tick += period_ns
            if t1 > tick:  # late: the next tick is now, as the plant's (no catching up)
                tick = t1
    finally:
        _normal(priority)
        rclpy.try_shutdown(context=context)
    np.save(timing_file, np.array(rec, dtype=np.int64).reshape(-1, 2))
    lat = [r[1] for r in rec]
    on = sum(1 for v in lat if 0 <= v < period_ns)
    return {"ticks": len(rec), "on_time_pct": 100.0 * on / len(rec) if rec else None}


class PacedRing:
    """The paced baseline as three background processes (``paced``), started before the
    stack's windows and collected after them."""

    def __init__(self, seconds: float, rate_hz: float, timing_file: str, priorities,
                 env: Dict[str, str], shape: str = "ring") -> None:
        """``priorities``: (origin, relay 1, relay 2), the stages' in the stack (plant,
        controller, driver)."""
        from maglev_ros import lifeline
        env = {**env, **lifeline.environment()}
        self.relays = [subprocess.Popen(_command("relay", str(i), "--priority",
                                                 str(priorities[i]),
                                                 "--shape", shape),
                                        env=env, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL, start_new_session=True)
                       for i in (1, 2)]
        self.origin = subprocess.Popen(
            _command("paced", "--seconds", str(seconds), "--rate", str(rate_hz), "--timing",
                     timing_file, "--priority", str(priorities[0]), "--shape", shape), env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.timing_file = timing_file

    def wait_ticking(self) -> None:
        """Return when the origin has connected and begun its ticks (RuntimeError if it ended
        first)."""
        line = self.origin.stdout.readline()
        if line.strip() != TICKING:
            self.collect(timeout_s=10.0)
            raise RuntimeError(f"paced ring: {line.strip()!r} instead of {TICKING!r}")

    def pids(self) -> List[int]:
        return [p.pid for p in (self.origin, *self.relays)]

    def collect(self, timeout_s: float) -> Dict[str, object]:
        try:
            out, err = self.origin.communicate(timeout=timeout_s)
            if self.origin.returncode != 0:
                raise RuntimeError(f"paced ring failed: {err[-2000:]}")
            return json.loads(out.strip().splitlines()[-1])
        finally:
            for p in (self.origin, *self.relays):
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
            for p in (self.origin, *self.relays):
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def _command(role: str, *args: str) -> List[str]:
    return [sys.executable, os.path.abspath(__file__), role, *args]


def _peak_rss_kb(pid: int) -> Optional[int]:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def run_ring(seconds: float = 5.0, warmup_s: float = 1.0, executor: str = "raw",
             env: Optional[Dict[str, str]] = None,
             domain_id: Optional[int] = None, shape: str = "ring") -> Dict[str, object]:
    """The baseline ring as three processes; the origin's figures (``origin``) plus the
    environment it ran with."""
    from maglev_ros import lifeline
    from maglev_tools import process
    if env is None:
        env = process.ros_environment(domain_id if domain_id is not None
                                      else process.fresh_domain_id())
    env = {**env, **lifeline.environment()}  # the relays end with this process
    relays = [subprocess.Popen(_command("relay", str(i), "--executor", executor,
                                        "--shape", shape), env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True) for i in (1, 2)]
    try:
        out = subprocess.run(_command("origin", "--seconds", str(seconds), "--warmup",
                                      str(warmup_s), "--executor", executor, "--shape", shape),
                             env=env, capture_output=True, text=True, timeout=seconds + 120)
        if out.returncode != 0:
            raise RuntimeError(f"ring origin failed ({out.returncode}): {out.stderr[-2000:]}")
        result = json.loads(out.stdout.strip().splitlines()[-1])
        result["relay_peak_rss_kb"] = [_peak_rss_kb(p.pid) for p in relays]
        return result
    finally:
        for p in relays:
            if p.poll() is None:
                p.send_signal(2)  # SIGINT
        for p in relays:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="maglev-ring", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="role")
    r = sub.add_parser("relay")
    r.add_argument("index", type=int, choices=(1, 2))
    r.add_argument("--executor", choices=EXECUTORS, default="raw")
    r.add_argument("--priority", type=int, default=0)
    r.add_argument("--shape", choices=SHAPES, default="ring")
    pc = sub.add_parser("paced")
    pc.add_argument("--seconds", type=float, default=5.0)
    pc.add_argument("--rate", type=float, default=1000.0)
    pc.add_argument("--timing", required=True)
    pc.add_argument("--priority", type=int, default=0)
    pc.add_argument("--shape", choices=SHAPES, default="ring")
    o = sub.add_parser("origin")
    o.add_argument("--seconds", type=float, default=5.0)
    o.add_argument("--warmup", type=float, default=1.0)
    o.add_argument("--executor", choices=EXECUTORS, default="raw")
    o.add_argument("--shape", choices=SHAPES, default="ring")
    b = sub.add_parser("run", help="all three processes (the default)")
    b.add_argument("--seconds", type=float, default=5.0)
    b.add_argument("--executor", choices=EXECUTORS, default="raw")
    b.add_argument("--shape", choices=SHAPES, default="ring")
    args = parser.parse_args(argv)
    from maglev_ros import lifeline
    lifeline.watch()
    if args.role == "relay":
        return relay(args.index, args.executor, args.priority, args.shape)
    if args.role == "paced":
        print(json.dumps(paced(args.seconds, args.rate, args.timing, args.priority,
                               shape=args.shape)))
        return 0
    if args.role == "origin":
        print(json.dumps(origin(args.seconds, args.warmup, args.executor, shape=args.shape)))
        return 0
    seconds = getattr(args, "seconds", 5.0)
    executor = getattr(args, "executor", "raw")
    shape = getattr(args, "shape", "ring")
    print(json.dumps(run_ring(seconds, executor=executor, shape=shape), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
