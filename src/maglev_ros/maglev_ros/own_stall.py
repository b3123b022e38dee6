"""Whether a node's own process ran, for the supervision that judges silence on wall time.

A node that judges another by a timeout (the driver its commands, the controller its samples)
must not judge when it did not run itself: when the process (or the whole machine) was stopped
or starved for longer than the timeout, the messages that came meanwhile still wait in its
queue, and a timer that fires first would call a healthy stream dead. ``OwnStall(limit_s)``:
``ran(t_s)`` is told the wall time of each of the node's wake-ups and answers whether the one
before came within ``limit_s`` (True for the first); a check that gets False judges nothing
this time, and the next one (the node has run since) does. Pure, explicit time [s].
"""

from __future__ import annotations

import math
from typing import Optional


class OwnStall:
    def __init__(self, limit_s: float) -> None:
        if not (math.isfinite(limit_s) and limit_s > 0):
            raise ValueError(f"limit_s = {limit_s!r} is invalid: allowed (0, inf) s")
        self.limit_s = limit_s
        self._last_s: Optional[float] = None
        self.stalls = 0  # wake-ups that came after a stall of the node's own

    def ran(self, t_s: float) -> bool:
        """The node runs at ``t_s``: whether it also ran within ``limit_s`` before."""
        last, self._last_s = self._last_s, t_s
        if last is not None and t_s - last > self.limit_s:
            self.stalls += 1
            return False
        return True
