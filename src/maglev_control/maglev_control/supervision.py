"""What the controller supervises besides its loop, as pure state machines with explicit time
(like maglev_driver.watchdog): every method takes the node time ``t_s`` [s]; no ROS, no clock.

``LoopRate``: whether the loop runs at its rate. The real-time plant publishes a sample only once
the last one was answered, or after its answer timeout, so a loop whose answers do not reach the
plant (a middleware still discovering its endpoints, a machine too busy for three 1 kHz nodes)
still delivers samples, only far apart. Lifting the body then ends in a watchdog trip; the
controller refuses to levitate instead, and says why. Such a loop is slow at every sample; a
host that takes the CPUs away for tens of ms stalls it once. The median interval tells the two
apart: one stall in the window does not refuse a levitate, answers that time out do.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from typing import Optional


class LoopRate:
    """The last ``window`` usable samples' times; at rate when the median interval between
    them is no more than ``slack`` periods and the newest is no older than that."""

    def __init__(self, period_s: float, window: int = 100, slack: float = 1.5) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s = {period_s!r} is invalid: allowed (0, inf) s")
        if not (isinstance(window, int) and window >= 1):
            raise ValueError(f"window = {window!r} is invalid: allowed an integer >= 1")
        self.period_s = period_s
        self.slack = slack
        self._times = deque(maxlen=window)

    def sample(self, t_s: float) -> None:
        """A usable sample was used at ``t_s``."""
        self._times.append(t_s)

    def interval_s(self, t_s: float) -> Optional[float]:
        """The median interval between the samples of the window, or the time since the newest
        at ``t_s`` if that is longer (a loop that stopped); None before a sample."""
        times = list(self._times)
        if not times:
            return None
        spacing = (statistics.median(b - a for a, b in zip(times, times[1:]))
                   if len(times) > 1 else 0.0)
        return max(spacing, t_s - times[-1])

    def why_not(self, t_s: float) -> str:
        """'' when the loop runs at its rate at ``t_s``, else why not (for the refusal)."""
        n = self._times.maxlen
        if len(self._times) < n:
            return (f"the loop has run {len(self._times)} of the {n} cycles it needs to show "
                    "its rate")
        interval = self.interval_s(t_s)
        if interval > self.slack * self.period_s:
            return (f"the loop does not run at its rate: the last {n} samples came every "
                    f"{interval * 1e3:.1f} ms, expected {self.period_s * 1e3:.1f} ms (the "
                    "median interval; the plant waits for answers that do not reach it: the "
                    "middleware is still discovering the nodes, or the machine is too busy)")
        return ""


#: The driver's lifecycle label in which the controller may drive the coils.
DRIVER_ACTIVE = "active"


class DriverState:
    """What the controller knows of the driver's lifecycle state, from two sources: a
    ``get_state`` request every poll, and the driver's transition events, which are newer
    than any answer to a request sent before them.

    ``poll(t_s, service_ready)`` says whether to send a request now (a token for its answer,
    else None); a request without an answer after ``answer_timeout_s`` is given up (the state
    is then unknown) and a new one sent; ``answered(token, label)`` takes an answer,
    ``transition(label)`` an event. ``label`` is what is known; ``definite`` is False while it
    is only a guess (no answer), so a missing answer alone never makes the controller release
    the coils. ``changed`` counts every new label, for the node's log."""

    def __init__(self, driver_name: str, answer_timeout_s: float = 1.0) -> None:
        if not (math.isfinite(answer_timeout_s) and answer_timeout_s > 0):
            raise ValueError(f"answer_timeout_s = {answer_timeout_s!r} is invalid: allowed "
                             "(0, inf) s")
        self.driver_name = driver_name
        self.answer_timeout_s = answer_timeout_s
        self.label = "unknown"
        self.definite = False
        self._token = 0          # the last request's
        self._sent_s: Optional[float] = None  # when the request in flight was sent
        self._superseded = False  # a transition event came after it was sent

    @property
    def active(self) -> bool:
        return self.label == DRIVER_ACTIVE

    def releases(self) -> bool:
        """Whether what is known obliges the controller to release the coils now: the driver
        is definitely not active."""
        return self.definite and not self.active

    def _set(self, label: str, definite: bool) -> None:
        self.label, self.definite = label, definite

    def poll(self, t_s: float, service_ready: bool) -> Optional[int]:
        """One poll at ``t_s``: the token of a request to send now, or None (one is in flight
        and not late yet, or the driver has no ``get_state`` service: it does not run). A
        request given up for lateness is superseded by the new one (drop its answer)."""
        if self._sent_s is not None:
            if t_s - self._sent_s < self.answer_timeout_s:
                return None
            self._sent_s = None
            self._set(f"unknown (no answer from {self.driver_name}/get_state)", False)
        if not service_ready:
            self._set(f"not running (no {self.driver_name}/get_state service)", True)
            return None
        self._token += 1
        self._sent_s, self._superseded = t_s, False
        return self._token

    def answered(self, token: int, label: Optional[str]) -> None:
        """The answer to request ``token``: the driver's state ``label`` (None: the request
        came back without one). Ignored for a request given up, and as a state when a
        transition event came after the request was sent (the event is newer)."""
        if token != self._token or self._sent_s is None:
            return
        self._sent_s = None
        if label is not None and not self._superseded:
            self._set(label, True)

    def transition(self, label: str) -> None:
        """A transition event: the driver's new state ``label``."""
        self._superseded = True
        self._set(label, True)


class StaleStream:
    """Whether the Hall sample stream has gone stale while the body is flying: no usable sample
    for longer than ``timeout_s``.

    ``check(t_wall_s, age_s, own_gap_counts)`` at each check: ``age_s`` is the age of the last
    usable sample on the node clock (None: none yet); on the system clock a check that comes
    more than ``timeout_s`` of wall time after the previous one (this process was stopped or
    starved) judges nothing once: the samples that came meanwhile still wait in its queue.
    On simulated time (``own_gap_counts`` False) wall time says nothing about the stream."""

    def __init__(self, timeout_s: float) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0):
            raise ValueError(f"stale_timeout_s = {timeout_s!r} is invalid: allowed (0, inf) s")
        self.timeout_s = timeout_s
        self._last_check_s: Optional[float] = None

    def check(self, t_wall_s: float, age_s: Optional[float],
              own_gap_counts: bool = True) -> Optional[str]:
        """None while the stream is fresh (or this check cannot tell), else why it is stale."""
        last, self._last_check_s = self._last_check_s, t_wall_s
        if own_gap_counts and last is not None and t_wall_s - last > self.timeout_s:
            return None
        if age_s is not None and age_s <= self.timeout_s:
            return None
        what = ("no usable Hall sample received" if age_s is None
                else f"no usable Hall sample for {age_s * 1e3:.0f} ms")
        return f"stale sensor stream: {what}"
