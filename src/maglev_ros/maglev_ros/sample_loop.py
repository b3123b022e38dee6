"""The loop skeleton of a node that answers each message of its input: the controller each Hall
sample, the driver each command.

As ros2_control's controller manager owns read -> update(time, period) -> write around a
plain controller, the skeleton owns one sample's path around the node's core: the take of its
bytes (a raw ``sim_time.LoopInput``), the node's time (the system clock, or simulated time
caught up with /clock: ``sim_time.ClockCatchUp``), a lost clock, a sample published again, the
scenario events that are due (``event_link``), the cycle statistics (``diagnostics.LoopStats``)
and the diagnostics' cadence after a cycle (``diagnostics.AfterCycle``). The node's core is
called once per sample:

- ``read(raw) -> bool``: check the sample's bytes and keep its values (compiled where the
  layout is the usual one); False: refused, counted and warned by the core, no answer;
- ``update(t_ns, t0) -> bool``: the cycle at node time ``t_ns`` [ns] (``t0``: perf_counter
  when the message was taken); True when the sample was answered;
- ``failed(exc)``: a cycle raised (the node never ends on a message).
"""

from __future__ import annotations

import time
from typing import Callable, Optional, Protocol

from maglev_ros import diagnostics, sim_time
from maglev_ros.rclpy_adapter import take_all


class Core(Protocol):
    def read(self, raw: bytes) -> bool: ...

    def update(self, t_ns: int, t0: float) -> bool: ...

    def failed(self, exc: BaseException) -> None: ...


class SampleLoop:
    """The skeleton (module docstring) for ``node``'s input ``topic`` of ``msg_type``.
    ``report``: the node's ``diagnostics.Reporter`` (its ``clock_lost`` and
    ``duplicate_samples`` counters are the loop's); ``events``: its ``event_link.EventLink``;
    ``publish_diagnostics``: the node's report, run after a cycle when due; ``once_per_sample``:
    a message that comes again with the same bytes at the same simulated time (the lockstep
    plant published it again) is not answered twice; ``consequence``: what a sample whose
    clock is lost misses, for the message. ``kwargs`` go to the subscription."""

    def __init__(self, node, msg_type, topic: str, core: Core, *, report, events,
                 publish_diagnostics: Callable[[], None], once_per_sample: bool = False,
                 consequence: str = "not answered", **kwargs) -> None:
        self.core = core
        self.topic = topic
        self.report = report
        self.events = events
        self.publish_diagnostics = publish_diagnostics
        self.once_per_sample = once_per_sample
        self.consequence = consequence
        for key in ("clock_lost", "duplicate_samples"):
            report.counts.setdefault(key, 0)
        self.clock = sim_time.ClockCatchUp(node)
        self.stats = diagnostics.LoopStats()
        self.after_cycle = diagnostics.AfterCycle(publish_diagnostics)
        #: The last sample answered: its bytes and its node time [ns].
        self.answered: tuple = (None, None)
        self.input = sim_time.LoopInput(node, self.clock, msg_type, topic, self.on_message,
                                        **kwargs)

    @property
    def answered_ns(self) -> Optional[int]:
        return self.answered[1]

    def on_message(self, raw) -> None:
        """One sample: its CDR bytes (the subscription is raw)."""
        t0 = time.perf_counter()
        core = self.core
        try:
            if not core.read(raw):
                return
            # simulated time: the sample's time (its /clock may come after it: ClockCatchUp);
            # None on the system clock
            now_ns = self.clock.now_after(self.answered[1])
            if (self.once_per_sample and now_ns is not None and raw == self.answered[0]
                    and now_ns == self.answered[1]):
                self.report.counts["duplicate_samples"] += 1
                return
            if self.clock.timed_out:
                self._clock_lost(now_ns)
                return
            t_ns = time.time_ns() if now_ns is None else now_ns
            self.events.apply_due(t_ns)
            if core.update(t_ns, t0):
                self.answered = (raw, t_ns)
        except Exception as exc:  # noqa: BLE001 -- a message never ends the node
            core.failed(exc)
        self.cycle_done(t0)

    def cycle_done(self, t0: float) -> None:
        """A cycle ended (a sample's, or one the node ran without a sample): its statistics,
        then the diagnostics if due."""
        self.stats.tick(t0, time.perf_counter() - t0)
        self.after_cycle.cycle_done()

    def take_waiting(self) -> None:
        """Run the cycles of the samples waiting in the input's queue now, as the executor
        would (a node that judges a stall of its own process takes them first)."""
        # listed first: a sample's scenario event may set use_sim_time, and LoopInput then
        # makes a new subscription
        for raw, _ in list(take_all(self.input.subscription)):
            self.on_message(raw)

    def _clock_lost(self, now_ns: int) -> None:
        """Simulated time: a sample whose /clock did not come is not acted on (the lockstep
        run stops there, and says why, instead of going on at another time)."""
        self.report.counts["clock_lost"] += 1
        self.report.problem(f"{self.topic}: no /clock after {now_ns * 1e-9:.3f} s came within "
                            f"{sim_time.CLOCK_WAIT_S:g} s of wall time: {self.consequence}")
        self.publish_diagnostics()
