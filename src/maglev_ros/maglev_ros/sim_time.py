"""Simulated time (lockstep): a sample or a command that overtook its /clock message waits
for it."""

from __future__ import annotations

import time
from typing import Callable, List, Optional

from maglev_ros import contract
from maglev_ros.rclpy_adapter import SubscriptionWait, take_all

#: Simulated time: the longest a sample or a command waits (wall time) for the /clock message
#: of its time (``ClockCatchUp``) [s]; then it is not acted on. Only a clock that is really lost
#: (or a sample published again) waits this long: a late one ends the wait when it comes.
CLOCK_WAIT_S = 1.0

class ClockCatchUp:
    """Simulated time: take the /clock message that a sample (or the command answering it)
    overtook.

    The lockstep plant publishes /clock t_k before sample k, but the two come from different
    writers (the clock best effort, through rclpy's TimeSource), so on a loaded machine a node
    can be handed sample k, or the controller's command for it, while its clock still reads
    t_(k-1): the driver would advance its amplifiers by 0 and then 2 periods instead of 1 and 1,
    and two runs with one seed would differ. ``now_after(last_ns)`` returns the node time [ns]
    on simulated time (``use_sim_time``, followed when it is set), None on the system clock
    (nothing read: the caller reads the clock where it costs the loop nothing). When the time
    still equals ``last_ns`` (the time the node last acted at: in lockstep every sample comes at
    a new time), it first takes /clock messages from the node's TimeSource subscription, running
    its callback, until the time moves or ``timeout_s`` (default ``CLOCK_WAIT_S``) of wall time
    passed (a paused clock, or the same sample published again); ``timed_out`` says whether the
    last call gave up so: the caller then does not act at that stale time (a lockstep run would
    otherwise go on with other data than it should), unless the message is one it has already
    answered. ``waits`` and ``timeouts`` count both outcomes for the diagnostics."""

    def __init__(self, node, timeout_s: Optional[float] = None) -> None:
        self._node = node
        self._timeout_s = float(CLOCK_WAIT_S if timeout_s is None else timeout_s)
        self._wait: Optional[SubscriptionWait] = None
        self.simulated = node.get_parameter("use_sim_time").value is True
        self._listeners: List[Callable[[bool], None]] = []
        node.add_post_set_parameters_callback(self._on_parameters)
        self.waits = 0
        self.timeouts = 0
        self.timed_out = False

    def on_change(self, listener: Callable[[bool], None]) -> None:
        """Call ``listener(simulated)`` whenever a set ``use_sim_time`` changes ``simulated``."""
        self._listeners.append(listener)

    def _on_parameters(self, params) -> None:
        was = self.simulated
        for p in params:
            if p.name == "use_sim_time":
                self.simulated = p.value is True
        if self.simulated != was:
            for listener in self._listeners:
                listener(self.simulated)

    def _clock_wait(self) -> Optional[SubscriptionWait]:
        # looked up when needed: the TimeSource makes a new subscription when use_sim_time is
        # set again (and /clock may be remapped)
        name = self._node.resolve_topic_name("/clock")
        sub = next((s for s in self._node.subscriptions if s.topic_name == name), None)
        if sub is None:
            return None
        if self._wait is None or self._wait.subscription is not sub:
            self._wait = SubscriptionWait(sub, self._node.context)
        return self._wait

    def now_ns(self) -> int:
        """The node clock's time [ns]: ``/clock``'s on simulated time, else the system clock's
        (what rclpy's ROS clock reads then, without its objects)."""
        if self.simulated:
            return self._node.get_clock().now().nanoseconds
        return time.time_ns()

    def now_after(self, last_ns: Optional[int]) -> Optional[int]:
        self.timed_out = False
        if not self.simulated:
            return None
        clock = self._node.get_clock()
        now = clock.now().nanoseconds
        if now != last_ns:
            return now
        waiter = self._clock_wait()
        if waiter is None:
            return now
        self.waits += 1
        sub = waiter.subscription
        deadline = time.monotonic() + self._timeout_s
        while True:
            for msg, _ in take_all(sub):
                sub.callback(msg)
                now = clock.now().nanoseconds
                if now != last_ns:
                    return now
            left = deadline - time.monotonic()
            if left <= 0 or not self._node.context.ok():
                self.timeouts += 1
                self.timed_out = True
                return now
            waiter.wait(left)


class LoopInput:
    """A loop input subscription (raw: the CDR bytes) with the QoS of the time the node runs on,
    ``contract.input_qos(simulated)``: best effort on the system clock, reliable on simulated
    time (the lockstep plant steps once per answer). Made again, with the other QoS, when a set
    ``use_sim_time`` changes ``catch_up.simulated``; ``subscription`` is the current one.
    ``kwargs`` go to ``create_subscription`` (event callbacks). The remake runs in the
    parameter callback, on the executor's thread (rclpy's parameter services; a
    ``set_parameters`` from another thread while the executor waits is unsafe, as for any
    entity rclpy destroys)."""

    def __init__(self, node, catch_up: ClockCatchUp, msg_type, topic: str, callback,
                 **kwargs) -> None:
        self._node = node
        self._make_args = (msg_type, topic, callback)
        self._kwargs = kwargs
        self.subscription = None
        self._make(catch_up.simulated)
        catch_up.on_change(self._make)

    def _make(self, simulated: bool) -> None:
        old = self.subscription
        self.subscription = self._node.create_subscription(
            *self._make_args, contract.input_qos(simulated), raw=True, **self._kwargs)
        if old is not None:
            self._node.destroy_subscription(old)
