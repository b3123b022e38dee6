"""What the controller supervises besides its loop, as pure state machines with explicit time
(like maglev_driver.watchdog): every method takes the node time ``t_s`` [s]; no ROS, no clock.

``LoopRate``: whether the loop runs at its rate. The real-time plant publishes a sample only once
the last one was answered, or after its answer timeout, so a loop whose answers do not reach the
plant (a middleware still discovering its endpoints, a machine too busy for three 1 kHz nodes)
still delivers samples, only far apart. Lifting the body then ends in a watchdog trip; the
controller refuses to levitate instead, and says why.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Optional


class LoopRate:
    """The last ``window`` usable samples' times; at rate when they span no more than
    ``slack`` times the span they should have (``window`` periods)."""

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

    def mean_interval_s(self, t_s: float) -> Optional[float]:
        """The mean interval between the samples of the window, or the time since the newest
        at ``t_s`` if that is longer (a loop that stopped); None before a sample."""
        times = self._times
        if not times:
            return None
        spacing = (times[-1] - times[0]) / (len(times) - 1) if len(times) > 1 else 0.0
        return max(spacing, t_s - times[-1])

    def why_not(self, t_s: float) -> str:
        """'' when the loop runs at its rate at ``t_s``, else why not (for the refusal)."""
        n = self._times.maxlen
        if len(self._times) < n:
            return (f"the loop has run {len(self._times)} of the {n} cycles it needs to show "
                    "its rate")
        mean = self.mean_interval_s(t_s)
        if mean > self.slack * self.period_s:
            return (f"the loop does not run at its rate: the last {n} samples came every "
                    f"{mean * 1e3:.1f} ms, expected {self.period_s * 1e3:.1f} ms (the plant "
                    "waits for answers that do not reach it: the middleware is still "
                    "discovering the nodes, or the machine is too busy)")
        return ""
