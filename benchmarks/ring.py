"""The baseline for ``maglev bench``: the raw cost of three rclpy hops.

Three processes pass the same 14-double ``std_msgs/Float64MultiArray`` (label "coil", as the
stack's messages) around a ring ``ring0 -> relay 1 -> ring1 -> relay 2 -> ring2 -> origin``
with the stack's QoS (``contract.QOS``: reliable, keep-last 10). The origin publishes,
waits for the message to come back, records the round trip (``time.perf_counter_ns``) and
publishes again at once: one round trip = three publishes, three takes, three wake-ups, the
same as one control cycle of the stack (sample -> command -> delivered current) without the
numerics and without the stack's extra topics.

Three ways to pass it (``--executor``):
- ``raw`` (default, the baseline): the leanest rclpy path, one ``WaitSet`` with one raw
  subscription, ``wait``, ``take_message`` of the CDR bytes, ``publish`` of those bytes -- what
  the stack's nodes do on the loop path (``maglev_ros.rclpy_adapter`` per callback,
  ``maglev_ros.cdr``);
- ``lean``: the same wait, with message objects (rclpy deserializes each message it takes and
  serializes each one it publishes);
- ``stock``: ``rclpy.executors.SingleThreadedExecutor.spin_once`` with a subscription callback,
  message objects.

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


def _percentile(sorted_values: List[float], q: float) -> float:
    if not sorted_values:
        return float("nan")
    k = min(len(sorted_values) - 1, max(0, int(round(q / 100.0 * (len(sorted_values) - 1)))))
    return sorted_values[k]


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


class _Waiter:
    """Take the next message of one subscription (lean wait set or the stock executor)."""

    def __init__(self, node, topic: str, executor: str, context):
        from rclpy.event_handler import SubscriptionEventCallbacks
        from std_msgs.msg import Float64MultiArray

        from maglev_ros import contract, rclpy_adapter
        self.kind = executor
        self.context = context
        self._got: List = []
        self.sub = node.create_subscription(
            Float64MultiArray, topic, self._got.append, contract.QOS,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
            raw=executor == "raw")  # raw: take_message returns the CDR bytes
        if executor in ("lean", "raw"):
            self.wait = rclpy_adapter.SubscriptionWait(self.sub, context)
            self._take = rclpy_adapter.take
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
    middleware's one below (0: the normal scheduler)."""
    if priority:
        from maglev_ros import scheduling
        ok, what = scheduling.apply_priority(priority)
        if not ok:
            print(f"ring: {what}", file=sys.stderr)


def _connect(pub, waiter, msg, take_timeout_s: float, within_s: float = 60.0) -> None:
    """Wait until every hop has matched (the relays' publishers and subscriptions), then send
    ``msg`` until one copy came all the way round."""
    deadline = time.monotonic() + within_s
    while pub.get_subscription_count() < 1 or waiter.sub.get_publisher_count() < 1:
        if time.monotonic() > deadline:
            raise TimeoutError(f"the ring did not connect within {within_s:g} s")
        time.sleep(0.01)
    while True:
        pub.publish(msg)
        if waiter.take(take_timeout_s) is not None:
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"no round trip within {within_s:g} s")


