"""/diagnostics for the three nodes: status records, loop statistics, throttled warnings and
the report that runs after a control cycle."""

from __future__ import annotations

import math
import time
from typing import Callable, Dict, Iterable, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

class LoopStats:
    """Period and compute-time statistics of a periodic callback, reset at every report."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._last: Optional[float] = None
        self.count = 0
        self._p_sum = self._p_sq = 0.0
        self.period_max = 0.0
        self._c_sum = 0.0
        self.compute_max = 0.0

    def tick(self, now_s: float, compute_s: float) -> None:
        if self._last is not None:
            p = now_s - self._last
            self._p_sum += p
            self._p_sq += p * p
            self.period_max = max(self.period_max, p)
        self._last = now_s
        self.count += 1
        self._c_sum += compute_s
        self.compute_max = max(self.compute_max, compute_s)

    def values(self) -> Dict[str, str]:
        n = max(self.count - 1, 1)
        mean = self._p_sum / n
        std = math.sqrt(max(self._p_sq / n - mean * mean, 0.0))
        return {"cycles": str(self.count),
                "rate_hz": f"{(1.0 / mean) if mean > 0 else 0.0:.1f}",
                "period_mean_ms": f"{mean * 1e3:.3f}", "period_std_ms": f"{std * 1e3:.3f}",
                "period_max_ms": f"{self.period_max * 1e3:.3f}",
                "compute_mean_us": f"{self._c_sum / max(self.count, 1) * 1e6:.1f}",
                "compute_max_us": f"{self.compute_max * 1e6:.1f}"}


class Throttle:
    """True at most once per ``period_s`` of wall time (for throttled warnings)."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._next = 0.0

    def __call__(self) -> bool:
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.period_s
            return True
        return False


class AfterCycle:
    """A periodic report (diagnostics) run right after a control cycle instead of when its timer
    fires: ``timer()`` (the timer's callback) only marks it due while the loop runs, and the
    node calls ``cycle_done()`` after a cycle's publish, in the idle time before the next
    sample. Its Python (building and publishing a DiagnosticArray: several cycles' worth) then
    no longer delays a sample that arrives meanwhile (late answers at 1 kHz used to cluster on
    the nodes' 1 Hz diagnostics). With no cycle for ``idle_s``, the timer runs the report
    itself."""

    def __init__(self, report: Callable[[], None], idle_s: float = 0.05) -> None:
        self.report = report
        self.idle_s = idle_s
        self.due = False
        self._last_cycle = -math.inf

    def timer(self) -> None:
        if self.due or time.monotonic() - self._last_cycle > self.idle_s:
            # idle, or still due from the last tick (no cycle ended since): report now
            self.due = False
            self.report()
        else:
            self.due = True

    def cycle_done(self) -> None:
        self._last_cycle = time.monotonic()
        if self.due:
            self.due = False
            self.report()


def status(name: str, hardware_id: str, level: int, message: str,
           values: Dict[str, object]) -> DiagnosticStatus:
    st = DiagnosticStatus()
    st.name, st.hardware_id, st.message = name, hardware_id, message
    st.level = bytes([level]) if isinstance(st.level, bytes) else level
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return st


def diagnostic_array(stamp, statuses: Iterable[DiagnosticStatus]) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


OK, WARN, ERROR, STALE = 0, 1, 2, 3


class Reporter:
    """A node's health for /diagnostics, the same in the three nodes: counters (totals, and
    their change since the last report), throttled warnings for refused input, counted and
    throttled errors for a callback that failed (never the node's end), and the publisher of
    its status.

    ``name``: the status name (the node's fully qualified name, with a suffix);
    ``hardware_id``: the status's hardware id."""

    def __init__(self, node, name: str, hardware_id: str, counters=()) -> None:
        from rclpy.event_handler import PublisherEventCallbacks

        from maglev_ros import contract

        self.node = node
        self.name = name
        self.hardware_id = hardware_id
        self.counts: Dict[str, int] = {k: 0 for k in ("callback_errors", *counters)}
        self.last_problem = ""
        self._reported = dict(self.counts)
        self._throttles: Dict[str, Throttle] = {}
        self.publisher = node.create_publisher(
            DiagnosticArray, contract.DIAGNOSTICS, contract.QOS,
            event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))

    def throttle(self, key: str) -> bool:
        """True at most once a second per ``key``."""
        t = self._throttles.get(key)
        if t is None:
            t = self._throttles[key] = Throttle(1.0)
        return t()

    def since_report(self) -> Dict[str, int]:
        """The change of every counter since the last call."""
        delta = {k: v - self._reported.get(k, 0) for k, v in self.counts.items()}
        self._reported = dict(self.counts)
        return delta

    def refused(self, what: str, why: str, label: str = "", consequence: str = "") -> None:
        """An input refused: counted as ``rejected.<what>``, warned about once a second (as
        ``label``, default ``what``, with the ``consequence`` of the refusal)."""
        key = f"rejected.{what}"
        self.counts[key] = self.counts.get(key, 0) + 1
        if self.throttle(key):
            self.node.get_logger().warning(
                f"{label or what}: message refused: {why}"
                f"{'; ' + consequence if consequence else ''} ({self.counts[key]} refused so far)")

    def problem(self, text: str) -> None:
        """A fault the node found: logged as an error now and kept as ``last_problem`` (the
        node's status names it; the node publishes its status at once)."""
        self.last_problem = text
        self.node.get_logger().error(text)

    def failed(self, where: str, exc: BaseException) -> None:
        """A callback failed: counted, logged with its traceback once a second per place. While
        the node shuts down (Ctrl-C, SIGTERM) a callback racing it is not an error."""
        import traceback

        if not self.node.context.ok():
            return
        self.counts["callback_errors"] += 1
        if self.throttle("error." + where):
            self.node.get_logger().error(f"{where} callback failed: {exc!r}\n"
                                         f"{traceback.format_exc()}")

    def publish(self, level: int, message: str, values: Dict[str, object],
                hardware_id: Optional[str] = None) -> None:
        """Publish the node's status now (stamped with its clock)."""
        self.publisher.publish(diagnostic_array(self.node.get_clock().now().to_msg(), [
            status(self.name, hardware_id or self.hardware_id, level, message, values)]))
