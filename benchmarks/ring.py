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


def relay(index: int, executor: str = "raw") -> int:
    """Relay ``index`` (1 or 2): take from ring(index-1), publish the same message on ring(index)."""
    import rclpy
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _node(f"ring_relay{index}", context)
    pub = _publisher(node, TOPICS[index])
    waiter = _Waiter(node, TOPICS[index - 1], executor, context)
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
        # connect: every hop matched (the relays' publishers and subscriptions)
        deadline = time.monotonic() + 60.0
        while (pub.get_subscription_count() < 1 or waiter.sub.get_publisher_count() < 1):
            if time.monotonic() > deadline:
                raise TimeoutError("the ring did not connect within 60 s")
            time.sleep(0.01)
        # one message all the way round, then warm up
        while True:
            pub.publish(msg)
            if waiter.take(timeout_s) is not None:
                break
            if time.monotonic() > deadline:
                raise TimeoutError("no round trip within 60 s")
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
        return relay(args.index, args.executor)
    if args.role == "origin":
        print(json.dumps(origin(args.seconds, args.warmup, args.executor)))
        return 0
    seconds = getattr(args, "seconds", 5.0)
    executor = getattr(args, "executor", "raw")
    print(json.dumps(run_ring(seconds, executor=executor), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