def relay(index: int, executor: str = "raw", priority: int = 0) -> int:
    """Relay ``index`` (1 or 2): take from ring(index-1), publish the same message on ring(index)."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _node(f"ring_relay{index}", context)
    pub = _publisher(node, TOPICS[index])
    waiter = _Waiter(node, TOPICS[index - 1], executor, context)
    _priority(priority)
    try:
        while context.ok():
            msg = waiter.take(0.2)
            if msg is not None:
                pub.publish(msg)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown(context=context)
    return 0


def origin(seconds: float, warmup_s: float = 1.0, executor: str = "raw",
           timeout_s: float = 0.5) -> Dict[str, object]:
    """Publish on ring0, wait for ring2, again, for ``warmup_s`` + ``seconds``; the figures of
    the measured part. A round trip that does not come back within ``timeout_s`` (a message
    lost while the ring connects) is counted and the message is sent again."""
    import rclpy
    from maglev_ros import cdr, contract, rclpy_adapter
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _node("ring_origin", context)
    pub = _publisher(node, TOPICS[0])
    waiter = _Waiter(node, TOPICS[2], executor, context)
    msg = cdr.array_msg([0.768] * N_VALUES, "coil")
    if executor == "raw":  # the bytes go round: what the relays take is what they publish
        from rclpy.serialization import serialize_message
        msg = serialize_message(msg)
    try:
        _connect(pub, waiter, msg, timeout_s)  # then warm up
        rtts: List[int] = []
        lost = 0
        t_warm = time.monotonic() + warmup_s
        while time.monotonic() < t_warm:
            pub.publish(msg)
            if waiter.take(timeout_s) is None:
                lost += 1
        lost = 0
        cpu0 = time.process_time()
        t0 = time.perf_counter_ns()
        end = t0 + int(seconds * 1e9)
        now = t0
        while now < end:
            pub.publish(msg)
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
    return {"executor": executor, "seconds": wall, "round_trips": len(rtts), "lost": lost,
            "round_trips_per_s": len(rtts) / wall if wall > 0 else 0.0,
            "latency_p50_us": _percentile(us, 50), "latency_p99_us": _percentile(us, 99),
            "latency_max_us": us[-1] if us else float("nan"),
            "origin_cpu_pct": 100.0 * cpu / wall if wall > 0 else 0.0,
            # one publish + one take + one wake-up: the CPU of one hop in one process
            "origin_cpu_us_per_round_trip": 1e6 * cpu / len(rtts) if rtts else None}


def paced(seconds: float, rate_hz: float, timing_file: str, priority: int = 0,
          answer_timeout_s: float = 0.02) -> Dict[str, object]:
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
    pub = _publisher(node, TOPICS[0])
    waiter = _Waiter(node, TOPICS[2], "raw", context)
    msg = serialize_message(cdr.array_msg([0.768] * N_VALUES, "coil"))
    period_ns = int(round(1e9 / rate_hz))
    rec: List[tuple] = []
    try:
        _connect(pub, waiter, msg, 0.5)
        _priority(priority)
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
            pub.publish(msg)
            got = waiter.take(answer_timeout_s)
            t1 = time.monotonic_ns()
            rec.append((t_pub, t1 - t0 if got is not None else -1))
            tick += period_ns
            if t1 > tick:  # late: the next tick is now, as the plant's (no catching up)
                tick = t1
    finally:
        rclpy.try_shutdown(context=context)
    np.save(timing_file, np.array(rec, dtype=np.int64).reshape(-1, 2))
    lat = [r[1] for r in rec]
    on = sum(1 for v in lat if 0 <= v < period_ns)
    return {"ticks": len(rec), "on_time_pct": 100.0 * on / len(rec) if rec else None}


class PacedRing:
    """The paced baseline as three background processes (``paced``), started before the
    stack's windows and collected after them."""

    def __init__(self, seconds: float, rate_hz: float, timing_file: str, priority: int,
                 env: Dict[str, str]) -> None:
        from maglev_ros import lifeline
        env = {**env, **lifeline.environment()}
        self.relays = [subprocess.Popen(_command("relay", str(i), "--priority", str(priority)),
                                        env=env, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL, start_new_session=True)
                       for i in (1, 2)]
        self.origin = subprocess.Popen(
            _command("paced", "--seconds", str(seconds), "--rate", str(rate_hz), "--timing",
                     timing_file, "--priority", str(priority)), env=env,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.timing_file = timing_file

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
             domain_id: Optional[int] = None) -> Dict[str, object]:
    """The baseline ring as three processes; the origin's figures (``origin``) plus the
    environment it ran with."""
    from maglev_ros import lifeline
    from maglev_tools import process
    if env is None:
        env = process.ros_environment(domain_id if domain_id is not None
                                      else process.fresh_domain_id())
    env = {**env, **lifeline.environment()}  # the relays end with this process
    relays = [subprocess.Popen(_command("relay", str(i), "--executor", executor), env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True) for i in (1, 2)]
    try:
        out = subprocess.run(_command("origin", "--seconds", str(seconds), "--warmup",
                                      str(warmup_s), "--executor", executor),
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
    r.add_argument("--executor", choices=("raw", "lean", "stock"), default="raw")
    r.add_argument("--priority", type=int, default=0)
    pc = sub.add_parser("paced")
    pc.add_argument("--seconds", type=float, default=5.0)
    pc.add_argument("--rate", type=float, default=1000.0)
    pc.add_argument("--timing", required=True)
    pc.add_argument("--priority", type=int, default=0)
    o = sub.add_parser("origin")
    o.add_argument("--seconds", type=float, default=5.0)
    o.add_argument("--warmup", type=float, default=1.0)
    o.add_argument("--executor", choices=("raw", "lean", "stock"), default="raw")
    b = sub.add_parser("run", help="all three processes (the default)")
    b.add_argument("--seconds", type=float, default=5.0)
    b.add_argument("--executor", choices=("raw", "lean", "stock"), default="raw")
    args = parser.parse_args(argv)
    from maglev_ros import lifeline
    lifeline.watch()
    if args.role == "relay":
        return relay(args.index, args.executor, args.priority)
    if args.role == "paced":
        print(json.dumps(paced(args.seconds, args.rate, args.timing, args.priority)))
        return 0
    if args.role == "origin":
        print(json.dumps(origin(args.seconds, args.warmup, args.executor)))
        return 0
    seconds = getattr(args, "seconds", 5.0)
    executor = getattr(args, "executor", "raw")
    print(json.dumps(run_ring(seconds, executor=executor), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
